//! The running service: sources → [`Processor`] → sinks (MCAP log, health).
//!
//! One task per source (sonar TCP, serial ports, UDP, CAN; or the replay of
//! a recording) sends raw chunks into one bounded channel whose policy is
//! to *wait*: raw data is never dropped before it is logged. The core task
//! queues every chunk raw for the log thread ([`LogSink`], waiting for room),
//! then hands it to the [`Processor`], then queues the processed outputs
//! (dropped and counted if the log thread is behind; in a replay they wait
//! too). One task doing both in arrival order is what makes a replay of the
//! log reproduce the live run's outputs exactly. A health task assembles
//! snapshots for the operator socket and the `/health` topic, and pings
//! systemd's watchdog only while the core task's heartbeat moves: a core
//! blocked by a stalled disk stops the pings.
//!
//! # Channels and their policies
//! | from → to | bound | when full |
//! |---|---|---|
//! | sources → core | [`RAW_QUEUE`] chunks | the source waits (kernel buffers fill) |
//! | core → log thread, raw | `log.queue_kib` | the core waits |
//! | core → log thread, processed | `log.queue_kib` | dropped, counted (`dropped_processed`); replay waits |
//! | core → swath workers ([`SwathTap`]) | per tap | dropped, counted per tap |
//! | health → log thread (`/health`) | `log.queue_kib` | dropped, counted |
//!
//! # Adding a worker (registration)
//! A worker that consumes filtered swaths gets a [`SwathTap`] from
//! [`SwathTap::channel`], put in [`Extensions::swath_taps`] (or pushed to
//! `taps` in [`run_with`] where marked), and runs on its own thread or task
//! reading the receiver. The core only ever `try_send`s into it, so a slow
//! worker loses swaths (counted in health) and never stalls the ping path.
//! It writes its results with a [`LogHandle`] using [`Policy::DropNewest`]
//! (or [`LogHandle::offer`]) and publishes health through [`HealthShared`].

use crate::health::{
    FilterHealth, HealthShared, HealthSnapshot, LogHealth as LogHealthView, LogStatus,
    PipelineHealth, SensorHealth, ServerLimits,
};
use crate::log::{Entry, Fix, LogHandle, LogReader, LogSink, Policy, SinkStatus, Storage};
use crate::notify::{Notifier, WatchdogGate};
use crate::pipeline::{Input, Output, Processor, ProcessorCounters, ProcessorError};
use crate::sounding::Swath;
use seafuse_config::{Config, FilterKind, StreamFormat};
use seafuse_drivers::can::{CanDecoder, CanOpener, CanSignalTable, CanSource};
use seafuse_drivers::transport::{
    RawChunk, SourceEvent, SourceEventRecord, SourceMessage, SourceStats, TcpSource, UdpSource,
};
use seafuse_drivers::{RxTime, rx::monotonic_ns};
use serde_json::json;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// Raw chunks in flight between sources and the core task. At the MB2250's
/// ~1 MB/s this is several seconds of data before a source has to wait.
pub const RAW_QUEUE: usize = 4096;
/// Topic of source connection events, replayed like raw data.
pub const EVENTS_TOPIC: &str = "/raw_events";
/// Topic of the periodic health snapshots (`health.snapshot_period_s`).
pub const HEALTH_TOPIC: &str = "/health";
/// How often the core task publishes its status and beats its heart.
const HEARTBEAT: Duration = Duration::from_millis(250);
/// Ping latencies kept for the percentiles.
const LATENCY_WINDOW: usize = 4096;
/// Pings timed at once (far more than the filters and the hold queue keep).
const MAX_PINGS_IN_FLIGHT: usize = 4096;

/// Where the bytes come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Mode {
    /// The configured sensors.
    Live,
    /// The raw channels of a recording, at `speed` × real time (`None`: as fast as possible).
    Replay { path: PathBuf, speed: Option<f64> },
}

#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error("{0}")]
    Processor(#[from] ProcessorError),
    #[error("{0}")]
    Health(#[from] crate::health::HealthError),
    #[error("{0}")]
    Replay(#[from] crate::log::LogReadError),
    #[error("{0}")]
    Source(String),
}

/// What a finished run did.
#[derive(Debug, Clone)]
pub struct RunReport {
    pub counters: ProcessorCounters,
    /// The log's final figures, if it finished cleanly.
    pub log: Option<crate::log::LogHealth>,
    /// Why the log did not finish cleanly (it had failed and not recovered).
    pub log_error: Option<String>,
    /// The last log write error of the run, even if logging recovered.
    pub log_last_error: Option<String>,
    /// Processed values dropped because a consumer fell behind.
    pub dropped_processed: u64,
    /// The clock model at the end of the run.
    pub time: crate::pipeline::TimeSnapshot,
}

/// A consumer of filtered swaths (the registration worker): the core
/// offers each swath with `try_send`, so a full tap loses the swath
/// (counted) and never waits.
#[derive(Debug, Clone)]
pub struct SwathTap {
    name: String,
    tx: mpsc::Sender<Arc<Swath>>,
    dropped: Arc<AtomicU64>,
}

impl SwathTap {
    /// A tap holding up to `capacity` swaths, and the worker's end.
    pub fn channel(name: &str, capacity: usize) -> (SwathTap, mpsc::Receiver<Arc<Swath>>) {
        let (tx, rx) = mpsc::channel(capacity.max(1));
        (SwathTap { name: name.to_string(), tx, dropped: Arc::default() }, rx)
    }

    /// Hands over `swath` if there is room; false (and counted) if not.
    pub fn offer(&self, swath: &Arc<Swath>) -> bool {
        match self.tx.try_send(swath.clone()) {
            Ok(()) => true,
            Err(mpsc::error::TrySendError::Full(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
            // The worker has gone: nothing to count against the pipeline.
            Err(mpsc::error::TrySendError::Closed(_)) => false,
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Swaths this tap could not take.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// What a caller can plug into [`run_with`]; `Default` is the plain service.
#[derive(Default)]
pub struct Extensions {
    /// Log storage instead of `log.dir` (tests: a disk that fills or stalls).
    pub storage: Option<Box<dyn Storage>>,
    /// Opens the CAN socket instead of `sensors.can.interface` (tests: a socketpair).
    pub can_opener: Option<CanOpener>,
    /// Consumers of filtered swaths.
    pub swath_taps: Vec<SwathTap>,
    /// Fields other workers add to health answers.
    pub health: HealthShared,
    /// systemd notification instead of `NOTIFY_SOCKET`.
    pub notifier: Option<Notifier>,
    /// Watchdog period instead of `WATCHDOG_USEC`.
    pub watchdog_period: Option<Duration>,
}

/// The core task's view, published for the health task.
#[derive(Debug, Clone, Default)]
struct CoreStatus {
    heartbeat: u64,
    counters: ProcessorCounters,
    filters: Vec<FilterHealth>,
    sensors: Vec<(String, String, seafuse_drivers::DecodeSummary)>,
    latency_p50_ms: f64,
    latency_p99_ms: f64,
    time: crate::health::TimeHealth,
    coverage: crate::coverage::CoverageView,
    registration: crate::health::RegistrationHealth,
}

struct SourceHandle {
    name: String,
    kind: String,
    stats: Arc<SourceStats>,
}

/// Runs the service until `shutdown` turns true (live) or the recording
/// ends (replay). Binds the health socket when `serve_health`.
pub async fn run(
    config: Config,
    mode: Mode,
    shutdown: watch::Receiver<bool>,
    serve_health: bool,
) -> Result<RunReport, ServiceError> {
    run_with(config, mode, shutdown, serve_health, Extensions::default()).await
}

/// [`run`] with [`Extensions`].
pub async fn run_with(
    config: Config,
    mode: Mode,
    mut shutdown: watch::Receiver<bool>,
    serve_health: bool,
    mut ext: Extensions,
) -> Result<RunReport, ServiceError> {
    let (tx, rx) = mpsc::channel::<SourceMessage>(RAW_QUEUE);
    let (stop_sources_tx, stop_sources) = watch::channel(false);
    let mut inputs = Input::from_config(&config);
    let mut sources = Vec::new();
    let mut tasks = tokio::task::JoinSet::new();
    let can = match &config.sensors.can {
        Some(c) => Some(CanInput {
            name: c.name.clone(),
            decoder: CanDecoder::new(
                CanSignalTable::from_config(c)
                    .map_err(|e| ServiceError::Source(format!("sensors.can: {e}")))?,
            ),
            values: Vec::new(),
        }),
        None => None,
    };

    match &mode {
        Mode::Live => {
            if let Some(s) = &config.sensors.sonar {
                let src = TcpSource::new(s);
                sources.push(SourceHandle {
                    name: s.name.clone(),
                    kind: "sonar".into(),
                    stats: src.stats(),
                });
                tasks.spawn(src.run(tx.clone(), stop_sources.clone()));
            }
            for s in &config.sensors.serial {
                let src = seafuse_drivers::transport::SerialSource::new(s)
                    .map_err(|e| ServiceError::Source(e.to_string()))?;
                sources.push(SourceHandle {
                    name: s.name.clone(),
                    kind: format_name(s.format),
                    stats: src.stats(),
                });
                tasks.spawn(src.run(tx.clone(), stop_sources.clone()));
            }
            for s in &config.sensors.udp {
                let src =
                    UdpSource::bind(s).await.map_err(|e| ServiceError::Source(e.to_string()))?;
                sources.push(SourceHandle {
                    name: s.name.clone(),
                    kind: format_name(s.format),
                    stats: src.stats(),
                });
                tasks.spawn(src.run(tx.clone(), stop_sources.clone()));
            }
            if let Some(c) = &config.sensors.can {
                // A missing interface is not fatal: the source retries on
                // its backoff and health shows it disconnected.
                let src = match ext.can_opener.take() {
                    Some(opener) => CanSource::with_opener(&c.name, c, opener),
                    None => CanSource::new(c),
                };
                sources.push(SourceHandle {
                    name: c.name.clone(),
                    kind: "can".into(),
                    stats: src.stats(),
                });
                tasks.spawn(src.run(tx.clone(), stop_sources.clone()));
            }
            // PPS edges join the raw stream as 16-byte records on their own
            // thread; the processor knows the input by its name.
            if let Some(p) = config.sensors.pps.as_ref().filter(|_| config.time.use_pps) {
                let src = seafuse_drivers::pps::PpsSource::new(p);
                sources.push(SourceHandle {
                    name: p.name.clone(),
                    kind: "pps".into(),
                    stats: src.stats(),
                });
                src.spawn_raw(tx.clone(), stop_sources.clone())
                    .map_err(|e| ServiceError::Source(format!("PPS {}: {e}", p.name)))?;
            }
        }
        Mode::Replay { path, speed } => {
            let reader = LogReader::open(path)?;
            // Sensors recorded but not configured are decoded by what their bytes look like.
            for c in reader.channels() {
                if let Some(name) = c.topic.strip_prefix(crate::log::RAW_PREFIX)
                    && !inputs.iter().any(|i| i.name == name)
                    && can.as_ref().is_none_or(|c| c.name != name)
                {
                    tracing::info!(
                        "replay: sensor {name} not in the configuration; detecting its format"
                    );
                }
            }
            let speed = *speed;
            let tx = tx.clone();
            let stop = stop_sources.clone();
            tasks.spawn(async move { replay(reader, speed, tx, stop).await });
        }
    }
    // Live, the service runs until told to stop even with no source
    // configured (or all of them gone); a replay ends with its recording.
    let mut keep_open = matches!(mode, Mode::Live).then(|| tx.clone());
    drop(tx);

    let (health_tx, health_rx) = watch::channel(HealthSnapshot::default());
    let socket_task = if serve_health {
        let listener = crate::health::bind(&config.health.socket)?;
        let limits = ServerLimits {
            max_request_bytes: config.health.max_request_bytes,
            ..ServerLimits::default()
        };
        Some(tokio::spawn(crate::health::serve(
            listener,
            health_rx.clone(),
            limits,
            shutdown.clone(),
        )))
    } else {
        None
    };

    let notifier = ext.notifier.take().or_else(Notifier::from_env);
    if let Some(n) = &notifier {
        let _ = n.ready();
    }

    let (core_tx, core_rx) = watch::channel(CoreStatus::default());
    let processor = Processor::new(&config, std::mem::take(&mut inputs))?;
    let sink = match ext.storage.take() {
        Some(storage) => LogSink::with_storage(&config.log, &config.vehicle.name, storage),
        None => LogSink::start(&config.log, &config.vehicle.name),
    };
    let sink = match sink {
        Ok(s) => Some(s),
        Err(e) => {
            tracing::error!("log disabled: {e}");
            None
        }
    };
    // On-board registration on its own thread; a replay waits for it so its
    // results depend on the data alone (see `onboard::worker`).
    let registration = crate::onboard::worker::Worker::spawn(
        &config.registration,
        matches!(mode, Mode::Replay { .. }),
    );
    let log = sink.as_ref().map(LogSink::handle);
    let log_status = sink.as_ref().map(LogSink::status_cell);
    // Workers on filtered swaths (registration) join here: push a SwathTap
    // and spawn the worker with `log.clone()` for its outputs.
    let taps = std::mem::take(&mut ext.swath_taps);
    let tap_drops: Vec<(String, Arc<AtomicU64>)> =
        taps.iter().map(|t| (t.name.clone(), t.dropped.clone())).collect();
    // Live outputs give way to raw data; a replay has no deadline, so it loses nothing.
    let processed_policy = match mode {
        Mode::Live => Policy::DropNewest,
        Mode::Replay { .. } => Policy::Wait,
    };
    let core = Core {
        processor,
        log: log.clone(),
        processed_policy,
        taps,
        can,
        outputs: Vec::new(),
        entries: Vec::new(),
        arrivals: VecDeque::new(),
        pings_assembled: 0,
        pings_resolved: 0,
        latencies: VecDeque::new(),
        onsite: crate::onsite::Onsite::from_config(&config),
        log_status: log_status.clone(),
        registration,
    };
    let core = tokio::spawn(core_task(core, rx, core_tx));
    let health = tokio::spawn(health_task(HealthInputs {
        core: core_rx,
        sources,
        out: health_tx,
        notifier,
        watchdog_period: ext.watchdog_period.or_else(crate::notify::watchdog_period),
        log,
        log_status,
        tap_drops: tap_drops.clone(),
        shared: ext.health.clone(),
        snapshot_period: Duration::from_secs_f64(
            config.health.snapshot_period_s.clamp(0.1, 3600.0),
        ),
    }));

    // Live: run until told to stop. Replay: until the recording is done (or told to stop).
    let mut core = core;
    let result = tokio::select! {
        r = &mut core => r,
        _ = async { let _ = shutdown.wait_for(|s| *s).await; } => {
            let _ = stop_sources_tx.send(true);
            keep_open.take();
            core.await
        }
    };
    let _ = stop_sources_tx.send(true);
    while tasks.join_next().await.is_some() {}
    health.abort();
    if let Some(t) = socket_task {
        t.abort();
    }
    let (counters, time) = result.map_err(|e| ServiceError::Source(format!("core task: {e}")))?;
    let tap_dropped: u64 = tap_drops.iter().map(|(_, d)| d.load(Ordering::Relaxed)).sum();
    let (log, log_error, log_last_error, sink_dropped) = match sink {
        Some(sink) => {
            let (result, status) = sink.finish().await;
            match result {
                Ok(h) => (Some(h), None, status.last_error, status.dropped_processed),
                Err(e) => (None, Some(e.to_string()), status.last_error, status.dropped_processed),
            }
        }
        None => (None, Some("log could not be opened".into()), None, 0),
    };
    Ok(RunReport {
        counters,
        log,
        log_error,
        log_last_error,
        dropped_processed: sink_dropped + tap_dropped,
        time,
    })
}

fn format_name(f: StreamFormat) -> String {
    match f {
        StreamFormat::S7k => "sonar",
        StreamFormat::Nmea => "nmea",
        StreamFormat::Pd0 => "pd0",
        StreamFormat::Pd6 => "pd6",
    }
    .to_string()
}

async fn replay(
    mut reader: LogReader,
    speed: Option<f64>,
    tx: mpsc::Sender<SourceMessage>,
    mut stop: watch::Receiver<bool>,
) -> seafuse_drivers::transport::SourceExit {
    use seafuse_drivers::transport::SourceExit;
    let start = Instant::now();
    let mut first_log_time = None;
    // Stream offset per sensor, as a live source counts it.
    let mut offsets: std::collections::BTreeMap<String, u64> = std::collections::BTreeMap::new();
    for item in reader.by_ref() {
        if *stop.borrow_and_update() {
            return SourceExit::Shutdown;
        }
        let message = match item {
            Ok(m) => m,
            Err(e) => {
                // A cut-off recording: everything before the cut has been replayed.
                tracing::warn!("replay: {e}");
                break;
            }
        };
        let topic = message.topic().to_string();
        let is_raw = topic.starts_with(crate::log::RAW_PREFIX);
        if !is_raw && topic != EVENTS_TOPIC {
            continue;
        }
        if let Some(speed) = speed.filter(|s| *s > 0.0) {
            let t0 = *first_log_time.get_or_insert(message.log_time);
            let due = Duration::from_nanos(message.log_time.saturating_sub(t0)).div_f64(speed);
            tokio::time::sleep_until((start + due).into()).await;
        }
        let msg = if is_raw {
            let Ok(crate::log::Decoded::Raw(raw)) = message.decode() else { continue };
            let offset = offsets.entry(raw.sensor.clone()).or_insert(0u64);
            let chunk = RawChunk {
                sensor: raw.sensor.as_str().into(),
                rx: RxTime { mono_ns: raw.rx_mono_ns.unwrap_or(0), utc_ns: raw.rx_utc_ns },
                offset: *offset,
                bytes: raw.bytes.into(),
            };
            *offset += chunk.bytes.len() as u64;
            SourceMessage::Chunk(chunk)
        } else {
            let Ok(crate::log::Decoded::Json(v)) = message.decode() else { continue };
            let Some(event) = event_from_json(&v) else { continue };
            event
        };
        if tx.send(msg).await.is_err() {
            return SourceExit::ReceiverClosed;
        }
    }
    SourceExit::EndOfStream
}

fn event_to_json(e: &SourceEventRecord) -> serde_json::Value {
    json!({"sensor": &*e.sensor, "rx_utc_ns": e.at.utc_ns, "rx_mono_ns": e.at.mono_ns, "event": e.event})
}

fn event_from_json(v: &serde_json::Value) -> Option<SourceMessage> {
    let sensor = v.get("sensor")?.as_str()?;
    let at =
        RxTime { utc_ns: v.get("rx_utc_ns")?.as_i64()?, mono_ns: v.get("rx_mono_ns")?.as_u64()? };
    let e = v.get("event")?;
    let event = match e.get("event")?.as_str()? {
        "connected" => SourceEvent::Connected { peer: e.get("peer")?.as_str()?.to_string() },
        "disconnected" => {
            SourceEvent::Disconnected { reason: e.get("reason")?.as_str()?.to_string() }
        }
        "end_of_stream" => SourceEvent::EndOfStream,
        _ => return None,
    };
    Some(SourceMessage::Event(SourceEventRecord { sensor: sensor.into(), at, event }))
}

/// The configured CAN bus: logged raw, decoded for health (its signals
/// feed nothing in the pipeline yet).
struct CanInput {
    name: String,
    decoder: CanDecoder,
    values: Vec<seafuse_drivers::can::CanSignalValue>,
}

impl CanInput {
    fn summary(&self) -> seafuse_drivers::DecodeSummary {
        let c = self.decoder.counts();
        let mut s = seafuse_drivers::DecodeSummary::new("can");
        s.bytes = c.frames * seafuse_drivers::can::CAN_FRAME_LEN as u64 + c.skipped_bytes;
        s.skipped_bytes = c.skipped_bytes;
        s.errors_total = c.short + c.error_frames;
        s.records.insert("frames".into(), c.frames);
        s.records.insert("decoded".into(), c.decoded_frames);
        s.records.insert("unknown_id".into(), c.unknown_id);
        s
    }
}

struct Core {
    processor: Processor,
    log: Option<LogHandle>,
    processed_policy: Policy,
    taps: Vec<SwathTap>,
    can: Option<CanInput>,
    outputs: Vec<Output>,
    /// Processed outputs of the current chunk, queued after its raw bytes.
    entries: Vec<Entry>,
    /// Host arrival (monotonic ns) of pings not yet out of the filters.
    arrivals: VecDeque<u64>,
    pings_assembled: u64,
    pings_resolved: u64,
    latencies: VecDeque<u64>,
    onsite: crate::onsite::Onsite,
    /// What the log thread last published: the modem summary reports it.
    log_status: Option<Arc<std::sync::Mutex<crate::log::SinkStatus>>>,
    registration: Option<crate::onboard::worker::Worker>,
}

impl Core {
    /// Whether the log is writing, and the free space under it.
    fn log_state(&self) -> (bool, Option<u64>) {
        let Some(cell) = &self.log_status else { return (false, None) };
        let status = match cell.lock() {
            Ok(g) => g,
            Err(e) => e.into_inner(),
        };
        let logging = !matches!(status.writer.state, crate::log::LogState::Failed { .. });
        (logging, status.writer.disk_free_bytes)
    }

    fn input_for(&mut self, sensor: &str, bytes: &[u8]) -> usize {
        match self.processor.input_index(sensor) {
            Some(i) => i,
            None => self.processor.add_input(Input::sniff(sensor, bytes)),
        }
    }

    async fn on_message(&mut self, msg: SourceMessage) {
        match msg {
            SourceMessage::Chunk(c) => {
                if let Some(log) = &self.log {
                    let raw = Entry::Raw {
                        sensor: c.sensor.clone(),
                        rx_utc_ns: c.rx.utc_ns,
                        rx_mono_ns: Some(c.rx.mono_ns),
                        bytes: c.bytes.clone(),
                    };
                    // Raw waits for room: never dropped before it is logged.
                    log.send(raw, Policy::Wait).await;
                }
                if let Some(can) = self.can.as_mut().filter(|can| *can.name == *c.sensor) {
                    can.decoder.decode_chunk(&c.bytes, &mut can.values);
                    can.values.clear();
                    return;
                }
                let i = self.input_for(&c.sensor, &c.bytes);
                let mut outputs = std::mem::take(&mut self.outputs);
                self.processor.push(i, c.rx, &c.bytes, &mut outputs);
                self.emit(&mut outputs, Some(c.rx));
                self.outputs = outputs;
                self.send_entries().await;
            }
            SourceMessage::Event(e) => {
                let value = event_to_json(&e);
                let deterministic = matches!(
                    e.event,
                    SourceEvent::Connected { .. }
                        | SourceEvent::Disconnected { .. }
                        | SourceEvent::EndOfStream
                );
                if deterministic && let Some(log) = &self.log {
                    // Replayed like raw data, so treated like it.
                    let entry = Entry::Json {
                        topic: EVENTS_TOPIC.to_string(),
                        time_utc_ns: e.at.utc_ns,
                        value,
                    };
                    log.send(entry, Policy::Wait).await;
                }
                if let SourceEvent::Disconnected { .. } = e.event
                    && let Some(i) = self.processor.input_index(&e.sensor)
                {
                    let mut outputs = std::mem::take(&mut self.outputs);
                    self.processor.reset_stream(i, &mut outputs);
                    self.emit(&mut outputs, None);
                    self.outputs = outputs;
                    self.send_entries().await;
                }
            }
        }
    }

    async fn send_entries(&mut self) {
        let Some(log) = &self.log else {
            self.entries.clear();
            return;
        };
        for entry in self.entries.drain(..) {
            log.send(entry, self.processed_policy).await;
        }
    }

    /// Per-ping latency: the host time the chunk completing a ping arrived,
    /// to the host time the ping left the filters (as a swath, or resolved
    /// as no-nav or empty). Pings resolve in arrival order, so the counters'
    /// deltas pair arrivals with resolutions without touching the pings.
    fn time_pings(&mut self, rx: Option<RxTime>) {
        let c = self.processor.counters();
        let (assembled, resolved) = (c.pings, c.swaths + c.no_nav + c.empty_pings);
        let now = monotonic_ns();
        if let Some(rx) = rx.filter(|r| r.mono_ns > 0) {
            for _ in self.pings_assembled..assembled {
                if self.arrivals.len() >= MAX_PINGS_IN_FLIGHT {
                    self.arrivals.pop_front();
                }
                self.arrivals.push_back(rx.mono_ns);
            }
        }
        for _ in self.pings_resolved..resolved {
            let Some(arrived) = self.arrivals.pop_front() else { break };
            if self.latencies.len() >= LATENCY_WINDOW {
                self.latencies.pop_front();
            }
            self.latencies.push_back(now.saturating_sub(arrived));
        }
        self.pings_assembled = assembled;
        self.pings_resolved = resolved;
    }

    /// Turns outputs into log entries (and swaths for the taps).
    fn emit(&mut self, outputs: &mut Vec<Output>, rx: Option<RxTime>) {
        self.time_pings(rx);
        for o in outputs.drain(..) {
            match o {
                Output::Swath(s) => {
                    let swath = Arc::new(s);
                    for tap in &self.taps {
                        tap.offer(&swath);
                    }
                    let (logging, free) = self.log_state();
                    if let Some(m) = self.onsite.on_swath(&swath, logging, free)
                        && self.log.is_some()
                    {
                        self.entries.push(Entry::Json {
                            topic: crate::onsite::MODEM_TOPIC.to_string(),
                            time_utc_ns: swath.time_utc_ns,
                            value: crate::onsite::modem_json(&m),
                        });
                    }
                    if let Some(reg) = &self.registration {
                        reg.offer(&swath);
                    }
                    if self.log.is_some() {
                        self.entries.push(Entry::Swath(swath));
                    }
                }
                Output::Nav { sample, .. } => {
                    if let (Some((lat, lon)), true) = (sample.lat_lon_deg, self.log.is_some()) {
                        self.entries.push(Entry::Fix(Fix {
                            time_utc_ns: sample.time_utc_ns,
                            latitude_deg: lat,
                            longitude_deg: lon,
                            altitude_m: -sample.depth.unwrap_or(0.0),
                            horizontal_std_m: None,
                            vertical_std_m: None,
                        }));
                    }
                }
                Output::NoNav { ping, time_utc_ns, reason } => {
                    if self.log.is_some() {
                        self.entries.push(Entry::Log {
                            time_utc_ns,
                            level: crate::log::LogLevel::Warning,
                            name: "pipeline".into(),
                            text: format!("ping {ping}: no navigation: {reason}"),
                        });
                    }
                }
            }
        }
    }

    /// Logs what the registration worker has finished.
    fn drain_registration(&mut self) {
        let Some(reg) = self.registration.take() else { return };
        reg.drain(|o| self.log_registration(o));
        self.registration = Some(reg);
    }

    /// Registration outputs are processed data: queued after the chunk's
    /// raw bytes under the processed policy, like swaths.
    fn log_registration(&mut self, o: crate::onboard::worker::WorkerOutput) {
        use crate::onboard::worker::WorkerOutput;
        if let WorkerOutput::Update(u) = &o {
            self.onsite.on_registration(
                u.time_utc_ns,
                crate::onboard::modem_code(u.state),
                u.accepted,
                u.fitness,
                u.inlier_rmse,
                &u.transform,
            );
        }
        if let WorkerOutput::Fused(f) = &o {
            self.onsite.on_fused(f);
        }
        if self.log.is_none() {
            return;
        }
        let (bytes, write): (usize, crate::log::WriteFn) = match o {
            WorkerOutput::Update(u) => (
                1024,
                Box::new(move |w: &mut crate::log::LogWriter| w.write_registration_update(&u)),
            ),
            WorkerOutput::Fused(f) => {
                let n = f.swath.soundings.len() * crate::log::FUSED_STRIDE;
                (n, Box::new(move |w: &mut crate::log::LogWriter| w.write_fused(&f)))
            }
        };
        self.entries.push(Entry::With { bytes, write });
    }

    fn status(&self, heartbeat: u64) -> CoreStatus {
        let counts = self.processor.filter_counts();
        let filters = FilterKind::ALL
            .iter()
            .map(|&k| {
                let c = counts.get(k);
                FilterHealth { filter: k.name().to_string(), seen: c.seen, flagged: c.flagged }
            })
            .collect();
        let mut sensors: Vec<_> = self
            .processor
            .inputs()
            .enumerate()
            .filter_map(|(i, input)| {
                let s = self.processor.decode_summary(i)?;
                Some((input.name.clone(), format_name(input.format), s))
            })
            .collect();
        if let Some(can) = &self.can {
            sensors.push((can.name.clone(), "can".into(), can.summary()));
        }
        let mut sorted: Vec<u64> = self.latencies.iter().copied().collect();
        sorted.sort_unstable();
        let pct = |q: f64| {
            let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
            sorted.get(i).map_or(0.0, |&ns| ns as f64 / 1e6)
        };
        CoreStatus {
            heartbeat,
            counters: self.processor.counters().clone(),
            filters,
            sensors,
            latency_p50_ms: pct(0.5),
            latency_p99_ms: pct(0.99),
            time: self.processor.time_snapshot().health(),
            coverage: self.onsite.view(),
            registration: crate::onboard::worker::health(self.registration.as_ref()),
        }
    }
}

async fn core_task(
    mut core: Core,
    mut rx: mpsc::Receiver<SourceMessage>,
    status: watch::Sender<CoreStatus>,
) -> (ProcessorCounters, crate::pipeline::TimeSnapshot) {
    let mut heartbeat = 0u64;
    let mut beat = tokio::time::interval(HEARTBEAT);
    beat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            msg = rx.recv() => match msg {
                Some(m) => {
                    core.on_message(m).await;
                    core.drain_registration();
                    core.send_entries().await;
                }
                None => break,
            },
            _ = beat.tick() => {
                heartbeat += 1;
                let _ = status.send(core.status(heartbeat));
            }
        }
    }
    let mut outputs = std::mem::take(&mut core.outputs);
    core.processor.finish(&mut outputs);
    core.emit(&mut outputs, None);
    if let Some(reg) = core.registration.take() {
        reg.finish(|o| core.log_registration(o));
    }
    core.send_entries().await;
    let _ = status.send(core.status(heartbeat + 1));
    (core.processor.counters().clone(), core.processor.time_snapshot())
}

struct HealthInputs {
    core: watch::Receiver<CoreStatus>,
    sources: Vec<SourceHandle>,
    out: watch::Sender<HealthSnapshot>,
    notifier: Option<Notifier>,
    watchdog_period: Option<Duration>,
    log: Option<LogHandle>,
    log_status: Option<Arc<Mutex<SinkStatus>>>,
    tap_drops: Vec<(String, Arc<AtomicU64>)>,
    shared: HealthShared,
    snapshot_period: Duration,
}

/// The log thread is taken as stuck in a write (a hung disk) when it has
/// not refreshed its figures for this long.
const LOG_STALLED_AFTER: Duration = Duration::from_secs(2);

fn log_view(status: Option<&Arc<Mutex<SinkStatus>>>, log: Option<&LogHandle>) -> LogHealthView {
    let Some(cell) = status else {
        return LogHealthView {
            state: LogStatus::Failed,
            error: Some("log could not be opened".into()),
            ..Default::default()
        };
    };
    let s = cell.lock().map(|s| s.clone()).unwrap_or_else(|e| e.into_inner().clone());
    let h = &s.writer;
    let stalled = s.refreshed_at.elapsed();
    let (state, error) = match &h.state {
        crate::log::LogState::Failed { reason, .. } => (LogStatus::Failed, Some(reason.clone())),
        _ if stalled >= LOG_STALLED_AFTER => (
            LogStatus::Stalled,
            Some(format!(
                "log writer stuck in a write for {:.1} s (disk not responding)",
                stalled.as_secs_f64()
            )),
        ),
        _ => (LogStatus::Ok, None),
    };
    LogHealthView {
        state,
        file: h.file.as_ref().map(|p| p.display().to_string()),
        bytes: h.total_bytes,
        chunks: h.chunks,
        messages: h.messages.values().sum(),
        disk_free_bytes: h.disk_free_bytes,
        error,
        last_error: s.last_error.clone(),
        failures: s.failures,
        lost_messages: h.dropped,
        dropped_processed: s.dropped_processed,
        queued_kib: log.map_or(s.queued_kib, LogHandle::queued_kib),
        files: h.files,
    }
}

async fn health_task(h: HealthInputs) {
    let HealthInputs {
        mut core,
        sources,
        out,
        notifier,
        watchdog_period,
        log,
        log_status,
        tap_drops,
        shared,
        snapshot_period,
    } = h;
    let started = Instant::now();
    let mut gate = WatchdogGate::default();
    let period = watchdog_period
        .map_or(Duration::from_millis(500), |p| (p / 2).min(Duration::from_millis(500)));
    let mut tick = tokio::time::interval(period);
    let mut last_chunks: Vec<(u64, Instant)> =
        sources.iter().map(|_| (0, Instant::now())).collect();
    let mut rates: Vec<f64> = vec![0.0; sources.len()];
    let mut last_snapshot_logged: Option<Instant> = None;
    loop {
        tick.tick().await;
        let status = core.borrow_and_update().clone();
        let now_mono = monotonic_ns();
        let mut sensors = Vec::new();
        for (i, s) in sources.iter().enumerate() {
            let snap = s.stats.snapshot(now_mono);
            if let (Some(last), Some(rate)) = (last_chunks.get_mut(i), rates.get_mut(i)) {
                let dt = last.1.elapsed().as_secs_f64();
                if dt >= 1.0 {
                    *rate = (snap.chunks.saturating_sub(last.0)) as f64 / dt;
                    *last = (snap.chunks, Instant::now());
                }
            }
            let decode = status
                .sensors
                .iter()
                .find(|(n, _, _)| *n == s.name)
                .map(|(_, _, d)| d.clone())
                .unwrap_or_default();
            sensors.push(SensorHealth {
                name: s.name.clone(),
                kind: s.kind.clone(),
                connected: snap.connected,
                message_rate_hz: rates.get(i).copied().unwrap_or(0.0),
                last_message_age_s: snap.last_rx_age_s,
                messages: snap.chunks,
                bytes: snap.bytes,
                decode_errors: decode.errors_total,
                skipped_bytes: decode.skipped_bytes,
                bad_checksum: decode.bad_checksum,
                reconnects: snap.reconnects,
            });
        }
        let log_health = log_view(log_status.as_ref(), log.as_ref());
        let tap_dropped: u64 = tap_drops.iter().map(|(_, d)| d.load(Ordering::Relaxed)).sum();
        let mut snapshot = HealthSnapshot {
            time_utc_ns: RxTime::now().utc_ns,
            uptime_s: started.elapsed().as_secs_f64(),
            sensors,
            time: status.time.clone(),
            pipeline: PipelineHealth {
                pings: status.counters.pings,
                soundings: status.counters.soundings,
                no_nav_pings: status.counters.no_nav,
                dropped_processed: log_health.dropped_processed + tap_dropped,
                latency_p50_ms: status.latency_p50_ms,
                latency_p99_ms: status.latency_p99_ms,
                heartbeat: status.heartbeat,
            },
            filters: status.filters.clone(),
            registration: status.registration.clone(),
            log: log_health,
            extra: Default::default(),
            coverage: status.coverage.clone(),
        };
        shared.apply(&mut snapshot);
        if let Some(n) = &notifier {
            if gate.should_ping(status.heartbeat) {
                let _ = n.watchdog();
            }
            let (overall, reasons) = snapshot.assess();
            let line = format!(
                "{overall:?}: {} pings, {} soundings{}",
                status.counters.pings,
                status.counters.soundings,
                reasons.first().map(|r| format!("; {r}")).unwrap_or_default()
            );
            let _ = n.status(&line);
        }
        if let Some(log) = &log
            && last_snapshot_logged.is_none_or(|t| t.elapsed() >= snapshot_period)
            && let Ok(value) = serde_json::to_value(&snapshot)
        {
            last_snapshot_logged = Some(Instant::now());
            let entry = Entry::Json {
                topic: HEALTH_TOPIC.to_string(),
                time_utc_ns: snapshot.time_utc_ns,
                value,
            };
            log.offer(entry);
        }
        let _ = out.send(snapshot);
    }
}
