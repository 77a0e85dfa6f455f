//! Where the service's own messages go, and how they look.
//!
//! Under systemd, stderr is a stream into the journal. Each line then
//! starts with its syslog priority, `<3>` error, `<4>` warning, `<6>` info,
//! `<7>` debug (sd-daemon(3)), which journald reads by default
//! (`SyslogLevelPrefix=yes`), so `journalctl -u seafused -p warning`
//! shows the warnings. Chosen over sending to the journal's socket
//! (`tracing-journald`): no extra dependency, nothing to open inside the
//! unit's sandbox, and the same stream whether or not journald is there;
//! the cost, structured fields as separate journal fields, is small for a
//! service whose fields are already in the text.
//!
//! The journal is recognised as systemd.exec(5) says: `$JOURNAL_STREAM` is
//! `device:inode` of the stream, and it must match stderr's, since a child
//! whose stderr was redirected inherits the variable but not the stream.
//! Colour only on a terminal: the journal, a file or a test's pipe get
//! plain text. The journal stamps each line itself, so no time there.
//!
//! Warnings and errors also go on the MCAP `/log` topic
//! ([`seafuse_service::log_layer`]), whatever `RUST_LOG` lets through.

use seafuse_service::log_layer::LogLayer;
use std::io::{self, IsTerminal, Write};
use std::os::fd::AsFd;
use std::os::unix::fs::MetadataExt;
use tracing::{Level, Metadata};
use tracing_subscriber::filter::{EnvFilter, LevelFilter};
use tracing_subscriber::fmt::MakeWriter;
use tracing_subscriber::layer::{Layer, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;

/// What stderr is connected to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// A person's terminal: colour and time stamps.
    Terminal,
    /// A file or a pipe: plain text with time stamps.
    Plain,
    /// systemd's journal stream: priority prefixes, no time stamps.
    Journal,
}

/// Picks the output from `$JOURNAL_STREAM`, stderr's `(device, inode)` and
/// whether stderr is a terminal.
pub fn select(journal_stream: Option<&str>, stderr: Option<(u64, u64)>, terminal: bool) -> Output {
    let journal = journal_stream
        .and_then(|v| v.split_once(':'))
        .and_then(|(dev, ino)| Some((dev.trim().parse::<u64>().ok()?, ino.trim().parse().ok()?)));
    match (journal, stderr) {
        (Some(j), Some(s)) if j == s => Output::Journal,
        _ if terminal => Output::Terminal,
        _ => Output::Plain,
    }
}

fn stderr_id() -> Option<(u64, u64)> {
    let fd = io::stderr().as_fd().try_clone_to_owned().ok()?;
    let meta = std::fs::File::from(fd).metadata().ok()?;
    Some((meta.dev(), meta.ino()))
}

/// The sd-daemon(3) prefix of a message at `level`.
pub fn priority(level: &Level) -> &'static [u8] {
    match *level {
        Level::ERROR => b"<3>",
        Level::WARN => b"<4>",
        Level::INFO => b"<6>",
        _ => b"<7>",
    }
}

/// Appends `buf` to `out` with `prefix` at the start of every line;
/// `line_start` carries over between calls. Every line of a message that
/// spans several gets the prefix, or journald would take the rest as info.
pub fn prefix_lines(prefix: &[u8], line_start: &mut bool, buf: &[u8], out: &mut Vec<u8>) {
    for line in buf.split_inclusive(|b| *b == b'\n') {
        if *line_start {
            out.extend_from_slice(prefix);
        }
        out.extend_from_slice(line);
        *line_start = line.ends_with(b"\n");
    }
}

/// stderr, with priority prefixes in journal mode.
struct Stderr {
    journal: bool,
}

struct Prefixed {
    prefix: Option<&'static [u8]>,
    line_start: bool,
}

impl Write for Prefixed {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let Some(prefix) = self.prefix else { return io::stderr().write(buf) };
        let mut out = Vec::with_capacity(buf.len() + 8);
        prefix_lines(prefix, &mut self.line_start, buf, &mut out);
        // One write per event, so lines from two threads never interleave.
        io::stderr().write_all(&out)?;
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        io::stderr().flush()
    }
}

impl<'a> MakeWriter<'a> for Stderr {
    type Writer = Prefixed;

    fn make_writer(&'a self) -> Prefixed {
        Prefixed { prefix: self.journal.then_some(b"<6>".as_slice()), line_start: true }
    }

    fn make_writer_for(&'a self, meta: &Metadata<'_>) -> Prefixed {
        Prefixed { prefix: self.journal.then(|| priority(meta.level())), line_start: true }
    }
}

/// Installs the process's subscriber: `RUST_LOG` (default `info`) on
/// stderr as [`select`] finds it, and WARN and above to `/log`.
pub fn init() {
    let journal_stream = std::env::var("JOURNAL_STREAM").ok();
    let output = select(journal_stream.as_deref(), stderr_id(), io::stderr().is_terminal());
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(Stderr { journal: output == Output::Journal })
        .with_ansi(output == Output::Terminal);
    let fmt = match output {
        Output::Journal => fmt.without_time().with_filter(filter).boxed(),
        Output::Terminal | Output::Plain => fmt.with_filter(filter).boxed(),
    };
    let _ = tracing_subscriber::registry()
        .with(fmt)
        .with(LogLayer::global().with_filter(LevelFilter::WARN))
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_journal_only_when_the_stream_is_stderr() {
        let stderr = Some((64769, 1234));
        assert_eq!(select(Some("64769:1234"), stderr, false), Output::Journal);
        // Inherited by a child whose stderr went elsewhere.
        assert_eq!(select(Some("64769:999"), stderr, false), Output::Plain);
        assert_eq!(select(Some("64769:999"), stderr, true), Output::Terminal);
        assert_eq!(select(None, stderr, false), Output::Plain);
        assert_eq!(select(None, stderr, true), Output::Terminal);
        assert_eq!(select(Some("garbage"), stderr, false), Output::Plain);
        assert_eq!(select(Some("64769:1234"), None, false), Output::Plain);
    }

    #[test]
    fn every_line_gets_its_priority() {
        let mut out = Vec::new();
        let mut start = true;
        prefix_lines(priority(&Level::WARN), &mut start, b"one\ntwo ", &mut out);
        prefix_lines(priority(&Level::WARN), &mut start, b"still two\n", &mut out);
        assert_eq!(out, b"<4>one\n<4>two still two\n");
        assert!(start);
        assert_eq!(priority(&Level::ERROR), b"<3>");
        assert_eq!(priority(&Level::INFO), b"<6>");
        assert_eq!(priority(&Level::DEBUG), b"<7>");
    }
}
