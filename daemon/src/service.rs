//! The running service: sources → [`Processor`] → sinks (MCAP log, health).
//!
//! One task per source (sonar TCP, serial ports, UDP; or the replay of a
//! recording) sends raw chunks into one bounded channel whose policy is to
//! *wait*: raw data is never dropped before it is logged. The core task
//! logs every chunk raw, then hands it to the [`Processor`], then logs the
//! processed outputs; one task doing both in arrival order is what makes a
//! replay of the log reproduce the live run's outputs exactly. A health
//! task assembles snapshots for the operator socket from shared counters,
//! and pings systemd's watchdog only while the core task's heartbeat moves.

use crate::health::{
    FilterHealth, HealthSnapshot, LogHealth as LogHealthView, PipelineHealth, SensorHealth,
    ServerLimits,
};
use crate::log::{Fix, LogReader, LogWriter, PoseRecord};
use crate::notify::{Notifier, WatchdogGate};
use crate::pipeline::{Input, Output, Processor, ProcessorCounters, ProcessorError};
use seafuse_config::{Config, FilterKind, StreamFormat};
use seafuse_drivers::transport::{
    RawChunk, SourceEvent, SourceEventRecord, SourceMessage, SourceStats, TcpSource, UdpSource,
};
use seafuse_drivers::{RxTime, rx::monotonic_ns};
use serde_json::json;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// Raw chunks in flight between sources and the core task. At the MB2250's
/// ~1 MB/s this is several seconds of data before a source has to wait.
const RAW_QUEUE: usize = 4096;
/// Topic of source connection events, replayed like raw data.
pub const EVENTS_TOPIC: &str = "/raw_events";
/// How often the core task publishes its status and beats its heart.
const HEARTBEAT: Duration = Duration::from_millis(250);
/// Ping latencies kept for the percentiles.
const LATENCY_WINDOW: usize = 4096;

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
    pub log: Option<crate::log::LogHealth>,
    pub log_error: Option<String>,
}

/// The core task's view, published for the health task.
#[derive(Debug, Clone, Default)]
struct CoreStatus {
    heartbeat: u64,
    counters: ProcessorCounters,
    filters: Vec<FilterHealth>,
    sensors: Vec<(String, String, seafuse_drivers::DecodeSummary)>,
    log: LogHealthView,
    latency_p50_ms: f64,
    latency_p99_ms: f64,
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
    mut shutdown: watch::Receiver<bool>,
    serve_health: bool,
) -> Result<RunReport, ServiceError> {
    let (tx, rx) = mpsc::channel::<SourceMessage>(RAW_QUEUE);
    let (stop_sources_tx, stop_sources) = watch::channel(false);
    let mut inputs = Input::from_config(&config);
    let mut sources = Vec::new();
    let mut tasks = tokio::task::JoinSet::new();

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
        }
        Mode::Replay { path, speed } => {
            let reader = LogReader::open(path)?;
            // Sensors recorded but not configured are decoded by what their bytes look like.
            for c in reader.channels() {
                if let Some(name) = c.topic.strip_prefix(crate::log::RAW_PREFIX)
                    && !inputs.iter().any(|i| i.name == name)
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

    let notifier = Notifier::from_env();
    if let Some(n) = &notifier {
        let _ = n.ready();
    }

    let (core_tx, core_rx) = watch::channel(CoreStatus::default());
    let processor = Processor::new(&config, std::mem::take(&mut inputs))?;
    let writer = match LogWriter::create(&config.log, &config.vehicle.name) {
        Ok(w) => Some(w),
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
    let core = tokio::spawn(core(processor, writer, rx, core_tx, registration));
    let health = tokio::spawn(health_task(core_rx, sources, health_tx, notifier));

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
    result.map_err(|e| ServiceError::Source(format!("core task: {e}")))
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

struct Core {
    processor: Processor,
    writer: Option<LogWriter>,
    log_error: Option<String>,
    outputs: Vec<Output>,
    latencies: VecDeque<u64>,
    registration: Option<crate::onboard::worker::Worker>,
}

impl Core {
    fn input_for(&mut self, sensor: &str, bytes: &[u8]) -> usize {
        match self.processor.input_index(sensor) {
            Some(i) => i,
            None => self.processor.add_input(Input::sniff(sensor, bytes)),
        }
    }

    fn log<T>(&mut self, r: Result<T, crate::log::LogError>) {
        if let Err(e) = r
            && self.log_error.is_none()
        {
            tracing::error!("log: {e}");
            self.log_error = Some(e.to_string());
        }
    }

    fn on_message(&mut self, msg: SourceMessage) {
        match msg {
            SourceMessage::Chunk(c) => {
                if let Some(w) = self.writer.as_mut() {
                    let r = w.write_raw_rx(&c.sensor, c.rx.utc_ns, Some(c.rx.mono_ns), &c.bytes);
                    self.log(r);
                }
                let i = self.input_for(&c.sensor, &c.bytes);
                let mut outputs = std::mem::take(&mut self.outputs);
                self.processor.push(i, c.rx, &c.bytes, &mut outputs);
                self.emit(&mut outputs, Some(c.rx));
                self.outputs = outputs;
            }
            SourceMessage::Event(e) => {
                let value = event_to_json(&e);
                let deterministic = matches!(
                    e.event,
                    SourceEvent::Connected { .. }
                        | SourceEvent::Disconnected { .. }
                        | SourceEvent::EndOfStream
                );
                if deterministic && let Some(w) = self.writer.as_mut() {
                    let r = w.write_json(EVENTS_TOPIC, e.at.utc_ns, &value);
                    self.log(r);
                }
                if let SourceEvent::Disconnected { .. } = e.event
                    && let Some(i) = self.processor.input_index(&e.sensor)
                {
                    let mut outputs = std::mem::take(&mut self.outputs);
                    self.processor.reset_stream(i, &mut outputs);
                    self.emit(&mut outputs, None);
                    self.outputs = outputs;
                }
            }
        }
    }

    fn emit(&mut self, outputs: &mut Vec<Output>, rx: Option<RxTime>) {
        for o in outputs.drain(..) {
            match o {
                Output::Swath(s) => {
                    if let Some(rx) = rx.filter(|r| r.mono_ns > 0) {
                        if self.latencies.len() >= LATENCY_WINDOW {
                            self.latencies.pop_front();
                        }
                        self.latencies.push_back(monotonic_ns().saturating_sub(rx.mono_ns));
                    }
                    if let Some(w) = self.writer.as_mut() {
                        let pose = PoseRecord {
                            time_utc_ns: s.time_utc_ns,
                            utm_zone: s.utm_zone,
                            pose: s.pose,
                        };
                        let r = w.write_pose(&pose).and_then(|()| w.write_swath(&s));
                        self.log(r);
                    }
                    if let Some(reg) = &self.registration {
                        reg.offer(&s);
                    }
                }
                Output::Nav { sample, .. } => {
                    if let (Some((lat, lon)), Some(w)) = (sample.lat_lon_deg, self.writer.as_mut())
                    {
                        let fix = Fix {
                            time_utc_ns: sample.time_utc_ns,
                            latitude_deg: lat,
                            longitude_deg: lon,
                            altitude_m: -sample.depth.unwrap_or(0.0),
                            horizontal_std_m: None,
                            vertical_std_m: None,
                        };
                        let r = w.write_fix(&fix);
                        self.log(r);
                    }
                }
                Output::NoNav { ping, time_utc_ns, reason } => {
                    if let Some(w) = self.writer.as_mut() {
                        let text = format!("ping {ping}: no navigation: {reason}");
                        let r = w.write_log(
                            time_utc_ns,
                            crate::log::LogLevel::Warning,
                            "pipeline",
                            &text,
                        );
                        self.log(r);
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

    fn log_registration(&mut self, o: crate::onboard::worker::WorkerOutput) {
        use crate::onboard::worker::WorkerOutput;
        let Some(w) = self.writer.as_mut() else { return };
        let r = match &o {
            WorkerOutput::Update(u) => w.write_registration_update(u),
            WorkerOutput::Fused(f) => w.write_fused(f),
        };
        self.log(r);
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
        let sensors = self
            .processor
            .inputs()
            .enumerate()
            .filter_map(|(i, input)| {
                let s = self.processor.decode_summary(i)?;
                Some((input.name.clone(), format_name(input.format), s))
            })
            .collect();
        let mut sorted: Vec<u64> = self.latencies.iter().copied().collect();
        sorted.sort_unstable();
        let pct = |q: f64| {
            let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
            sorted.get(i).map_or(0.0, |&ns| ns as f64 / 1e6)
        };
        let log = match &self.writer {
            Some(w) => {
                let h = w.health();
                let failed = matches!(h.state, crate::log::LogState::Failed { .. });
                LogHealthView {
                    state: if failed { "failed".into() } else { "ok".into() },
                    file: h.file.as_ref().map(|p| p.display().to_string()),
                    bytes: h.total_bytes,
                    chunks: h.chunks,
                    messages: h.messages.values().sum(),
                    disk_free_bytes: h.disk_free_bytes,
                    error: match &h.state {
                        crate::log::LogState::Failed { reason, .. } => Some(reason.clone()),
                        _ => self.log_error.clone(),
                    },
                }
            }
            None => LogHealthView {
                state: "failed".into(),
                error: Some("log could not be opened".into()),
                ..Default::default()
            },
        };
        CoreStatus {
            heartbeat,
            counters: self.processor.counters().clone(),
            filters,
            sensors,
            log,
            latency_p50_ms: pct(0.5),
            latency_p99_ms: pct(0.99),
            registration: crate::onboard::worker::health(self.registration.as_ref()),
        }
    }
}

async fn core(
    processor: Processor,
    writer: Option<LogWriter>,
    mut rx: mpsc::Receiver<SourceMessage>,
    status: watch::Sender<CoreStatus>,
    registration: Option<crate::onboard::worker::Worker>,
) -> RunReport {
    let mut core = Core {
        processor,
        writer,
        log_error: None,
        outputs: Vec::new(),
        latencies: VecDeque::new(),
        registration,
    };
    let mut heartbeat = 0u64;
    let mut beat = tokio::time::interval(HEARTBEAT);
    beat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let flush_due = core.writer.as_ref().and_then(LogWriter::next_flush_due);
        tokio::select! {
            msg = rx.recv() => match msg {
                Some(m) => {
                    core.on_message(m);
                    core.drain_registration();
                }
                None => break,
            },
            _ = async {
                match flush_due {
                    Some(t) => tokio::time::sleep_until(t.into()).await,
                    None => std::future::pending().await,
                }
            } => {
                if let Some(w) = core.writer.as_mut() {
                    w.tick();
                }
            }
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
    let _ = status.send(core.status(heartbeat + 1));
    let (log, log_error) = match core.writer.take() {
        Some(w) => match w.finish() {
            Ok(h) => (Some(h), core.log_error.take()),
            Err(e) => (None, Some(e.to_string())),
        },
        None => (None, Some("log could not be opened".into())),
    };
    RunReport { counters: core.processor.counters().clone(), log, log_error }
}

async fn health_task(
    mut core: watch::Receiver<CoreStatus>,
    sources: Vec<SourceHandle>,
    out: watch::Sender<HealthSnapshot>,
    notifier: Option<Notifier>,
) {
    let started = Instant::now();
    let mut gate = WatchdogGate::default();
    let period = crate::notify::watchdog_period()
        .map_or(Duration::from_millis(500), |p| (p / 2).min(Duration::from_millis(500)));
    let mut tick = tokio::time::interval(period);
    let mut last_chunks: Vec<(u64, Instant)> =
        sources.iter().map(|_| (0, Instant::now())).collect();
    let mut rates: Vec<f64> = vec![0.0; sources.len()];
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
        let snapshot = HealthSnapshot {
            time_utc_ns: RxTime::now().utc_ns,
            uptime_s: started.elapsed().as_secs_f64(),
            sensors,
            time: crate::health::TimeHealth { pps_state: "absent".into(), ..Default::default() },
            pipeline: PipelineHealth {
                pings: status.counters.pings,
                soundings: status.counters.soundings,
                no_nav_pings: status.counters.no_nav,
                dropped_processed: 0,
                latency_p50_ms: status.latency_p50_ms,
                latency_p99_ms: status.latency_p99_ms,
            },
            filters: status.filters.clone(),
            registration: status.registration.clone(),
            log: status.log.clone(),
        };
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
        let _ = out.send(snapshot);
    }
}
