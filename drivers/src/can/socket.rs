//! The SocketCAN transport: frame sockets and the reconnecting source.

use super::CAN_FRAME_LEN;
use crate::RxTime;
use crate::transport::{
    Backoff, Outlet, ShutdownWatch, SourceEvent, SourceExit, SourceMessage, SourceStats, Stop,
    shutdown_signalled, sleep_or_shutdown,
};
use bytes::Bytes;
use seafuse_config::CanConfig;
use std::os::fd::{AsRawFd, FromRawFd, IntoRawFd, OwnedFd};
use std::sync::Arc;
use tokio::io::unix::AsyncFd;
use tokio::sync::mpsc;

/// A socket that yields one `struct can_frame` per read: a SocketCAN raw
/// socket on the vehicle, or (in tests, where the kernel has no CAN) one end
/// of a `socketpair(AF_UNIX, SOCK_SEQPACKET)`, which keeps the same
/// one-record-per-read semantics.
#[derive(Debug)]
pub struct CanFrameSocket {
    fd: AsyncFd<OwnedFd>,
}

/// What one read from a [`CanFrameSocket`] gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CanRead {
    Frame([u8; CAN_FRAME_LEN]),
    /// A record of another size (e.g. a 72-byte CAN FD frame).
    WrongSize(usize),
    /// The peer closed (socketpair only; a CAN socket never does).
    Closed,
}

impl CanFrameSocket {
    /// Wraps an already-open socket; sets it non-blocking. Must be called
    /// inside a tokio runtime.
    pub fn from_fd(fd: OwnedFd) -> std::io::Result<Self> {
        let raw = fd.as_raw_fd();
        // SAFETY: `raw` is an open fd owned by `fd` for the whole call.
        let flags = unsafe { libc::fcntl(raw, libc::F_GETFL) };
        if flags < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: as above; only adds O_NONBLOCK.
        if unsafe { libc::fcntl(raw, libc::F_SETFL, flags | libc::O_NONBLOCK) } < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: an `OwnedFd` is open and always reports the same fd; the
        // AsyncFd owns it until dropped.
        let fd = unsafe { AsyncFd::register_with_interest(fd, tokio::io::Interest::READABLE) }?;
        Ok(Self { fd })
    }

    /// Opens a SocketCAN raw socket bound to `interface` (e.g. `can0`).
    pub fn open_interface(interface: &str) -> std::io::Result<Self> {
        use socketcan::Socket;
        let socket = socketcan::CanSocket::open(interface)?;
        // SAFETY: `into_raw_fd` hands over sole ownership of an open fd.
        let fd = unsafe { OwnedFd::from_raw_fd(socket.into_raw_fd()) };
        Self::from_fd(fd)
    }

    /// Waits for the next record.
    pub async fn recv(&self) -> std::io::Result<CanRead> {
        // Room for a CAN FD frame so one is recognised rather than truncated
        // into something that looks like a classic frame.
        let mut buf = [0u8; 72];
        loop {
            let mut guard = self.fd.readable().await?;
            let result = guard.try_io(|fd| {
                // SAFETY: `buf` is writable for its full length; fd is open.
                let n = unsafe {
                    libc::recv(fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len(), libc::MSG_TRUNC)
                };
                if n < 0 { Err(std::io::Error::last_os_error()) } else { Ok(n as usize) }
            });
            match result {
                Ok(Ok(0)) => return Ok(CanRead::Closed),
                Ok(Ok(n)) if n == CAN_FRAME_LEN => {
                    let mut frame = [0u8; CAN_FRAME_LEN];
                    frame.copy_from_slice(&buf[..CAN_FRAME_LEN]);
                    return Ok(CanRead::Frame(frame));
                }
                Ok(Ok(n)) => return Ok(CanRead::WrongSize(n)),
                Ok(Err(e)) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Ok(Err(e)) => return Err(e),
                Err(_would_block) => continue,
            }
        }
    }
}

/// Opens (or reopens) the socket a [`CanSource`] reads, naming it for events.
pub type CanOpener = Box<dyn FnMut() -> std::io::Result<(CanFrameSocket, String)> + Send>;

/// Reads CAN frames into the raw stream: one chunk per frame (16 bytes, the
/// wire form), so each frame has its own receive time in the log.
///
/// On a socket error (interface down) the socket is closed and reopened on
/// a capped backoff, counted as a reconnect. Records of the wrong size are
/// counted as I/O errors and skipped (a raw CAN socket without
/// `CAN_RAW_FD_FRAMES` never produces them).
///
/// Backpressure: awaits a full consumer (nothing dropped by us); meanwhile
/// the socket's receive buffer fills and then the kernel drops frames,
/// counted by the kernel (`ip -s link show can0`).
pub struct CanSource {
    name: Arc<str>,
    opener: CanOpener,
    backoff: Backoff,
    stats: Arc<SourceStats>,
}

impl std::fmt::Debug for CanSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CanSource").field("name", &self.name).finish_non_exhaustive()
    }
}

impl CanSource {
    /// The configured SocketCAN interface.
    pub fn new(config: &CanConfig) -> Self {
        let interface = config.interface.clone();
        let opener: CanOpener = Box::new(move || {
            CanFrameSocket::open_interface(&interface).map(|s| (s, interface.clone())).map_err(
                |e| std::io::Error::new(e.kind(), format!("CAN interface {interface}: {e}")),
            )
        });
        Self::with_opener(&config.name, config, opener)
    }

    /// Any socket source, e.g. socketpairs in tests; `opener` is called for
    /// the first open and for every reopen.
    pub fn with_opener(name: &str, config: &CanConfig, opener: CanOpener) -> Self {
        Self {
            name: name.into(),
            opener,
            backoff: Backoff::new(
                crate::transport::secs(config.reopen_initial_s),
                crate::transport::secs(config.reopen_max_s),
            ),
            stats: SourceStats::new(),
        }
    }

    pub fn stats(&self) -> Arc<SourceStats> {
        self.stats.clone()
    }

    pub async fn run(
        mut self,
        tx: mpsc::Sender<SourceMessage>,
        mut shutdown: ShutdownWatch,
    ) -> SourceExit {
        let mut outlet = Outlet::new(self.name.clone(), tx, self.stats.clone());
        loop {
            if *shutdown.borrow() {
                return SourceExit::Shutdown;
            }
            let reason = match (self.opener)() {
                Err(e) => {
                    let reason = e.to_string();
                    outlet.stats().record_open_failure(&reason);
                    reason
                }
                Ok((socket, peer)) => {
                    if let Err(stop) =
                        outlet.event(SourceEvent::Connected { peer }, &mut shutdown).await
                    {
                        return stop.into();
                    }
                    let before = outlet.stats().snapshot(0).bytes;
                    let reason = match read_frames(&socket, &mut outlet, &mut shutdown).await {
                        Ok(reason) => reason,
                        Err(Stop::Closed) => return SourceExit::ReceiverClosed,
                        Err(Stop::Shutdown) => {
                            let event = SourceEvent::Disconnected { reason: "shutdown".into() };
                            let _ = outlet.event(event, &mut shutdown).await;
                            return SourceExit::Shutdown;
                        }
                    };
                    drop(socket);
                    let event = SourceEvent::Disconnected { reason: reason.clone() };
                    if let Err(stop) = outlet.event(event, &mut shutdown).await {
                        return stop.into();
                    }
                    if outlet.stats().snapshot(0).bytes > before {
                        self.backoff.reset();
                    }
                    reason
                }
            };
            let delay = self.backoff.next_delay();
            let event = SourceEvent::Reconnecting {
                attempt: self.backoff.attempt(),
                delay_ms: u64::try_from(delay.as_millis()).unwrap_or(u64::MAX),
                reason,
            };
            if let Err(stop) = outlet.event(event, &mut shutdown).await {
                return stop.into();
            }
            if sleep_or_shutdown(delay, &mut shutdown).await {
                return SourceExit::Shutdown;
            }
        }
    }
}

/// Reads until the socket fails or closes; `Ok(reason)` says why.
async fn read_frames(
    socket: &CanFrameSocket,
    outlet: &mut Outlet,
    shutdown: &mut ShutdownWatch,
) -> Result<String, Stop> {
    loop {
        let read = tokio::select! {
            r = socket.recv() => r,
            _ = shutdown_signalled(shutdown) => return Err(Stop::Shutdown),
        };
        let rx = RxTime::now();
        match read {
            Ok(CanRead::Frame(wire)) => {
                outlet.chunk(rx, Bytes::copy_from_slice(&wire), shutdown).await?;
            }
            Ok(CanRead::WrongSize(n)) => {
                outlet
                    .stats()
                    .record_io_error(&format!("{n}-byte record is not a classic CAN frame"));
            }
            Ok(CanRead::Closed) => return Ok("socket closed".into()),
            Err(e) => {
                let reason = format!("read error: {e}");
                outlet.stats().record_io_error(&reason);
                return Ok(reason);
            }
        }
    }
}
