//! The health task: assembles a [`HealthSnapshot`] from the core task's
//! status, the sources' counters and the log thread's figures, publishes it
//! for the socket, logs it on `/health`, and pings systemd's watchdog only
//! while the core task's heartbeat moves, so a core blocked by a stalled
//! disk stops the pings.

use crate::core::CoreStatus;
use crate::notify::{Notifier, WatchdogGate};
use crate::sink::{Entry, LogHandle, SinkStatus};
use crate::sources::SourceHandle;
use seafuse_core::health::{
    HealthShared, HealthSnapshot, LogHealth as LogHealthView, LogStatus, PipelineHealth,
    Ros2LogHealth, SensorHealth,
};
use seafuse_drivers::{RxTime, rx::monotonic_ns};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// Topic of the periodic health snapshots (`health.snapshot_period_s`).
pub const HEALTH_TOPIC: &str = "/health";

pub(crate) struct HealthInputs {
    pub(crate) core: watch::Receiver<CoreStatus>,
    pub(crate) sources: Vec<SourceHandle>,
    pub(crate) out: watch::Sender<HealthSnapshot>,
    pub(crate) notifier: Option<Notifier>,
    pub(crate) watchdog_period: Option<Duration>,
    pub(crate) log: Option<LogHandle>,
    pub(crate) log_status: Option<Arc<Mutex<SinkStatus>>>,
    pub(crate) shared: HealthShared,
    pub(crate) snapshot_period: Duration,
    /// Whether snapshots go on `/health`. Not in a replay: a snapshot is
    /// the replaying host's view (uptime, rates, latencies, queue depth),
    /// taken on its wall clock at moments that differ from run to run, so
    /// it would make two replays of one recording differ; the live run's
    /// own `/health` stays in the recording for whoever wants it.
    pub(crate) log_snapshots: bool,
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
        seafuse_log::LogState::Failed { reason, .. } => (LogStatus::Failed, Some(reason.clone())),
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
        ros2: h.converted.as_ref().map_or_else(Default::default, |c| Ros2LogHealth {
            on: true,
            file: c.file.as_ref().map(|p| p.display().to_string()),
            files: c.files,
            bytes: c.total_bytes,
            messages: c.messages,
            skipped: c.skipped,
            dropped: c.dropped,
            last_error: c.last_error.clone(),
        }),
    }
}

pub(crate) async fn health_task(h: HealthInputs) {
    let HealthInputs {
        mut core,
        sources,
        out,
        notifier,
        watchdog_period,
        log,
        log_status,
        shared,
        snapshot_period,
        log_snapshots,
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
                dropped_chunks: snap.dropped_chunks,
                rejected_datagrams: snap.rejected_datagrams,
            });
        }
        let log_health = log_view(log_status.as_ref(), log.as_ref());
        let mut snapshot = HealthSnapshot {
            time_utc_ns: RxTime::now().utc_ns,
            uptime_s: started.elapsed().as_secs_f64(),
            sensors,
            time: status.time.clone(),
            pipeline: PipelineHealth {
                pings: status.counters.pings,
                soundings: status.counters.soundings,
                no_nav_pings: status.counters.no_nav,
                dropped_processed: log_health.dropped_processed,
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
        if let Some(log) = log.as_ref().filter(|_| log_snapshots)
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
