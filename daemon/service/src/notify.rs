//! The systemd notification protocol (`sd_notify`), spoken directly: one
//! datagram per message to the socket named in `NOTIFY_SOCKET`.
//!
//! `READY=1` once sources are open, `STATUS=` with a one-line summary, and
//! `WATCHDOG=1` only when the pipeline has made progress since the last
//! ping, so a stuck pipeline lets systemd's watchdog fire.

use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::Duration;

/// A connection to systemd's notification socket; absent outside systemd.
#[derive(Debug)]
pub struct Notifier {
    socket: UnixDatagram,
    addr: SocketAddr,
}

impl Notifier {
    /// From `NOTIFY_SOCKET`; `None` when not started by systemd or the
    /// address is unusable (notification is best-effort by design).
    pub fn from_env() -> Option<Self> {
        let path = std::env::var_os("NOTIFY_SOCKET")?;
        let bytes = std::os::unix::ffi::OsStrExt::as_bytes(path.as_os_str()).to_vec();
        let addr = match bytes.split_first() {
            Some((b'@', name)) => SocketAddr::from_abstract_name(name).ok()?,
            Some(_) => SocketAddr::from_pathname(std::path::Path::new(&path)).ok()?,
            None => return None,
        };
        let socket = UnixDatagram::unbound().ok()?;
        Some(Self { socket, addr })
    }

    /// To the datagram socket at `path` (what `NOTIFY_SOCKET` names).
    pub fn to_path(path: &std::path::Path) -> std::io::Result<Self> {
        let addr = SocketAddr::from_pathname(path)?;
        Ok(Self { socket: UnixDatagram::unbound()?, addr })
    }

    fn send(&self, message: &str) -> std::io::Result<()> {
        self.socket.send_to_addr(message.as_bytes(), &self.addr).map(|_| ())
    }

    pub fn ready(&self) -> std::io::Result<()> {
        self.send("READY=1")
    }

    /// One line; newlines would start a new assignment, so they are replaced.
    pub fn status(&self, line: &str) -> std::io::Result<()> {
        self.send(&format!("STATUS={}", line.replace('\n', " ")))
    }

    pub fn watchdog(&self) -> std::io::Result<()> {
        self.send("WATCHDOG=1")
    }

    pub fn stopping(&self) -> std::io::Result<()> {
        self.send("STOPPING=1")
    }
}

/// The watchdog period systemd asked for (`WATCHDOG_USEC`), if any; ping at half of it.
pub fn watchdog_period() -> Option<Duration> {
    let usec: u64 = std::env::var("WATCHDOG_USEC").ok()?.parse().ok()?;
    (usec > 0).then(|| Duration::from_micros(usec))
}

/// Decides whether to ping the watchdog: only if the pipeline's progress
/// counter moved since the last decision.
#[derive(Debug, Default)]
pub struct WatchdogGate {
    last_progress: Option<u64>,
}

impl WatchdogGate {
    /// True when `progress` differs from what it was at the previous call.
    pub fn should_ping(&mut self, progress: u64) -> bool {
        let moved = self.last_progress != Some(progress);
        self.last_progress = Some(progress);
        moved
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stuck_pipeline_stops_the_pings() {
        let mut gate = WatchdogGate::default();
        assert!(gate.should_ping(1));
        assert!(gate.should_ping(2));
        assert!(!gate.should_ping(2));
        assert!(!gate.should_ping(2));
        assert!(gate.should_ping(3));
    }
}
