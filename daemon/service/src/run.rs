//! One run of the service, wired from the configuration: sources → the
//! core task → the log thread and the registration worker, beside the
//! health task and the socket. Each piece lives in its own module; this
//! one only starts them, waits for the end, and stops them in order.

use crate::arrivals::Arrivals;
use crate::core::{CanInput, Core, CoreStatus, core_task};
use crate::health::{HealthError, ServerLimits};
use crate::notify::Notifier;
use crate::sink::{LogSink, Policy, SinkError};
use crate::sources::{Source, SourceError};
use crate::status::{HealthInputs, health_task};
use crate::worker::Worker;
use seafuse_config::Config;
use seafuse_core::health::{HealthShared, HealthSnapshot};
use seafuse_core::onsite::Onsite;
use seafuse_core::pipeline::{Input, Processor, ProcessorCounters, ProcessorError, TimeSnapshot};
use seafuse_drivers::can::{CanDecoder, CanOpener, CanSignalTable};
use seafuse_log::{ChunkClock, LogHealth, LogReadError, LogReader, RAW_PREFIX, Storage};
use std::path::PathBuf;
use std::time::Duration;
use tokio::sync::watch;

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
    Health(#[from] HealthError),
    #[error("{0}")]
    Replay(#[from] LogReadError),
    #[error(transparent)]
    Source(#[from] SourceError),
    #[error("log: {0}")]
    Log(#[from] SinkError),
    #[error("live view: {0}")]
    View(#[from] crate::view::ViewError),
}

/// What a finished run did.
#[derive(Debug, Clone)]
pub struct RunReport {
    pub counters: ProcessorCounters,
    /// The log's final figures, if it finished cleanly.
    pub log: Option<LogHealth>,
    /// Why the log did not finish cleanly (it had failed and not recovered).
    pub log_error: Option<String>,
    /// The last log write error of the run, even if logging recovered.
    pub log_last_error: Option<String>,
    /// Processed values dropped because the log thread fell behind.
    pub dropped_processed: u64,
    /// The clock model at the end of the run.
    pub time: TimeSnapshot,
}

/// What a caller can plug into [`run_with`]; `Default` is the plain service.
#[derive(Default)]
pub struct Extensions {
    /// Log storage instead of `log.dir` (tests: a disk that fills or stalls).
    pub storage: Option<Box<dyn Storage>>,
    /// Opens the CAN socket instead of `sensors.can.interface` (tests: a socketpair).
    pub can_opener: Option<CanOpener>,
    /// Fields other workers add to health answers.
    pub health: HealthShared,
    /// systemd notification instead of `NOTIFY_SOCKET`.
    pub notifier: Option<Notifier>,
    /// Watchdog period instead of `WATCHDOG_USEC`.
    pub watchdog_period: Option<Duration>,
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
    // First, before any sensor is touched: a second service on the same
    // configuration must fail here, not after taking the sonar's connection.
    // The socket file goes when this run ends, however it ends.
    let (health_socket, _socket_file) = match serve_health {
        true => {
            let (listener, file) = crate::health::bind(&config.health.socket)?;
            (Some(listener), Some(file))
        }
        false => (None, None),
    };
    // Then the log, before any sensor: every byte a source reads has
    // somewhere to go, and the warnings of the start reach `/log`.
    let replaying = matches!(mode, Mode::Replay { .. });
    // A replay's chunks end by data time, so its files depend on the data alone.
    let clock = if replaying { ChunkClock::Data } else { ChunkClock::Host };
    // The live view before the log: the log's first message is offered to it.
    let mut view = match crate::view::View::start(
        &config.view,
        &config.vehicle.name,
        Some(ext.health.clone()),
    ) {
        Ok(view) => view,
        // A tether unplugged at start must not cost the dive its log: the
        // view is an extra, the log is not.
        Err(e @ crate::view::ViewError::Bind { .. }) => {
            tracing::warn!("live view off: {e}");
            None
        }
        Err(e) => return Err(e.into()),
    };
    let tap = view.as_mut().and_then(crate::view::View::take_tap);
    let sink = match ext.storage.take() {
        Some(storage) => LogSink::with_storage(
            &config.log,
            &config.vehicle.name,
            storage,
            clock,
            crate::sink::Recorded::from_config(&config),
            tap,
        ),
        None => LogSink::start(
            &config.log,
            &config.vehicle.name,
            clock,
            crate::sink::Recorded::from_config(&config),
            tap,
        ),
    };
    // A dive without its log is lost: exit, and let systemd restart us.
    let sink = Some(sink?);
    let log = sink.as_ref().map(LogSink::handle);
    // Live, the service's warnings go on `/log` too (not in a replay: see `log_layer`).
    let warnings_to_log = log
        .clone()
        .filter(|_| !replaying)
        .map(|h| crate::log_layer::LogForward::attach_global(Box::new(h)));
    let mut arrivals = Arrivals::new();
    let (stop_sources_tx, stop_sources) = watch::channel(false);
    let inputs = Input::from_config(&config);
    let can = match &config.sensors.can {
        Some(c) => Some(CanInput {
            name: c.name.clone(),
            decoder: CanDecoder::new(
                CanSignalTable::from_config(c)
                    .map_err(|e| SourceError(format!("sensors.can: {e}")))?,
            ),
            values: Vec::new(),
        }),
        None => None,
    };

    let planned = match &mode {
        Mode::Live => Source::live(&config, ext.can_opener.take()).await?,
        Mode::Replay { path, speed } => {
            let reader = LogReader::open(path)?;
            // Sensors recorded but not configured are decoded by what their bytes look like.
            for c in reader.channels() {
                if let Some(name) = c.topic.strip_prefix(RAW_PREFIX)
                    && !inputs.iter().any(|i| i.name == name)
                    && can.as_ref().is_none_or(|c| c.name != name)
                {
                    tracing::info!(
                        "replay: sensor {name} not in the configuration; detecting its format"
                    );
                }
            }
            vec![Source::replay(reader, *speed)]
        }
    };
    let mut tasks = tokio::task::JoinSet::new();
    let mut sources = Vec::new();
    for source in planned {
        let tx = arrivals.queue(source.queue_bound());
        if let Some(h) = source.start(&mut tasks, tx, stop_sources.clone())? {
            sources.push(h);
        }
    }
    // Live, the service runs until told to stop even with no source
    // configured (or all of them gone); a replay ends with its recording.
    let mut keep_open = matches!(mode, Mode::Live).then(|| arrivals.queue(1));

    let (health_tx, health_rx) = watch::channel(HealthSnapshot::default());
    let socket_task = match health_socket {
        Some(listener) => {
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
        }
        None => None,
    };

    let (core_tx, core_rx) = watch::channel(CoreStatus::default());
    let processor = Processor::new(&config, inputs)?;
    // On-board registration on its own thread; a replay waits for it so its
    // results depend on the data alone (see `worker`).
    let (model_tx, model_rx) = std::sync::mpsc::sync_channel(1);
    let registration = Worker::spawn(&config.registration, model_rx, replaying);
    let worker_wants_model = registration.is_some();
    let onsite = Onsite::new(&config);
    let (coverage_tx, coverage_rx) = match onsite.waiting_for_model() {
        true => {
            let (tx, rx) = tokio::sync::oneshot::channel();
            (Some(tx), Some(rx))
        }
        false => (None, None),
    };
    let log_status = sink.as_ref().map(LogSink::status_cell);
    // Live outputs give way to raw data; a replay has no deadline, so it loses nothing.
    let processed_policy = match mode {
        Mode::Live => Policy::DropNewest,
        Mode::Replay { .. } => Policy::Wait,
    };
    let core = Core::new(
        processor,
        log.clone(),
        processed_policy,
        can,
        onsite,
        log_status.clone().filter(|_| !replaying),
        registration,
    )
    .with_slam(crate::slam_worker::SlamWorker::spawn(&config.slam, replaying))
    .with_coverage(coverage_rx, replaying)
    .with_layers(log.is_some().then(|| {
        let p = config.registration.placement;
        seafuse_core::layer::Layers::new(
            p.map(|p| p.model_to_world()),
            p.map(|p| p.world_to_model()),
        )
    }));
    let core = tokio::spawn(core_task(core, arrivals, core_tx, shutdown.clone()));
    // Once the log, the sources and the core task are up: systemd counts
    // the service as up only then (the model follows; it is never waited for).
    let notifier = ext.notifier.take().or_else(Notifier::from_env);
    if let Some(n) = &notifier {
        let _ = n.ready();
    }
    let health = tokio::spawn(health_task(HealthInputs {
        core: core_rx,
        sources,
        out: health_tx,
        notifier,
        watchdog_period: ext.watchdog_period.or_else(crate::notify::watchdog_period),
        log,
        log_status,
        shared: ext.health.clone(),
        snapshot_period: Duration::from_secs_f64(
            config.health.snapshot_period_s.clamp(0.1, 3600.0),
        ),
        log_snapshots: !replaying,
    }));

    // The model last, with the log and the core task up: pings meanwhile are
    // logged and processed at once.
    crate::model::load(
        &config,
        crate::model::Deliveries {
            coverage: coverage_tx,
            worker: worker_wants_model.then_some(model_tx),
        },
    );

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
    drop(warnings_to_log);
    let (counters, time) = result.map_err(|e| SourceError(format!("core task: {e}")))?;
    let (log, log_error, log_last_error, dropped_processed) = match sink {
        Some(sink) => {
            let (result, status) = sink.finish().await;
            match result {
                Ok(h) => (Some(h), None, status.last_error, status.dropped_processed),
                Err(e) => (None, Some(e.to_string()), status.last_error, status.dropped_processed),
            }
        }
        None => (None, Some("log could not be opened".into()), None, 0),
    };
    if let Some(v) = view {
        v.stop();
    }
    Ok(RunReport { counters, log, log_error, log_last_error, dropped_processed, time })
}
