//! The health state the operator sees, and the answer to each request.
//!
//! The service assembles a [`HealthSnapshot`] from the pipeline's figures;
//! its socket server (`seafuse_service::health`) answers each request line
//! with [`answer`] on the latest snapshot. Requests and answers are
//! line-delimited JSON: one object per line each way, every answer carrying
//! `"ok": true|false`.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

/// Overall state the operator sees first.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Overall {
    /// Everything configured is running and fresh.
    #[default]
    Ok,
    /// Running, but something needs attention (a stale sensor, no PPS, registration lost).
    Degraded,
    /// Not doing its job (no sonar data, log failed).
    Failed,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SensorHealth {
    pub name: String,
    /// `sonar`, `nmea`, `pd0`, `pd6`, `pps`, `can`, `replay`.
    pub kind: String,
    pub connected: bool,
    /// Messages per second over the last few seconds.
    pub message_rate_hz: f64,
    /// Seconds since the last message; `None` if nothing has arrived yet.
    pub last_message_age_s: Option<f64>,
    pub messages: u64,
    pub bytes: u64,
    pub decode_errors: u64,
    pub skipped_bytes: u64,
    pub bad_checksum: u64,
    pub reconnects: u64,
    /// Chunks the source abandoned: at shutdown, or datagrams over its
    /// queue's bound (UDP cannot be slowed down).
    #[serde(default)]
    pub dropped_chunks: u64,
    /// UDP datagrams from senders not in the sensor's `allow` list.
    #[serde(default)]
    pub rejected_datagrams: u64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ClockHealth {
    pub sensor: String,
    /// `unlocked`, `locking`, `locked`, `holdover`, `no_pps`.
    pub state: String,
    /// UTC minus the clock's reading, seconds (host: minus host realtime).
    pub offset_s: f64,
    pub drift_ppm: f64,
    pub uncertainty_s: f64,
    /// How its latest sample was put on UTC: `pps`, `pps_locking`,
    /// `pps_holdover`, `host_latency` (no PPS: lower quality), `sensor_time`.
    #[serde(default)]
    pub quality: String,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TimeHealth {
    /// PPS source state: `absent`, `ok`, `lost`.
    pub pps_state: String,
    pub pps_edges: u64,
    pub clocks: Vec<ClockHealth>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FilterHealth {
    pub filter: String,
    pub seen: u64,
    pub flagged: u64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PipelineHealth {
    pub pings: u64,
    pub soundings: u64,
    pub no_nav_pings: u64,
    /// Processed values dropped because a consumer fell behind (raw data is never dropped).
    pub dropped_processed: u64,
    /// Median and 99th percentile ping latency (receive to filtered), milliseconds.
    pub latency_p50_ms: f64,
    pub latency_p99_ms: f64,
    /// The core task's progress counter (what the watchdog follows).
    #[serde(default)]
    pub heartbeat: u64,
}

/// Where the on-board registration stands, as the `registration` answer
/// says it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RegistrationState {
    /// Nothing reported yet (the snapshot before the first): an empty
    /// string, as the answer has always had it.
    #[default]
    #[serde(rename = "")]
    Unknown,
    /// No model configured, or the tracker switched off.
    Disabled,
    /// The worker is preparing the model.
    Starting,
    Searching,
    Tracking,
    Lost,
    /// The worker stopped (the model could not be read or prepared).
    Failed,
}

impl RegistrationState {
    pub fn name(self) -> &'static str {
        match self {
            RegistrationState::Unknown => "",
            RegistrationState::Disabled => "disabled",
            RegistrationState::Starting => "starting",
            RegistrationState::Searching => "searching",
            RegistrationState::Tracking => "tracking",
            RegistrationState::Lost => "lost",
            RegistrationState::Failed => "failed",
        }
    }
}

impl std::fmt::Display for RegistrationState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RegistrationHealth {
    pub state: RegistrationState,
    pub accepted_updates: u64,
    pub rejected_updates: u64,
    /// Last accepted correction: translation (m) east, north, down and yaw (deg).
    pub last_correction: Option<[f64; 4]>,
    pub fitness: Option<f64>,
    pub inlier_rmse: Option<f64>,
    pub correspondences: Option<u64>,
    pub degenerate: Vec<String>,
    /// Last accepted correction, row-major 4×4 (raw → corrected UTM).
    #[serde(default)]
    pub last_transform: Option<[f64; 16]>,
    /// Data time since the last accepted correction, seconds.
    #[serde(default)]
    pub last_correction_age_s: Option<f64>,
    /// Why the last update was rejected or not attempted.
    #[serde(default)]
    pub last_reason: Option<String>,
    /// Swaths the tracker never saw (its queue was full).
    #[serde(default)]
    pub dropped_swaths: u64,
    /// Soundings in the tracker's map.
    #[serde(default)]
    pub map_soundings: u64,
    /// The pose graph of on-board SLAM (`[slam]`); null when it is off.
    #[serde(default)]
    pub graph: Option<crate::slam::GraphHealth>,
}

/// Where the log stands, as the `log` answer says it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LogStatus {
    /// Nothing reported yet (the snapshot before the first): an empty
    /// string, as the answer has always had it.
    #[default]
    #[serde(rename = "")]
    Unknown,
    Ok,
    /// Stopped (a full disk, or the log could not be opened).
    Failed,
    /// Stuck in a write (a disk not responding).
    Stalled,
}

impl LogStatus {
    pub fn name(self) -> &'static str {
        match self {
            LogStatus::Unknown => "",
            LogStatus::Ok => "ok",
            LogStatus::Failed => "failed",
            LogStatus::Stalled => "stalled",
        }
    }
}

impl std::fmt::Display for LogStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LogHealth {
    pub state: LogStatus,
    pub file: Option<String>,
    pub bytes: u64,
    pub chunks: u64,
    pub messages: u64,
    pub disk_free_bytes: Option<u64>,
    /// Why logging is stopped, while it is.
    pub error: Option<String>,
    /// The latest write error of this run, kept after logging resumed.
    #[serde(default)]
    pub last_error: Option<String>,
    /// Times logging stopped (full disk) in this run.
    #[serde(default)]
    pub failures: u64,
    /// Messages lost while logging was stopped.
    #[serde(default)]
    pub lost_messages: u64,
    /// Processed messages dropped because the log thread was behind.
    #[serde(default)]
    pub dropped_processed: u64,
    /// Data waiting for the log thread, KiB.
    #[serde(default)]
    pub queued_kib: u64,
    /// Files started in this run.
    #[serde(default)]
    pub files: u32,
    /// The ROS 2 file beside each log file (`log.ros2`).
    #[serde(default)]
    pub ros2: Ros2LogHealth,
}

/// The `log.ros2` side: files written beside the log, on their own thread.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Ros2LogHealth {
    /// `log.ros2` is set.
    pub on: bool,
    /// The ROS 2 file being written, if any.
    pub file: Option<String>,
    /// ROS 2 files started in this run.
    pub files: u32,
    /// Bytes written over all ROS 2 files of this run.
    pub bytes: u64,
    /// Messages written into ROS 2 files.
    pub messages: u64,
    /// Messages left out: they did not convert, or their file was closed.
    pub skipped: u64,
    /// Messages left out because the ROS 2 thread was behind (live only).
    pub dropped: u64,
    /// The latest thing that went wrong on the ROS 2 side.
    pub last_error: Option<String>,
}

/// Everything the operator can ask about, as of `time_utc_ns`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct HealthSnapshot {
    pub time_utc_ns: i64,
    pub uptime_s: f64,
    pub sensors: Vec<SensorHealth>,
    pub time: TimeHealth,
    pub pipeline: PipelineHealth,
    pub filters: Vec<FilterHealth>,
    pub registration: RegistrationHealth,
    pub log: LogHealth,
    /// Answers added by workers (see [`HealthShared`]): each key is also a
    /// request kind, `{"request": "<key>"}`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub extra: BTreeMap<String, serde_json::Value>,
    /// Coverage of the model's footprint (see [`crate::coverage`]).
    #[serde(default)]
    pub coverage: crate::coverage::CoverageView,
}

/// What workers outside the core (registration, coverage) contribute to
/// health; the health task copies it into every snapshot. Cheap to clone.
#[derive(Debug, Clone, Default)]
pub struct HealthShared {
    inner: Arc<Mutex<SharedFields>>,
}

#[derive(Debug, Default)]
struct SharedFields {
    registration: Option<RegistrationHealth>,
    extra: BTreeMap<String, serde_json::Value>,
}

impl HealthShared {
    /// The registration worker's state, answered by `registration`.
    pub fn set_registration(&self, r: RegistrationHealth) {
        self.with(|f| f.registration = Some(r));
    }

    /// An answer of its own: `{"request": key}` returns `{key: value}`.
    pub fn set(&self, key: &str, value: serde_json::Value) {
        self.with(|f| {
            f.extra.insert(key.to_string(), value);
        });
    }

    /// Copies the contributions into `snapshot`.
    pub fn apply(&self, snapshot: &mut HealthSnapshot) {
        self.with(|f| {
            if let Some(r) = &f.registration {
                snapshot.registration = r.clone();
            }
            for (k, v) in &f.extra {
                snapshot.extra.insert(k.clone(), v.clone());
            }
        });
    }

    fn with(&self, f: impl FnOnce(&mut SharedFields)) {
        match self.inner.lock() {
            Ok(mut g) => f(&mut g),
            Err(e) => f(&mut e.into_inner()),
        }
    }
}

/// Sensors silent for longer than this are stale.
pub const STALE_AFTER_S: f64 = 2.0;

impl HealthSnapshot {
    /// The overall state and every reason for it.
    pub fn assess(&self) -> (Overall, Vec<String>) {
        let mut overall = Overall::Ok;
        let mut reasons = Vec::new();
        let mut worsen = |to: Overall, why: String, reasons: &mut Vec<String>| {
            if to == Overall::Failed || overall == Overall::Ok {
                overall = to;
            }
            reasons.push(why);
        };
        if matches!(self.log.state, LogStatus::Failed | LogStatus::Stalled) {
            let why = format!(
                "log {}: {}",
                self.log.state,
                self.log.error.as_deref().unwrap_or("unknown")
            );
            worsen(Overall::Failed, why, &mut reasons);
        }
        for s in &self.sensors {
            match s.last_message_age_s {
                None => worsen(Overall::Degraded, format!("{}: no data yet", s.name), &mut reasons),
                Some(age) if age > STALE_AFTER_S => {
                    let level = if s.kind == "sonar" { Overall::Failed } else { Overall::Degraded };
                    worsen(level, format!("{}: stale for {age:.1} s", s.name), &mut reasons);
                }
                Some(_) => {}
            }
            if !s.connected {
                worsen(Overall::Degraded, format!("{}: disconnected", s.name), &mut reasons);
            }
        }
        if self.time.pps_state == "lost" {
            worsen(Overall::Degraded, "pps: lost, clocks in holdover".into(), &mut reasons);
        }
        if self.registration.state == RegistrationState::Lost {
            worsen(Overall::Degraded, "registration: lost".into(), &mut reasons);
        }
        (overall, reasons)
    }
}

/// A request as the operator sends it.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Request {
    request: String,
}

/// The answer to one request line, as a JSON value (without the newline).
pub fn answer(line: &[u8], snapshot: &HealthSnapshot) -> serde_json::Value {
    use serde_json::json;
    let request: Request = match serde_json::from_slice(line) {
        Ok(r) => r,
        Err(e) => return json!({"ok": false, "error": format!("malformed request: {e}")}),
    };
    let body = match request.request.as_str() {
        "status" => {
            let (overall, reasons) = snapshot.assess();
            json!({"state": overall, "reasons": reasons, "uptime_s": snapshot.uptime_s,
                   "time_utc_ns": snapshot.time_utc_ns, "pipeline": snapshot.pipeline,
                   "coverage": {"state": snapshot.coverage.state,
                                "covered_fraction": snapshot.coverage.covered_fraction,
                                "largest_gap_area_m2": snapshot.coverage.largest_gap_area_m2,
                                "largest_gap_centre": snapshot.coverage.largest_gap_centre}})
        }
        "sensors" => json!({"sensors": snapshot.sensors}),
        "time" => json!({"time": snapshot.time}),
        "filters" => json!({"filters": snapshot.filters}),
        "registration" => json!({"registration": snapshot.registration}),
        "log" => json!({"log": snapshot.log}),
        "coverage" => json!({"coverage": snapshot.coverage}),
        other => match snapshot.extra.get(other) {
            Some(v) => json!({other: v}),
            None => {
                let mut known =
                    vec!["status", "sensors", "time", "filters", "registration", "log", "coverage"];
                known.extend(snapshot.extra.keys().map(String::as_str));
                return json!({"ok": false, "error": format!(
                    "unknown request {other:?}; known: {}", known.join(", "))});
            }
        },
    };
    let mut body = body;
    if let Some(map) = body.as_object_mut() {
        map.insert("ok".into(), json!(true));
        map.insert("request".into(), json!(request.request));
    }
    body
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stale_sonar() -> HealthSnapshot {
        HealthSnapshot {
            sensors: vec![SensorHealth {
                name: "sonar".into(),
                kind: "sonar".into(),
                connected: true,
                last_message_age_s: Some(10.0),
                ..Default::default()
            }],
            ..Default::default()
        }
    }

    #[test]
    fn every_request_kind_answers_ok() {
        let s = HealthSnapshot::default();
        for r in ["status", "sensors", "time", "filters", "registration", "log", "coverage"] {
            let a = answer(format!("{{\"request\":\"{r}\"}}").as_bytes(), &s);
            assert_eq!(a["ok"], true, "{r}: {a}");
            assert_eq!(a["request"], r);
        }
    }

    #[test]
    fn malformed_and_unknown_requests_get_errors() {
        let s = HealthSnapshot::default();
        for bad in
            [&b"{"[..], b"[]", b"{\"request\":\"reboot\"}", b"{\"request\":\"status\",\"x\":1}"]
        {
            let a = answer(bad, &s);
            assert_eq!(a["ok"], false, "{a}");
            assert!(a["error"].as_str().is_some_and(|e| !e.is_empty()));
        }
    }

    #[test]
    fn workers_add_request_kinds_and_registration() {
        let shared = HealthShared::default();
        shared.set("acoustic_link", serde_json::json!({"percent": 42.0}));
        shared.set_registration(RegistrationHealth {
            state: RegistrationState::Lost,
            ..Default::default()
        });
        let mut s = HealthSnapshot::default();
        shared.apply(&mut s);
        let a = answer(b"{\"request\":\"acoustic_link\"}", &s);
        assert_eq!(a["ok"], true, "{a}");
        assert_eq!(a["acoustic_link"]["percent"], 42.0);
        let a = answer(b"{\"request\":\"registration\"}", &s);
        assert_eq!(a["registration"]["state"], "lost");
        let (overall, reasons) = s.assess();
        assert_eq!(overall, Overall::Degraded, "{reasons:?}");
        let a = answer(b"{\"request\":\"nothing\"}", &s);
        assert!(a["error"].as_str().unwrap().contains("acoustic_link"), "{a}");
    }

    #[test]
    fn a_stopped_or_stalled_log_fails_the_service() {
        for state in [LogStatus::Failed, LogStatus::Stalled] {
            let s = HealthSnapshot {
                log: LogHealth { state, error: Some("disk".into()), ..Default::default() },
                ..Default::default()
            };
            let (overall, reasons) = s.assess();
            assert_eq!(overall, Overall::Failed);
            assert_eq!(reasons, vec![format!("log {state}: disk")]);
        }
    }

    #[test]
    fn registration_and_log_states_answer_as_the_same_text() {
        use RegistrationState as R;
        let registration = [
            (R::Unknown, ""),
            (R::Disabled, "disabled"),
            (R::Starting, "starting"),
            (R::Searching, "searching"),
            (R::Tracking, "tracking"),
            (R::Lost, "lost"),
            (R::Failed, "failed"),
        ];
        for (state, text) in registration {
            assert_eq!(serde_json::to_value(state).unwrap(), text);
            assert_eq!(serde_json::from_value::<R>(text.into()).unwrap(), state);
            assert_eq!(state.to_string(), text);
        }
        let log = [
            (LogStatus::Unknown, ""),
            (LogStatus::Ok, "ok"),
            (LogStatus::Failed, "failed"),
            (LogStatus::Stalled, "stalled"),
        ];
        for (state, text) in log {
            assert_eq!(serde_json::to_value(state).unwrap(), text);
            assert_eq!(serde_json::from_value::<LogStatus>(text.into()).unwrap(), state);
            assert_eq!(state.to_string(), text);
        }
        let before_the_first =
            answer(b"{\"request\":\"registration\"}", &HealthSnapshot::default());
        assert_eq!(before_the_first["registration"]["state"], "");
    }

    #[test]
    fn a_stale_sonar_fails_the_service() {
        let (overall, reasons) = stale_sonar().assess();
        assert_eq!(overall, Overall::Failed);
        assert!(reasons.iter().any(|r| r.contains("sonar") && r.contains("stale")), "{reasons:?}");
    }
}
