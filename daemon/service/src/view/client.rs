//! One viewer's connection: the handshake (which must offer the Foxglove
//! subprotocol), then its queues out to the socket and its requests in to
//! the hub. A viewer that stops reading blocks only its own writer here.

use super::hub::{Admit, Full, Hub};
use super::protocol::{self, Level, SUBPROTOCOL};
use futures_util::{SinkExt, StreamExt};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::{HeaderValue, StatusCode};

/// A connection that has not finished its handshake by then is closed.
const HANDSHAKE: Duration = Duration::from_secs(5);
/// A message the viewer's socket has taken no room for by then ends the
/// viewer: a viewer left half-open by a cut tether never reads again.
const SEND_TIMEOUT: Duration = Duration::from_secs(60);
/// How often a viewer is pinged; one that sends nothing (a pong included)
/// for [`IDLE_TIMEOUT`] is gone, even with nothing to send it.
const PING_PERIOD: Duration = Duration::from_secs(15);
const IDLE_TIMEOUT: Duration = Duration::from_secs(60);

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

pub(super) async fn serve(stream: TcpStream, peer: std::net::SocketAddr, hub: Arc<Mutex<Hub>>) {
    let admitted = lock(&hub).admit();
    if admitted == Admit::Drop {
        tracing::warn!("live view: {peer} closed: too many connections at once");
        return;
    }
    let mut admission = Some(Admission { hub: hub.clone(), admitted });
    let _ = stream.set_nodelay(true);
    let ws = match tokio::time::timeout(
        HANDSHAKE,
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
            tracing::info!("live view: {peer}: no handshake within {HANDSHAKE:?}");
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
            if send(&mut sink, refusal, peer).await {
                let _ = tokio::time::timeout(HANDSHAKE, sink.close()).await;
            }
            return;
        }
    };
    tracing::info!("live view: {peer} connected");
    let counters = lock(&hub).counters();
    let count_sent = || counters.sent.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let writer = async {
        let first = tokio::time::Instant::now() + PING_PERIOD;
        let mut ping = tokio::time::interval_at(first, PING_PERIOD);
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
                        sent = send(&mut sink, Message::Binary(frame.into()), peer).await;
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
            if !send(&mut sink, out, peer).await {
                break;
            }
            if data {
                count_sent();
            }
        }
    };
    let reader = async {
        loop {
            let m = match tokio::time::timeout(IDLE_TIMEOUT, requests.next()).await {
                Ok(Some(Ok(m))) => m,
                Ok(_) => break,
                Err(_) => {
                    tracing::info!("live view: {peer}: nothing heard for {IDLE_TIMEOUT:?}");
                    break;
                }
            };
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

/// Sends one message within [`SEND_TIMEOUT`]; false: the viewer is gone.
async fn send<S>(sink: &mut S, m: Message, peer: std::net::SocketAddr) -> bool
where
    S: futures_util::Sink<Message> + Unpin,
{
    match tokio::time::timeout(SEND_TIMEOUT, sink.send(m)).await {
        Ok(r) => r.is_ok(),
        Err(_) => {
            tracing::info!("live view: {peer}: nothing taken for {SEND_TIMEOUT:?}");
            false
        }
    }
}
