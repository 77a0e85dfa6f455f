//! A command run to its end with what it cost: wall time and peak resident
//! memory (the kernel's `ru_maxrss` of the child, from `wait4`), for tests
//! that bound the memory a hostile input may take. Wall time is reported,
//! not asserted: a watchdog only kills a run that hangs.

use std::io::Read;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How a measured run ended.
#[derive(Debug)]
pub struct Measured {
    /// The exit code, or `None` when a signal ended it.
    pub code: Option<i32>,
    pub signal: Option<i32>,
    pub stdout: String,
    pub stderr: String,
    pub elapsed: Duration,
    /// Peak resident set of the child, bytes.
    pub max_rss: u64,
    /// The watchdog killed it.
    pub hung: bool,
}

impl Measured {
    pub fn max_rss_mb(&self) -> f64 {
        self.max_rss as f64 / 1e6
    }
}

/// Runs `cmd` with piped output; a run still going after `hang` is killed.
///
/// # Panics
/// When the command cannot start or `wait4` fails: the test is broken.
pub fn run_measured(cmd: &mut Command, hang: Duration) -> Measured {
    let start = Instant::now();
    // Reaped below by wait4, which std's `wait` cannot replace: only
    // wait4 returns the child's resource usage.
    #[allow(clippy::zombie_processes)]
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the command starts");
    let pid = child.id() as libc::pid_t;
    let pipe = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut s = Vec::new();
            let _ = r.read_to_end(&mut s);
            String::from_utf8_lossy(&s).into_owned()
        })
    };
    let out = pipe(Box::new(child.stdout.take().expect("piped stdout")));
    let err = pipe(Box::new(child.stderr.take().expect("piped stderr")));
    let done = Arc::new(AtomicBool::new(false));
    let hung = Arc::new(AtomicBool::new(false));
    let watchdog = {
        let (done, hung) = (done.clone(), hung.clone());
        std::thread::spawn(move || {
            while start.elapsed() < hang {
                if done.load(Ordering::SeqCst) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            if !done.load(Ordering::SeqCst) {
                hung.store(true, Ordering::SeqCst);
                // SAFETY: `pid` is our child, not yet reaped (done is false).
                unsafe { libc::kill(pid, libc::SIGKILL) };
            }
        })
    };
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value for wait4 to fill.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: pid is our child; status and usage are valid for writes.
    let got = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    done.store(true, Ordering::SeqCst);
    assert_eq!(got, pid, "wait4 failed: {}", std::io::Error::last_os_error());
    let elapsed = start.elapsed();
    let _ = watchdog.join();
    let exited = libc::WIFEXITED(status);
    Measured {
        code: exited.then(|| libc::WEXITSTATUS(status)),
        signal: libc::WIFSIGNALED(status).then(|| libc::WTERMSIG(status)),
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
        elapsed,
        // Linux reports kilobytes.
        max_rss: (usage.ru_maxrss.max(0) as u64) * 1024,
        hung: hung.load(Ordering::SeqCst),
    }
}
