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
                let peer = stream.peer_addr().map(|a| a.to_string()).unwrap_or(address);
                Ok(Opened { stream, peer })
            }
        };
        run_reconnecting(&mut outlet, &mut shutdown, self.backoff, open, self.read_size).await
    }
}
