//! UDP listener for navigation broadcast (NMEA datagrams) on the vehicle LAN.

use super::{
    Outlet, ShutdownWatch, SourceEvent, SourceExit, SourceMessage, SourceStats, shutdown_signalled,
};
use crate::RxTime;
use bytes::Bytes;
use seafuse_config::{UdpPeer, UdpSensorConfig, peer_allowed};
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::net::UdpSocket;
use tokio::sync::mpsc;

/// Largest UDP payload; a datagram is never split across chunks.
const MAX_DATAGRAM: usize = 65_536;

/// Listens on the configured address; each datagram is one [`super::RawChunk`].
///
/// Bound in [`UdpSource::bind`], before the task starts, so a wrong address
/// fails at start-up with a clear error rather than inside a retry loop.
///
/// Trusts no sender it was not told of: with an `allow` list, a datagram
/// from anyone else is dropped unread and counted in `rejected_datagrams`,
/// so a stray or hostile broadcaster on the LAN never reaches the log or
/// the parser.
///
/// Backpressure: none is possible (a sender cannot be slowed), so a
/// datagram that finds this source's queue full is dropped and counted in
/// `dropped_chunks` instead of waiting; waiting would only move the loss
/// into the kernel's receive buffer, where nobody counts it. The queue is
/// this source's own, so a flood fills only it. Receive errors (e.g.
/// ICMP-induced `ECONNREFUSED`) are counted and reading continues.
#[derive(Debug)]
pub struct UdpSource {
    name: Arc<str>,
    socket: UdpSocket,
    /// `None`: every sender.
    allow: Option<Vec<UdpPeer>>,
    stats: Arc<SourceStats>,
}

/// Binding the configured address failed.
#[derive(Debug, thiserror::Error)]
#[error("UDP sensor {name}: cannot bind {bind}: {source}")]
pub struct UdpBindError {
    pub name: String,
    pub bind: String,
    pub source: std::io::Error,
}

impl UdpSource {
    pub async fn bind(config: &UdpSensorConfig) -> Result<Self, UdpBindError> {
        let err =
            |source| UdpBindError { name: config.name.clone(), bind: config.bind.clone(), source };
        let socket = UdpSocket::bind(&config.bind).await.map_err(err)?;
        Ok(Self {
            name: config.name.as_str().into(),
            socket,
            allow: config.allowed_peers(),
            stats: SourceStats::new(),
        })
    }

    /// The address actually bound (port 0 in tests becomes a real port).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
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
        let peer = self.socket.local_addr().map(|a| format!("udp listen {a}")).unwrap_or_default();
        if let Err(stop) = outlet.event(SourceEvent::Connected { peer }, &mut shutdown).await {
            return stop.into();
        }
        let mut buf = vec![0u8; MAX_DATAGRAM];
        loop {
            let received = tokio::select! {
                r = self.socket.recv_from(&mut buf) => r,
                _ = shutdown_signalled(&mut shutdown) => return SourceExit::Shutdown,
            };
            let rx = RxTime::now();
            match received {
                Ok((_, from)) if !peer_allowed(self.allow.as_deref(), from) => {
                    outlet.stats().record_rejected();
                }
                Ok((n, _)) => {
                    let bytes = Bytes::copy_from_slice(buf.get(..n).unwrap_or_default());
                    if let Err(stop) = outlet.chunk_or_drop(rx, bytes) {
                        return stop.into();
                    }
                }
                Err(e) => {
                    outlet.stats().record_io_error(&format!("recv: {e}"));
                    // A persistent error must not spin a core.
                    if super::sleep_or_shutdown(std::time::Duration::from_millis(10), &mut shutdown)
                        .await
                    {
                        return SourceExit::Shutdown;
                    }
                }
            }
        }
    }
}
