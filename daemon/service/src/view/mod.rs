//! The live view: a Foxglove WebSocket server (`foxglove.websocket.v1`) so
//! an operator on the surface, or on a tether, watches the map being built
//! in Foxglove, on the same topics and schemas the log holds.
//!
//! Shape: the log writer offers every message it logs to a [`ViewTap`] on
//! the log thread (encoded once, for the file; a replay's log goes through
//! the same writer, so a replay is served the same way). The tap never
//! waits: it copies only what some viewer subscribed to, into a bounded
//! queue to this module's own thread, which runs its own small runtime: the
//! [`hub`] fans each message out into each viewer's own bounded queue, and
//! a viewer that reads slowly (or not at all) loses its own newest
//! messages. Nothing here can hold up a ping: the core task never sees the
//! view, and the log thread only ever offers to it.
//!
//! Read-only: the server advertises no capability (no client publishing,
//! parameters, services, assets or seeking), so all a viewer can do is
//! subscribe. It binds `view.listen` only, and serves at most
//! `view.max_clients` viewers, counting connections still in their
//! handshake; a viewer that takes nothing for a minute, or sends nothing
//! (not even the pong to a ping) for a minute, is closed. Its counters
//! are the health answer `view`.
//!
//! Why not the official `foxglove` crate (0.30, checked for this): its
//! server logs through a process-wide context of channels that it encodes
//! itself, so every message would be encoded twice (once for the file, once
//! for it) or the log would have to move onto it; it is pre-1.0 with
//! breaking releases every few weeks; and it brings prost, flume, arc-swap,
//! bimap, parking_lot and its own `mcap` into the vehicle's binary, with
//! rustls and aws-lc behind its default features. The part of the protocol
//! a read-only server speaks is five messages (`protocol.rs`), over
//! `tokio-tungstenite`.

mod client;
mod hub;
pub mod protocol;
mod tap;

pub use tap::{TapCounters, ViewEvent, ViewTap, Wanted};

use hub::Hub;
use seafuse_config::ViewConfig;
use seafuse_core::health::HealthShared;
use seafuse_log::MessageTap;
use std::sync::{Arc, Mutex};
use tokio::sync::{mpsc, oneshot};

/// Messages waiting between the log thread and the view's thread.
const TAP_QUEUE: usize = 1024;

#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    #[error("view.listen = {listen:?}: not an address and port")]
    Address { listen: String },
    #[error("view.listen = {listen}: cannot bind: {source}")]
    Bind { listen: String, source: std::io::Error },
    #[error("cannot start the live view's thread: {0}")]
    Thread(std::io::Error),
}

/// The running view; dropping it (or [`View::stop`]) ends its thread.
pub struct View {
    address: std::net::SocketAddr,
    tap: Option<ViewTap>,
    stop: Option<oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
    counters: Arc<TapCounters>,
}

impl View {
    /// Binds `config.listen` and starts the view's thread; `None` when the
    /// view is off.
    /// `health`: where its counters are published (the answer `view`).
    pub fn start(
        config: &ViewConfig,
        vehicle: &str,
        health: Option<HealthShared>,
    ) -> Result<Option<View>, ViewError> {
        if !config.enabled {
            return Ok(None);
        }
        let listen = config.listen.clone();
        let addr = config.address().ok_or_else(|| ViewError::Address { listen: listen.clone() })?;
        let listener = std::net::TcpListener::bind(addr)
            .and_then(|l| l.set_nonblocking(true).map(|()| l))
            .map_err(|source| ViewError::Bind { listen: listen.clone(), source })?;
        let address = listener.local_addr().unwrap_or(addr);
        let wanted = Arc::new(Wanted::default());
        let counters = Arc::new(TapCounters::default());
        let (events_tx, events) = mpsc::channel(TAP_QUEUE);
        let hub = Hub::new(
            format!("seafuse {vehicle}"),
            config.max_clients,
            config.client_queue_messages,
            wanted.clone(),
        );
        let (stop, stopped) = oneshot::channel();
        let published = Published { health, tap: counters.clone() };
        let thread = std::thread::Builder::new()
            .name("seafuse-view".into())
            .spawn(move || serve(listener, hub, events, stopped, published))
            .map_err(ViewError::Thread)?;
        tracing::info!(
            "live view: ws://{address} (Foxglove: Open connection → Foxglove WebSocket)"
        );
        Ok(Some(View {
            address,
            tap: Some(ViewTap::new(events_tx, wanted, counters.clone())),
            stop: Some(stop),
            thread: Some(thread),
            counters,
        }))
    }

    /// The address bound.
    pub fn address(&self) -> std::net::SocketAddr {
        self.address
    }

    /// The tap for the log writer (once).
    pub fn take_tap(&mut self) -> Option<Box<dyn MessageTap>> {
        self.tap.take().map(|t| Box::new(t) as Box<dyn MessageTap>)
    }

    /// Messages the log thread could not hand to the view's thread.
    pub fn dropped(&self) -> u64 {
        self.counters.dropped.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Ends the view's thread, closing every viewer's connection.
    pub fn stop(mut self) {
        self.end();
    }

    fn end(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for View {
    fn drop(&mut self) {
        self.end();
    }
}

/// Where the view's counters go, and the tap's.
struct Published {
    health: Option<HealthShared>,
    tap: Arc<TapCounters>,
}

/// How often the counters are copied into the health answer.
const PUBLISH_PERIOD: std::time::Duration = std::time::Duration::from_secs(1);

/// The view's thread: accepts viewers and fans messages out until stopped.
fn serve(
    listener: std::net::TcpListener,
    hub: Hub,
    mut events: mpsc::Receiver<ViewEvent>,
    stopped: oneshot::Receiver<()>,
    published: Published,
) {
    let runtime = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            tracing::error!("live view: cannot start its runtime: {e}");
            return;
        }
    };
    runtime.block_on(async move {
        let listener = match tokio::net::TcpListener::from_std(listener) {
            Ok(l) => l,
            Err(e) => {
                tracing::error!("live view: {e}");
                return;
            }
        };
        let hub = Arc::new(Mutex::new(hub));
        let fan_out = {
            let hub = hub.clone();
            async move {
                while let Some(event) = events.recv().await {
                    client::lock(&hub).on_event(event);
                }
                // The log has ended; viewers keep what they were sent.
                std::future::pending::<()>().await;
            }
        };
        let accept = async {
            loop {
                match listener.accept().await {
                    Ok((stream, peer)) => {
                        let t = client::Timeouts::default();
                        tokio::spawn(client::serve(stream, peer, hub.clone(), t));
                    }
                    Err(e) => {
                        tracing::warn!("live view: accept: {e}");
                        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                    }
                }
            }
        };
        let publish = async {
            let Some(health) = &published.health else {
                return std::future::pending::<()>().await;
            };
            let mut every = tokio::time::interval(PUBLISH_PERIOD);
            loop {
                every.tick().await;
                let tap = published.tap.dropped.load(std::sync::atomic::Ordering::Relaxed);
                let answer = client::lock(&hub).health(tap);
                health.set("view", answer);
            }
        };
        tokio::select! {
            () = fan_out => {}
            () = accept => {}
            () = publish => {}
            _ = stopped => {}
        }
    });
    // Dropping the runtime ends every viewer's task and closes its socket.
}
