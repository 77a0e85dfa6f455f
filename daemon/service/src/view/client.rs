//! One viewer's connection: the handshake (which must offer the Foxglove
//! subprotocol), then its queues out to the socket and its requests in to
//! the hub. A viewer that stops reading blocks only its own writer here.

use super::hub::{Full, Hub};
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
    let joined = lock(&hub).join();
    let (id, mut queues) = match joined {
        Ok(j) => j,
        Err(Full(max)) => {
            tracing::warn!("live view: {peer} refused: {max} viewers already connected");
            let text =
                format!("this vehicle serves at most {max} viewers at once; try again later");
            let _ = sink.send(Message::Text(protocol::status(Level::Error, &text).into())).await;
            let _ = sink.close().await;
            return;
        }
    };
    tracing::info!("live view: {peer} connected");
    let writer = async {
        loop {
            // Protocol text first: a viewer must know a channel before its data.
            let out = tokio::select! {
                biased;
                Some(text) = queues.control.recv() => Message::Text(text.into()),
                // Kept messages (the model) before live data, and never dropped.
                () = queues.kept.ready.notified() => {
                    let mut sent = true;
                    for frame in queues.kept.take() {
                        sent = sink.send(Message::Binary(frame.into())).await.is_ok();
                        if !sent {
                            break;
                        }
                    }
                    if !sent {
                        break;
                    }
                    continue;
                }
                Some(frame) = queues.data.recv() => Message::Binary(frame.into()),
                else => break,
            };
            if sink.send(out).await.is_err() {
                break;
            }
        }
    };
    let reader = async {
        while let Some(Ok(m)) = requests.next().await {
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
