//! The open / read / reopen loop shared by every reconnecting stream source.

use super::{
    Backoff, Outlet, PumpEnd, ShutdownWatch, SourceEvent, SourceExit, Stop, pump,
    shutdown_signalled, sleep_or_shutdown,
};
use std::future::Future;

/// An opened stream and a name for it in events (peer address, device path).
pub(crate) struct Opened<S> {
    pub stream: S,
    pub peer: String,
}

/// Opens with `open`, pumps bytes until EOF or error, then waits out the
/// backoff and opens again, until shutdown or the receiver is gone.
pub(crate) async fn run_reconnecting<S, F, Fut>(
    outlet: &mut Outlet,
    shutdown: &mut ShutdownWatch,
    mut backoff: Backoff,
    mut open: F,
    read_size: usize,
) -> SourceExit
where
    S: tokio::io::AsyncRead + Unpin,
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<Opened<S>, String>>,
{
    loop {
        if *shutdown.borrow() {
            return SourceExit::Shutdown;
        }
        let opened = tokio::select! {
            r = open() => r,
            _ = shutdown_signalled(shutdown) => return SourceExit::Shutdown,
        };
        let reason = match opened {
            Err(reason) => {
                outlet.stats().record_open_failure(&reason);
                reason
            }
            Ok(Opened { mut stream, peer }) => {
                if let Err(stop) = outlet.event(SourceEvent::Connected { peer }, shutdown).await {
                    return stop.into();
                }
                let bytes_before = outlet.stats().snapshot(0).bytes;
                let end = pump(&mut stream, outlet, shutdown, read_size).await;
                drop(stream);
                let reason = match end {
                    PumpEnd::Eof => "end of stream".to_string(),
                    PumpEnd::Error(e) => {
                        let reason = format!("read error: {e}");
                        outlet.stats().record_io_error(&reason);
                        reason
                    }
                    PumpEnd::Stop(Stop::Closed) => return SourceExit::ReceiverClosed,
                    PumpEnd::Stop(Stop::Shutdown) => {
                        let event = SourceEvent::Disconnected { reason: "shutdown".into() };
                        let _ = outlet.event(event, shutdown).await;
                        return SourceExit::Shutdown;
                    }
                };
                let event = SourceEvent::Disconnected { reason: reason.clone() };
                if let Err(stop) = outlet.event(event, shutdown).await {
                    return stop.into();
                }
                // Only a link that carried data proves the sensor is back;
                // one that accepts and drops at once keeps backing off.
                if outlet.stats().snapshot(0).bytes > bytes_before {
                    backoff.reset();
                }
                reason
            }
        };
        let delay = backoff.next_delay();
        tracing::warn!(sensor = %outlet.sensor(), %reason, ?delay, "reconnecting");
        let event = SourceEvent::Reconnecting {
            attempt: backoff.attempt(),
            delay_ms: u64::try_from(delay.as_millis()).unwrap_or(u64::MAX),
            reason,
        };
        if let Err(stop) = outlet.event(event, shutdown).await {
            return stop.into();
        }
        if sleep_or_shutdown(delay, shutdown).await {
            return SourceExit::Shutdown;
        }
    }
}
