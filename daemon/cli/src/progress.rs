//! The progress bar every long command shows on stderr, through
//! `indicatif`: on a terminal only, and never under `--json` (a script
//! reading stdout wants no drawing on the terminal it shares). Hidden, every
//! call is a no-op, so a command reports progress unconditionally.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::Duration;

/// How long a command runs before its bar appears: quick commands draw nothing.
const QUIET: Duration = Duration::from_secs(1);

pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// A bar counting `total` units (a spinner with a count when unknown),
    /// drawn only when stderr is a terminal and `json` is off.
    pub fn new(json: bool, message: &str, total: Option<u64>) -> Self {
        let allowed = !json && std::io::stderr().is_terminal();
        let bar = match total {
            Some(n) => ProgressBar::new(n),
            None => ProgressBar::new_spinner(),
        };
        bar.set_draw_target(ProgressDrawTarget::hidden());
        let template = match total {
            Some(_) => "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} ({eta})",
            None => "{spinner} {msg} [{elapsed_precise}] {human_pos}",
        };
        if let Ok(style) = ProgressStyle::with_template(template) {
            bar.set_style(style);
        }
        bar.set_message(message.to_string());
        if allowed {
            // Shown after QUIET, ticking on its own so a long step with no
            // count still shows the command is alive.
            let later = bar.clone();
            std::thread::spawn(move || {
                std::thread::sleep(QUIET);
                if !later.is_finished() {
                    later.set_draw_target(ProgressDrawTarget::stderr());
                    later.enable_steady_tick(Duration::from_millis(200));
                }
            });
        }
        Progress { bar }
    }

    pub fn inc(&self, n: u64) {
        self.bar.inc(n);
    }

    pub fn set_message(&self, message: &str) {
        self.bar.set_message(message.to_string());
    }

    /// Clears the bar, leaving the terminal as it was.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}
