//! The core task: every raw chunk, in arrival order, queued raw for the
//! log thread (waiting for room), then through the one [`Processor`], then
//! its outputs queued for the log (under the processed policy) and offered
//! to the registration worker. One task doing both in arrival order is what
//! makes a replay of the log reproduce the live run's outputs exactly.

use crate::replay::{EVENTS_TOPIC, event_to_json};
use crate::sink::{Entry, LogHandle, Policy};
use crate::sources::format_name;
use seafuse_config::FilterKind;
use seafuse_core::coverage::Tracker;
use seafuse_core::health::FilterHealth;
use seafuse_core::pipeline::{Input, Output, Processor, ProcessorCounters};
use seafuse_drivers::can::CanDecoder;
use seafuse_drivers::transport::{SourceEvent, SourceMessage};
use seafuse_drivers::{RxTime, rx::monotonic_ns};
use seafuse_log::Fix;
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;

/// How often the core task publishes its status and beats its heart.
const HEARTBEAT: Duration = Duration::from_millis(250);
/// Ping latencies kept for the percentiles.
const LATENCY_WINDOW: usize = 4096;
/// Pings timed at once (far more than the filters and the hold queue keep).
const MAX_PINGS_IN_FLIGHT: usize = 4096;
/// How long a stop waits for on-board SLAM to end, after the tracker
/// (told to stop before the tracker is waited for, so the waits overlap):
/// nothing of the graph is logged yet, so only its last health answer
/// is lost by not waiting, and the stop's budget belongs to the log.
const STOP_WAIT_SLAM: Duration = Duration::from_secs(1);

/// How long a stop waits for the registration worker's last results. The
/// unit's `TimeoutStopSec` is 20 s; the log's backlog needs the rest.
const STOP_WAIT_REGISTRATION: Duration = Duration::from_secs(2);

/// The coverage footprint, once [`crate::model`] has read the model.
pub(crate) type CoverageReady = tokio::sync::oneshot::Receiver<ModelReady>;

/// What the model thread hands the core task: the coverage footprint, the
/// model as the log shows it (`None` when it could not be read), and the
/// footprint the log draws coverage on, with `coverage.min_soundings`.
pub(crate) type ModelReady = (
    Result<Tracker, String>,
    Option<seafuse_log::ModelRecord>,
    Option<(seafuse_core::layer::LayerFootprint, u32)>,
);

/// The core task's view, published for the health task.
#[derive(Debug, Clone, Default)]
pub(crate) struct CoreStatus {
    pub(crate) heartbeat: u64,
    pub(crate) counters: ProcessorCounters,
    pub(crate) filters: Vec<FilterHealth>,
    pub(crate) sensors: Vec<(String, String, seafuse_drivers::DecodeSummary)>,
    pub(crate) latency_p50_ms: f64,
    pub(crate) latency_p99_ms: f64,
    pub(crate) time: seafuse_core::health::TimeHealth,
    pub(crate) coverage: seafuse_core::coverage::CoverageView,
    pub(crate) registration: seafuse_core::health::RegistrationHealth,
}

/// The configured CAN bus: logged raw, decoded for health (its signals
/// feed nothing in the pipeline yet).
pub(crate) struct CanInput {
    pub(crate) name: String,
    pub(crate) decoder: CanDecoder,
    pub(crate) values: Vec<seafuse_drivers::can::CanSignalValue>,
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

pub(crate) struct Core {
    processor: Processor,
    log: Option<LogHandle>,
    processed_policy: Policy,
    can: Option<CanInput>,
    outputs: Vec<Output>,
    /// Entries of the current chunk, queued after its raw bytes in the
    /// order they came, each with its policy: processed outputs under the
    /// processed policy; the mission frame, the model and the grids'
    /// snapshots waiting for room, as the log must hold what its replay does.
    entries: Vec<(Entry, Policy)>,
    /// The grids the log draws, counted here ([`crate::layers`]).
    layers: Option<seafuse_core::layer::Layers>,
    /// Whether the first swath has set the log's mission frame.
    mission_set: bool,
    /// Host arrival (monotonic ns) of pings not yet out of the filters.
    arrivals: VecDeque<u64>,
    pings_assembled: u64,
    pings_resolved: u64,
    latencies: VecDeque<u64>,
    onsite: seafuse_core::onsite::Onsite,
    /// What the log thread last published: the modem summary reports it.
    log_status: Option<Arc<std::sync::Mutex<crate::sink::SinkStatus>>>,
    registration: Option<crate::worker::Worker>,
    /// On-board SLAM (`[slam]`), and what its graph held once it ended.
    slam: Option<crate::slam_worker::SlamWorker>,
    slam_ended: Option<seafuse_core::slam::GraphHealth>,
    /// The coverage footprint while the model is read.
    coverage: Option<CoverageReady>,
    /// A replay waits for the model before its first message, so coverage
    /// and the modem summaries depend on the data alone.
    wait_for_model: bool,
}

impl Core {
    pub(crate) fn new(
        processor: Processor,
        log: Option<LogHandle>,
        processed_policy: Policy,
        can: Option<CanInput>,
        onsite: seafuse_core::onsite::Onsite,
        log_status: Option<Arc<std::sync::Mutex<crate::sink::SinkStatus>>>,
        registration: Option<crate::worker::Worker>,
    ) -> Core {
        Core {
            processor,
            log,
            processed_policy,
            can,
            outputs: Vec::new(),
            entries: Vec::new(),
            layers: None,
            mission_set: false,
            arrivals: VecDeque::new(),
            pings_assembled: 0,
            pings_resolved: 0,
            latencies: VecDeque::new(),
            onsite,
            log_status,
            registration,
            slam: None,
            slam_ended: None,
            coverage: None,
            wait_for_model: false,
        }
    }

    /// Offers every filtered swath to on-board SLAM too.
    pub(crate) fn with_slam(mut self, slam: Option<crate::slam_worker::SlamWorker>) -> Core {
        self.slam = slam;
        self
    }

    /// The grids the log draws (with a log): coverage from the swaths,
    /// change from the fused swaths.
    pub(crate) fn with_layers(mut self, layers: Option<seafuse_core::layer::Layers>) -> Core {
        self.layers = layers;
        self
    }

    /// Coverage's footprint arrives on `ready`; `wait`: before the first message (replay).
    pub(crate) fn with_coverage(mut self, ready: Option<CoverageReady>, wait: bool) -> Core {
        self.coverage = ready;
        self.wait_for_model = wait;
        self
    }

    /// Whether the log is writing, and the free space under it. Without
    /// the log thread's figures (a replay: the desk's disk is not the
    /// vehicle's, and its free space would make two replays differ), a
    /// log that is open counts as writing and the free space as unknown.
    fn log_state(&self) -> (bool, Option<u64>) {
        let Some(cell) = &self.log_status else { return (self.log.is_some(), None) };
        let status = match cell.lock() {
            Ok(g) => g,
            Err(e) => e.into_inner(),
        };
        let logging = !matches!(status.writer.state, seafuse_log::LogState::Failed { .. });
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
        for (entry, policy) in self.entries.drain(..) {
            log.send(entry, policy).await;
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

    /// Turns outputs into log entries (and swaths for the registration worker).
    fn emit(&mut self, outputs: &mut Vec<Output>, rx: Option<RxTime>) {
        self.time_pings(rx);
        for o in outputs.drain(..) {
            match o {
                Output::Swath(s) => {
                    let swath = Arc::new(s);
                    let (logging, free) = self.log_state();
                    if let Some(m) = self.onsite.on_swath(&swath, logging, free)
                        && self.log.is_some()
                    {
                        self.processed(Entry::Json {
                            topic: seafuse_core::onsite::MODEM_TOPIC.to_string(),
                            time_utc_ns: swath.time_utc_ns,
                            value: seafuse_core::onsite::modem_json(&m),
                        });
                    }
                    if let Some(reg) = &self.registration {
                        reg.offer(&swath);
                    }
                    if let Some(slam) = &self.slam {
                        slam.offer(&swath);
                    }
                    if self.log.is_some() {
                        self.on_logged_swath(&swath);
                        self.processed(Entry::Swath(swath));
                    }
                }
                Output::Nav { sample, .. } => {
                    if let (Some((lat, lon)), true) = (sample.lat_lon_deg, self.log.is_some()) {
                        self.processed(Entry::Fix(Fix {
                            time_utc_ns: sample.time_utc_ns,
                            latitude_deg: lat,
                            longitude_deg: lon,
                            // The INS gives depth (on `/nav/pose`), not a
                            // height above the ellipsoid.
                            altitude_m: f64::NAN,
                            horizontal_std_m: None,
                            vertical_std_m: None,
                        }));
                    }
                }
                Output::NoNav { ping, time_utc_ns, reason } => {
                    if self.log.is_some() {
                        self.processed(Entry::Log {
                            time_utc_ns,
                            level: seafuse_log::LogLevel::Warning,
                            name: "pipeline".into(),
                            text: format!("ping {ping}: no navigation: {reason}"),
                        });
                    }
                }
            }
        }
    }

    /// A processed output, queued under the processed policy.
    fn processed(&mut self, entry: Entry) {
        self.entries.push((entry, self.processed_policy));
    }

    /// Where the grids' placement comes from at a swath.
    fn at(&self, time_utc_ns: i64, utm_zone: i8) -> crate::layers::At {
        let model_to_utm = self.layers.as_ref().and_then(|l| l.model_to_utm().copied());
        crate::layers::At { time_utc_ns, utm_zone, model_to_utm }
    }

    /// A swath about to be logged: the first sets the log's mission frame
    /// (and the model's time), then it is counted into coverage, and the
    /// coverage snapshot queued when due. Both wait for room: taken from
    /// the swaths as the core task sees them, not from the entries the log
    /// happened to write, they are the same live and in a replay.
    fn on_logged_swath(&mut self, swath: &seafuse_core::sounding::Swath) {
        if !self.mission_set {
            self.mission_set = true;
            let (t, zone, p) = (swath.time_utc_ns, swath.utm_zone, swath.pose);
            let write: crate::sink::WriteFn =
                Box::new(move |w| w.set_mission(t, zone, p.easting, p.northing));
            self.entries.push((Entry::With { bytes: 0, write }, Policy::Wait));
        }
        let Some(snapshot) = self.layers.as_mut().and_then(|l| l.add_swath(swath)) else {
            return;
        };
        let at = self.at(swath.time_utc_ns, swath.utm_zone);
        self.entries.push((crate::layers::coverage_entry(snapshot, at), Policy::Wait));
    }

    /// The model is read: coverage starts (the modem's, and the grid's on
    /// its footprint), and the log gets the model once (it waits in the
    /// log for the mission frame, so a replay, which reads the model before
    /// its first message, logs the same). It waits for room in the log's
    /// queue rather than being dropped: a dive's log must hold what its
    /// replay will; it counts in the queue's bound by what it holds.
    fn install(&mut self, (footprint, model, layer): ModelReady) {
        self.onsite.install(footprint);
        if let (Some((f, min)), Some(layers)) = (layer, self.layers.as_mut()) {
            layers.install(f, min);
        }
        if self.log.is_none() {
            return;
        }
        if let Some(model) = model {
            let bytes = model.bytes();
            let write: crate::sink::WriteFn = Box::new(move |w| w.write_model(model));
            self.entries.push((Entry::With { bytes, write }, Policy::Wait));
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
    fn log_registration(&mut self, o: crate::worker::WorkerOutput) {
        use crate::worker::WorkerOutput;
        if let WorkerOutput::Update(u) = &o {
            self.onsite.on_registration(
                u.time_utc_ns,
                seafuse_core::onboard::modem_code(u.state),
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
        let (bytes, write): (usize, crate::sink::WriteFn) = match o {
            WorkerOutput::Update(u) => (
                1024,
                Box::new(move |w: &mut seafuse_log::LogWriter| w.write_registration_update(&u)),
            ),
            WorkerOutput::Fused(f) => {
                // Counted here, not by the entry, which a full queue may drop.
                let change = self.layers.as_mut().and_then(|l| l.add_fused(&f));
                let at = self.at(f.swath.time_utc_ns, f.swath.utm_zone);
                if let Some(snapshot) = change {
                    let entry = crate::layers::change_entry(snapshot, at);
                    self.entries.push((entry, Policy::Wait));
                }
                let n = f.swath.soundings.len() * seafuse_log::FUSED_STRIDE;
                (n, Box::new(move |w: &mut seafuse_log::LogWriter| w.write_fused(&f)))
            }
        };
        self.processed(Entry::With { bytes, write });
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
            registration: seafuse_core::health::RegistrationHealth {
                graph: self.slam.as_ref().map(|s| s.health()).or_else(|| self.slam_ended.clone()),
                ..crate::worker::health(self.registration.as_ref())
            },
        }
    }
}

/// Runs until the raw queue closes. `stopping` turned true means a stop
/// (not the end of a recording): the registration worker's queue is then
/// abandoned rather than worked through.
pub(crate) async fn core_task(
    mut core: Core,
    mut rx: crate::arrivals::Arrivals,
    status: watch::Sender<CoreStatus>,
    stopping: watch::Receiver<bool>,
) -> (ProcessorCounters, seafuse_core::pipeline::TimeSnapshot) {
    let mut heartbeat = 0u64;
    let mut beat = tokio::time::interval(HEARTBEAT);
    beat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut coverage = core.coverage.take();
    if core.wait_for_model && coverage.is_some() {
        // A stop while the model is still being read (a stalled mount) must not hang.
        let mut stop = stopping.clone();
        let footprint = tokio::select! {
            f = wait_coverage(&mut coverage) => f,
            _ = async {
                if stop.wait_for(|s| *s).await.is_err() {
                    std::future::pending::<()>().await;
                }
            } => (Err("stopped before the model was read".into()), None, None),
        };
        coverage = None;
        core.install(footprint);
    }
    loop {
        tokio::select! {
            footprint = wait_coverage(&mut coverage) => {
                coverage = None;
                core.install(footprint);
            }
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
    if *stopping.borrow()
        && let Some(slam) = core.slam.as_mut()
    {
        // Its queue skipped now, so that it ends while the tracker is waited for.
        slam.begin_stop();
    }
    if let Some(reg) = core.registration.take() {
        // Waiting for the tracker blocks: off the runtime, where the health
        // task and the socket keep answering meanwhile.
        let stop = *stopping.borrow();
        let outputs = tokio::task::spawn_blocking(move || {
            let mut outputs = Vec::new();
            if stop {
                reg.abandon(STOP_WAIT_REGISTRATION, |o| outputs.push(o));
            } else {
                reg.finish(|o| outputs.push(o));
            }
            outputs
        })
        .await
        .unwrap_or_default();
        for o in outputs {
            core.log_registration(o);
        }
    }
    if let Some(slam) = core.slam.take() {
        // As for the tracker: the last submap and solve, off the runtime.
        let stop = *stopping.borrow();
        let ended = tokio::task::spawn_blocking(move || {
            if stop { slam.abandon(STOP_WAIT_SLAM) } else { slam.finish() }
        })
        .await
        .ok();
        core.slam_ended = ended;
    }
    core.send_entries().await;
    let _ = status.send(core.status(heartbeat + 1));
    (core.processor.counters().clone(), core.processor.time_snapshot())
}

/// The footprint when it comes; never, once delivered or with none coming.
async fn wait_coverage(ready: &mut Option<CoverageReady>) -> ModelReady {
    match ready.as_mut() {
        Some(rx) => rx.await.unwrap_or_else(|_| (Err("model reader ended".into()), None, None)),
        None => std::future::pending().await,
    }
}
