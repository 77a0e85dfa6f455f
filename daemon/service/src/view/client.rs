//! One viewer's connection: the handshake (which must offer the Foxglove
//! subprotocol), then its queues out to the socket and its requests in to
//! the hub. A viewer that stops reading blocks only its own writer here.

use super::hub::{Admit, Full, Hub};
use super::protocol::{self, Level, SUBPROTOCOL};
use futures_util::{SinkExt, StreamExt};
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::{HeaderValue, StatusCode};

/// How long a viewer may take; tests make them short.
#[derive(Debug, Clone, Copy)]
pub(super) struct Timeouts {
    /// A connection that has not finished its handshake by then is closed.
    pub handshake: Duration,
    /// A send whose bytes the socket takes none of for this long ends the
    /// viewer: one left half-open by a cut tether never reads again. It is
    /// "no progress for", not a deadline for the whole message: the model
    /// (~21 MB) takes minutes on a radio link.
    pub send: Duration,
    /// How often a viewer is pinged (between messages).
    pub ping: Duration,
    /// A viewer we hear nothing from for this long is gone, even with
    /// nothing to send it. Its socket taking bytes it had no room for
    /// counts as hearing from it: a viewer busy receiving one large message
    /// gets no ping (they go between messages) and so sends no pong.
    pub idle: Duration,
}

impl Default for Timeouts {
    fn default() -> Self {
        Self {
            handshake: Duration::from_secs(5),
            send: Duration::from_secs(60),
            ping: Duration::from_secs(15),
            idle: Duration::from_secs(60),
        }
    }
}

/// When the connection last moved bytes, as seen by its writes.
struct Progress {
    base: Instant,
    /// Nanoseconds after `base`: the last write the socket took.
    wrote: AtomicU64,
    /// The last write taken after the socket had been full: the peer read.
    drained: AtomicU64,
}

impl Progress {
    fn new() -> Self {
        Self { base: Instant::now(), wrote: AtomicU64::new(0), drained: AtomicU64::new(0) }
    }

    fn stamp(&self, at: &AtomicU64) {
        let ns = u64::try_from(self.base.elapsed().as_nanos()).unwrap_or(u64::MAX);
        at.store(ns, Ordering::Relaxed);
    }

    fn at(&self, at: &AtomicU64) -> Instant {
        self.base + Duration::from_nanos(at.load(Ordering::Relaxed))
    }
}

/// The viewer's socket, telling [`Progress`] when a write goes through.
struct Watched<T> {
    inner: T,
    progress: Arc<Progress>,
    /// The last write found the socket full.
    blocked: bool,
}

impl<T: AsyncRead + Unpin> AsyncRead for Watched<T> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for Watched<T> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let this = &mut *self;
        let r = Pin::new(&mut this.inner).poll_write(cx, buf);
        match &r {
            Poll::Ready(Ok(n)) if *n > 0 => {
                this.progress.stamp(&this.progress.wrote);
                // Room again after a full socket: the peer has read (its
                // window opens only as it reads). Bytes going into a socket
                // with room prove nothing: a dead peer's takes pings for long.
                if std::mem::take(&mut this.blocked) {
                    this.progress.stamp(&this.progress.drained);
                }
            }
            Poll::Pending => this.blocked = true,
            _ => {}
        }
        r
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// A connection's place in the hub's count until it is a viewer or gone.
struct Admission {
    hub: Arc<Mutex<Hub>>,
    admitted: Admit,
}

impl Drop for Admission {
    fn drop(&mut self) {
        lock(&self.hub).release(self.admitted);
    }
}

pub(super) fn lock(hub: &Mutex<Hub>) -> MutexGuard<'_, Hub> {
    match hub.lock() {
        Ok(g) => g,
        Err(poisoned) => poisoned.into_inner(),
    }
}

#[allow(clippy::result_large_err)] // the signature tungstenite's callback has
fn choose_subprotocol(
    request: &Request,
    mut response: Response,
) -> Result<Response, ErrorResponse> {
    let offered = request
        .headers()
        .get_all("sec-websocket-protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if !offered {
        let mut refusal =
            ErrorResponse::new(Some(format!("offer the {SUBPROTOCOL} subprotocol\n")));
        *refusal.status_mut() = StatusCode::BAD_REQUEST;
        return Err(refusal);
    }
    response.headers_mut().insert("sec-websocket-protocol", HeaderValue::from_static(SUBPROTOCOL));
    Ok(response)
}

/// What a viewer may send: subscribe and unsubscribe requests are a few
/// hundred bytes, so anything near tungstenite's default 64 MiB is not a
/// viewer's request, and is refused before it is buffered.
const MAX_CLIENT_MESSAGE: usize = 64 << 10;

fn limits() -> tokio_tungstenite::tungstenite::protocol::WebSocketConfig {
    tokio_tungstenite::tungstenite::protocol::WebSocketConfig::default()
        .max_message_size(Some(MAX_CLIENT_MESSAGE))
        .max_frame_size(Some(MAX_CLIENT_MESSAGE))
}

pub(super) async fn serve(
    stream: TcpStream,
    peer: std::net::SocketAddr,
    hub: Arc<Mutex<Hub>>,
    t: Timeouts,
) {
    let admitted = lock(&hub).admit();
    if admitted == Admit::Drop {
        tracing::warn!("live view: {peer} closed: too many connections at once");
        return;
    }
    let mut admission = Some(Admission { hub: hub.clone(), admitted });
    let _ = stream.set_nodelay(true);
    let progress = Arc::new(Progress::new());
    let stream = Watched { inner: stream, progress: progress.clone(), blocked: false };
    let ws = match tokio::time::timeout(
        t.handshake,
        tokio_tungstenite::accept_hdr_async_with_config(stream, choose_subprotocol, Some(limits())),
    )
    .await
    {
        Ok(Ok(ws)) => ws,
        Ok(Err(e)) => {
            tracing::info!("live view: {peer}: handshake refused: {e}");
            return;
        }
        Err(_) => {
            tracing::info!("live view: {peer}: no handshake within {:?}", t.handshake);
            return;
        }
    };
    let (mut sink, mut requests) = ws.split();
    let joined = match admitted {
        Admit::Viewer => {
            // The slot passes to the viewer: nothing to give back.
            if let Some(mut a) = admission.take() {
                a.admitted = Admit::Drop;
            }
            lock(&hub).join()
        }
        // Refused: its place is held (`admission`) until it is told.
        _ => Err(Full(lock(&hub).max_viewers())),
    };
    let (id, mut queues) = match joined {
        Ok(j) => j,
        Err(Full(max)) => {
            tracing::warn!("live view: {peer} refused: {max} viewers already connected");
            let text =
                format!("this vehicle serves at most {max} viewers at once; try again later");
            let refusal = Message::Text(protocol::status(Level::Error, &text).into());
            if send(&mut sink, refusal, peer, &progress, t.send).await {
                let _ = tokio::time::timeout(t.handshake, sink.close()).await;
            }
            return;
        }
    };
    tracing::info!("live view: {peer} connected");
    let counters = lock(&hub).counters();
    let count_sent = || counters.sent.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let writer = async {
        let first = tokio::time::Instant::now() + t.ping;
        let mut ping = tokio::time::interval_at(first, t.ping);
        ping.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            // Protocol text first: a viewer must know a channel before its data.
            let out = tokio::select! {
                biased;
                Some(text) = queues.control.recv() => Message::Text(text.into()),
                _ = ping.tick() => Message::Ping(Default::default()),
                // Kept messages (the model) before live data, and never dropped.
                () = queues.kept.ready.notified() => {
                    let mut sent = true;
                    for frame in queues.kept.take() {
                        let frame = Message::Binary(frame.into());
                        sent = send(&mut sink, frame, peer, &progress, t.send).await;
                        if !sent {
                            break;
                        }
                        count_sent();
                    }
                    if !sent {
                        break;
                    }
                    continue;
                }
                Some(frame) = queues.data.recv() => Message::Binary(frame.into()),
                else => break,
            };
            let data = matches!(out, Message::Binary(_));
            if !send(&mut sink, out, peer, &progress, t.send).await {
                break;
            }
            if data {
                count_sent();
            }
        }
    };
    let reader = async {
        let mut heard = Instant::now();
        loop {
            let deadline = heard.max(progress.at(&progress.drained)) + t.idle;
            let next = tokio::time::timeout_at(deadline.into(), requests.next());
            let m = match next.await {
                Ok(Some(Ok(m))) => m,
                Ok(_) => break,
                // It read meanwhile: a new deadline.
                Err(_) if progress.at(&progress.drained) + t.idle > Instant::now() => continue,
                Err(_) => {
                    tracing::info!("live view: {peer}: nothing heard for {:?}", t.idle);
                    break;
                }
            };
            heard = Instant::now();
            match m {
                Message::Text(t) => lock(&hub).on_text(id, t.as_str()),
                Message::Close(_) => break,
                _ => {}
            }
        }
    };
    tokio::select! {
        () = writer => {}
        () = reader => {}
    }
    let dropped = lock(&hub).leave(id);
    tracing::info!("live view: {peer} left; {dropped} messages dropped for it being slow");
}

/// Sends one message, for as long as the socket keeps taking its bytes
/// (no more than `timeout` without progress); false: the viewer is gone.
async fn send<S>(
    sink: &mut S,
    m: Message,
    peer: std::net::SocketAddr,
    progress: &Progress,
    timeout: Duration,
) -> bool
where
    S: futures_util::Sink<Message> + Unpin,
{
    let started = Instant::now();
    let sending = sink.send(m);
    tokio::pin!(sending);
    loop {
        let deadline = started.max(progress.at(&progress.wrote)) + timeout;
        match tokio::time::timeout_at(deadline.into(), &mut sending).await {
            Ok(r) => return r.is_ok(),
            Err(_) if progress.at(&progress.wrote) + timeout > Instant::now() => continue,
            Err(_) => {
                tracing::info!("live view: {peer}: nothing taken for {timeout:?}");
                return false;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::view::protocol::Advertised;
    use crate::view::tap::{ViewEvent, Wanted};
    use std::io::{Read, Write};
    use tokio_tungstenite::tungstenite;
    use tungstenite::client::IntoClientRequest;

    const BIG: usize = 24 << 20;

    fn short() -> Timeouts {
        let t = Duration::from_millis(400);
        Timeouts { handshake: Duration::from_secs(5), send: t, ping: t / 2, idle: t }
    }

    /// A hub with one latched channel holding a message of `BIG` bytes.
    fn hub() -> Arc<Mutex<Hub>> {
        let mut hub = Hub::new("t".into(), 4, 16, Arc::new(Wanted::default()));
        let advertise = Some(Advertised {
            id: 1,
            topic: "/model/points".into(),
            encoding: "json".into(),
            schema_name: "foxglove.PointCloud".into(),
            schema_encoding: "jsonschema".into(),
            schema: "{}".into(),
        });
        let data = vec![b' '; BIG];
        hub.on_event(ViewEvent::Kept {
            advertise,
            channel: 1,
            latched: true,
            log_time_ns: 1,
            data,
        });
        Arc::new(Mutex::new(hub))
    }

    /// A viewer's socket that reads a little at a time: a slow link.
    struct Slow(std::net::TcpStream, Option<Duration>);

    impl Read for Slow {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            if let Some(pause) = self.1 {
                std::thread::sleep(pause);
            }
            let n = buf.len().min(16 << 10);
            self.0.read(&mut buf[..n])
        }
    }

    impl Write for Slow {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.write(buf)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            self.0.flush()
        }
    }

    /// Connects, subscribes to the latched channel; `pause` between reads.
    fn viewer(addr: std::net::SocketAddr, pause: Option<Duration>) -> tungstenite::WebSocket<Slow> {
        let stream = std::net::TcpStream::connect(addr).unwrap();
        let mut request = format!("ws://{addr}/").into_client_request().unwrap();
        request
            .headers_mut()
            .insert("sec-websocket-protocol", HeaderValue::from_static(SUBPROTOCOL));
        let config = tungstenite::protocol::WebSocketConfig::default()
            .max_message_size(Some(64 << 20))
            .max_frame_size(Some(64 << 20));
        let (mut ws, _) =
            tungstenite::client::client_with_config(request, Slow(stream, None), Some(config))
                .unwrap();
        let subscribe = r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":1}]}"#;
        ws.send(Message::Text(subscribe.into())).unwrap();
        ws.get_mut().1 = pause;
        ws
    }

    async fn start(hub: Arc<Mutex<Hub>>) -> (std::net::SocketAddr, tokio::task::JoinHandle<()>) {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let task = tokio::spawn(async move {
            let (stream, peer) = listener.accept().await.unwrap();
            serve(stream, peer, hub, short()).await;
        });
        (addr, task)
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_slow_but_steady_viewer_gets_a_big_latched_message_and_stays() {
        let (addr, task) = start(hub()).await;
        let reading = tokio::task::spawn_blocking(move || {
            // About 16 KiB a millisecond: the message takes seconds, ten
            // times the send and idle timeouts, past what the sockets buffer.
            let mut ws = viewer(addr, Some(Duration::from_millis(1)));
            let started = Instant::now();
            loop {
                match ws.read().unwrap() {
                    Message::Binary(b) if b.len() > BIG => return (ws, started.elapsed()),
                    _ => {}
                }
            }
        });
        let (mut ws, took) = reading.await.unwrap();
        assert!(took > 2 * short().idle, "the test needs a slow link: {took:?}");
        assert!(!task.is_finished(), "a viewer receiving steadily was closed");
        // Past it, pings and pongs keep it.
        let until = Instant::now() + 3 * short().idle;
        let kept = tokio::task::spawn_blocking(move || {
            ws.get_mut().0.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
            while Instant::now() < until {
                let _ = ws.read();
            }
            ws
        });
        let ws = kept.await.unwrap();
        assert!(!task.is_finished(), "a viewer answering pings was closed");
        drop(ws);
        tokio::time::timeout(Duration::from_secs(10), task).await.unwrap().unwrap();
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_peer_that_never_reads_is_closed() {
        let (addr, task) = start(hub()).await;
        // Connects, subscribes, then reads nothing, as a cut tether.
        let ws = tokio::task::spawn_blocking(move || viewer(addr, None)).await.unwrap();
        let started = Instant::now();
        tokio::time::timeout(Duration::from_secs(20), task).await.unwrap().unwrap();
        assert!(started.elapsed() < Duration::from_secs(20));
        drop(ws);
    }
}
