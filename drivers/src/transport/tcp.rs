//! TCP client for the sonar's 7k record stream.

use super::{
    Backoff, DEFAULT_READ_SIZE, Outlet, ShutdownWatch, SourceExit, SourceMessage, SourceStats,
    reconnect::{Opened, run_reconnecting},
    secs,
};
use seafuse_config::SonarTcpConfig;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpStream;
use tokio::sync::mpsc;

/// A SYN to a powered-down sonar can hang for minutes; past this the attempt
/// counts as failed and the backoff schedule takes over.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// Connects to the sonar, reads, and on EOF or error reconnects with capped
/// exponential backoff ([`Backoff`], reset once a connection delivered data).
///
/// A reconnect loses no fully received record: every byte read before the
/// disconnect is delivered, then a [`super::SourceEvent::Disconnected`], so
/// the 7k decoder drops only the partial record cut by the disconnect.
///
/// Backpressure: awaits a full consumer (nothing dropped); while it waits the
/// socket is not read and TCP flow control slows the sonar.
#[derive(Debug)]
pub struct TcpSource {
    name: Arc<str>,
    address: String,
    backoff: Backoff,
    read_size: usize,
    stats: Arc<SourceStats>,
}

impl TcpSource {
    pub fn new(config: &SonarTcpConfig) -> Self {
        Self {
            name: config.name.as_str().into(),
            address: config.address.clone(),
            backoff: Backoff::new(secs(config.reconnect_initial_s), secs(config.reconnect_max_s)),
            read_size: DEFAULT_READ_SIZE,
            stats: SourceStats::new(),
        }
    }

    /// Overrides the read size (tests use tiny reads to split records).
    pub fn with_read_size(mut self, read_size: usize) -> Self {
        self.read_size = read_size.max(1);
        self
    }

    pub fn stats(&self) -> Arc<SourceStats> {
        self.stats.clone()
    }

    pub async fn run(
        self,
        tx: mpsc::Sender<SourceMessage>,
        mut shutdown: ShutdownWatch,
    ) -> SourceExit {
        let mut outlet = Outlet::new(self.name, tx, self.stats);
        let address = self.address;
        let open = || {
            let address = address.clone();
            async move {
                let stream = tokio::time::timeout(CONNECT_TIMEOUT, TcpStream::connect(&address))
                    .await
                    .map_err(|_| {
                        format!("connect to {address}: timed out after {CONNECT_TIMEOUT:?}")
                    })?
                    .map_err(|e| format!("connect to {address}: {e}"))?;
                // Small 7k records (attitude, position) should not wait for Nagle.
                let _ = stream.set_nodelay(true);
                set_keepalive(&stream);
                let peer = stream.peer_addr().map(|a| a.to_string()).unwrap_or(address);
                Ok(Opened { stream, peer })
            }
        };
        run_reconnecting(&mut outlet, &mut shutdown, self.backoff, open, self.read_size).await
    }
}

/// A cut cable sends no FIN: without keepalive the read would wait forever
/// (visible only as a stale age). With these settings the kernel fails the
/// read with `ETIMEDOUT` after ~8 s of silence from the peer's TCP stack,
/// and the normal reconnect path takes over. An alive sonar that is merely
/// not pinging answers the probes and is left alone.
fn set_keepalive(stream: &TcpStream) {
    use std::os::fd::AsRawFd;
    let fd = stream.as_raw_fd();
    let set = |level: libc::c_int, name: libc::c_int, value: libc::c_int| {
        // SAFETY: `fd` is an open TCP socket for the duration of the call and
        // `value` is a live c_int of the size passed.
        unsafe {
            libc::setsockopt(
                fd,
                level,
                name,
                (&value as *const libc::c_int).cast(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        }
    };
    // Best effort: failing to set these only loses early dead-link detection.
    let _ = set(libc::SOL_SOCKET, libc::SO_KEEPALIVE, 1);
    let _ = set(libc::IPPROTO_TCP, libc::TCP_KEEPIDLE, KEEPALIVE_IDLE_S);
    let _ = set(libc::IPPROTO_TCP, libc::TCP_KEEPINTVL, 1);
    let _ = set(libc::IPPROTO_TCP, libc::TCP_KEEPCNT, 3);
}

const KEEPALIVE_IDLE_S: libc::c_int = 5;

#[cfg(test)]
mod tests {
    #[tokio::test]
    async fn keepalive_is_switched_on() {
        use std::os::fd::AsRawFd;
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let stream = super::TcpStream::connect(listener.local_addr().unwrap()).await.unwrap();
        super::set_keepalive(&stream);
        let get = |level, name| {
            let mut v: libc::c_int = 0;
            let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
            // SAFETY: valid socket, `v`/`len` live and sized.
            let rc = unsafe {
                libc::getsockopt(
                    stream.as_raw_fd(),
                    level,
                    name,
                    (&mut v as *mut libc::c_int).cast(),
                    &mut len,
                )
            };
            assert_eq!(rc, 0);
            v
        };
        assert_eq!(get(libc::SOL_SOCKET, libc::SO_KEEPALIVE), 1);
        assert_eq!(get(libc::IPPROTO_TCP, libc::TCP_KEEPIDLE), super::KEEPALIVE_IDLE_S);
        assert_eq!(get(libc::IPPROTO_TCP, libc::TCP_KEEPCNT), 3);
    }
}
