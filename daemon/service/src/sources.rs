//! Where the bytes come from: the configured sensors live, or a recording.
//!
//! Every source is a [`Source`]: it has a name and kind for health, shared
//! counters, and it runs until it ends or the stop signal turns true,
//! sending [`SourceMessage`]s into a raw queue of its own. The run starts them
//! all the same way; adding a sensor is adding a variant here.

use crate::replay::replay;
use seafuse_config::{Config, StreamFormat};
use seafuse_drivers::can::{CanOpener, CanSource};
use seafuse_drivers::pps::PpsSource;
use seafuse_drivers::transport::{
    SerialSource, SourceExit, SourceMessage, SourceStats, TcpSource, UdpSource,
};
use seafuse_log::LogReader;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinSet;

/// A source task, started once per run (boxed so every kind is one type).
type BoxFuture<T> = Pin<Box<dyn Future<Output = T> + Send>>;

/// A source as health reports it.
pub(crate) struct SourceHandle {
    pub(crate) name: String,
    pub(crate) kind: String,
    pub(crate) stats: Arc<SourceStats>,
}

enum Input {
    Tcp(TcpSource),
    Serial(SerialSource),
    Udp(UdpSource),
    Can(CanSource),
    /// Edges join the raw stream as 16-byte records from a thread of their
    /// own (the fetch blocks); the processor knows the input by its name.
    Pps(PpsSource),
    /// Not reported in health: its counters are the recording's. Boxed:
    /// the reader holds its read buffer inline.
    Replay {
        reader: Box<LogReader>,
        speed: Option<f64>,
    },
}

/// One source, ready to start.
pub(crate) struct Source {
    name: String,
    kind: String,
    input: Input,
}

/// Why a source could not be set up.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct SourceError(pub String);

impl Source {
    /// The configured sensors; `can_opener` replaces the CAN interface
    /// (tests: a socketpair).
    pub(crate) async fn live(
        config: &Config,
        can_opener: Option<CanOpener>,
    ) -> Result<Vec<Source>, SourceError> {
        let mut out = Vec::new();
        let source = |name: &str, kind: &str, input| Source {
            name: name.to_string(),
            kind: kind.to_string(),
            input,
        };
        if let Some(s) = &config.sensors.sonar {
            out.push(source(&s.name, "sonar", Input::Tcp(TcpSource::new(s))));
        }
        for s in &config.sensors.serial {
            let src = SerialSource::new(s).map_err(|e| SourceError(e.to_string()))?;
            out.push(source(&s.name, &format_name(s.format), Input::Serial(src)));
        }
        for s in &config.sensors.udp {
            if s.allow.is_none() {
                tracing::warn!(
                    "sensors.udp {}: no `allow` list; accepting datagrams from any sender on {}",
                    s.name,
                    s.bind
                );
            }
            let src = UdpSource::bind(s).await.map_err(|e| SourceError(e.to_string()))?;
            out.push(source(&s.name, &format_name(s.format), Input::Udp(src)));
        }
        if let Some(c) = &config.sensors.can {
            // A missing interface is not fatal: the source retries on its
            // backoff and health shows it disconnected.
            let src = match can_opener {
                Some(opener) => CanSource::with_opener(&c.name, c, opener),
                None => CanSource::new(c),
            };
            out.push(source(&c.name, "can", Input::Can(src)));
        }
        if let Some(p) = config.sensors.pps.as_ref().filter(|_| config.time.use_pps) {
            out.push(source(&p.name, "pps", Input::Pps(PpsSource::new(p))));
        }
        Ok(out)
    }

    /// The raw channels of a recording, at `speed` × real time (`None`: as
    /// fast as possible).
    pub(crate) fn replay(reader: LogReader, speed: Option<f64>) -> Source {
        Source {
            name: "replay".into(),
            kind: "replay".into(),
            input: Input::Replay { reader: Box::new(reader), speed },
        }
    }

    /// How many messages this source may have waiting for the core task.
    pub(crate) fn queue_bound(&self) -> usize {
        match self.input {
            // A serial port cannot be slowed down: while it waits, the UART
            // and tty buffers overflow and bytes are lost uncounted, so it
            // gets the sonar's room (its chunks are small).
            Input::Tcp(_) | Input::Serial(_) | Input::Replay { .. } => crate::arrivals::RAW_QUEUE,
            Input::Udp(_) | Input::Can(_) | Input::Pps(_) => crate::arrivals::SENSOR_QUEUE,
        }
    }

    /// Starts the source: a task on `tasks`, or for PPS a thread. `None`
    /// for health when the source has no counters of its own.
    pub(crate) fn start(
        self,
        tasks: &mut JoinSet<SourceExit>,
        tx: mpsc::Sender<SourceMessage>,
        stop: watch::Receiver<bool>,
    ) -> Result<Option<SourceHandle>, SourceError> {
        let Source { name, kind, input } = self;
        // Every task source is the same two steps: its counters for health,
        // then its run on the raw queue.
        let (stats, run): (_, BoxFuture<SourceExit>) = match input {
            Input::Tcp(s) => (s.stats(), Box::pin(s.run(tx, stop))),
            Input::Serial(s) => (s.stats(), Box::pin(s.run(tx, stop))),
            Input::Udp(s) => (s.stats(), Box::pin(s.run(tx, stop))),
            Input::Can(s) => (s.stats(), Box::pin(s.run(tx, stop))),
            Input::Pps(s) => {
                let stats = s.stats();
                s.spawn_raw(tx, stop).map_err(|e| SourceError(format!("PPS {name}: {e}")))?;
                return Ok(Some(SourceHandle { name, kind, stats }));
            }
            Input::Replay { reader, speed } => {
                tasks.spawn(replay(*reader, speed, tx, stop));
                return Ok(None);
            }
        };
        tasks.spawn(run);
        Ok(Some(SourceHandle { name, kind, stats }))
    }
}

/// The kind a stream format shows as in health.
pub(crate) fn format_name(f: StreamFormat) -> String {
    match f {
        StreamFormat::S7k => "sonar",
        StreamFormat::Nmea => "nmea",
        StreamFormat::Pd0 => "pd0",
        StreamFormat::Pd6 => "pd6",
    }
    .to_string()
}
