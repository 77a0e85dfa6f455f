//! `seafuse.read_log`: one topic of a seafuse MCAP log at a time, decoded by
//! the same reader `seafuse export` and `report` use, each message as
//! Python values and numpy arrays. The file is streamed, one chunk in
//! memory, so a log of any length can be walked.

use crate::{columns, errors};
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use seafuse_log::{Decoded, LogReadError, LogReader, POSE_TOPIC, REGISTRATION_TOPIC, SWATH_TOPIC};
use std::path::PathBuf;

/// The topics `read_log` decodes, by the names a script asks for.
#[derive(Debug, Clone, Copy)]
enum Topic {
    Swaths,
    Poses,
    Corrections,
    Health,
}

impl Topic {
    fn parse(name: &str) -> Option<Self> {
        match name {
            "swaths" => Some(Topic::Swaths),
            "poses" => Some(Topic::Poses),
            "corrections" => Some(Topic::Corrections),
            "health" => Some(Topic::Health),
            _ => None,
        }
    }
    /// The MCAP topics behind each name.
    fn mcap_topics(self) -> &'static [&'static str] {
        match self {
            Topic::Swaths => &[SWATH_TOPIC],
            Topic::Poses => &[POSE_TOPIC],
            Topic::Corrections => &[REGISTRATION_TOPIC],
            // The service's periodic snapshots (seafuse_service::status) and
            // the acoustic modem summary. A replay writes only the latter:
            // snapshots run on host time, which a replay must not log.
            Topic::Health => &[HEALTH_TOPIC, MODEM_TOPIC],
        }
    }
}

/// The service's topics; the service crate itself is too heavy a
/// dependency for a Python module that only reads its logs.
const HEALTH_TOPIC: &str = "/health";
const MODEM_TOPIC: &str = "/health/modem";

/// An iterator over one topic of a log: `seafuse.read_log(path).swaths()` etc.
#[pyclass(module = "seafuse")]
pub struct Messages {
    reader: LogReader,
    topic: Topic,
    path: PathBuf,
}

#[pymethods]
impl Messages {
    #[new]
    fn new(py: Python<'_>, path: PathBuf, topic: &str) -> PyResult<Self> {
        let Some(t) = Topic::parse(topic) else {
            let message =
                format!("topic: expected swaths, poses, corrections or health, got {topic:?}");
            return Err(errors::settings(py, message));
        };
        let reader = LogReader::open(&path)
            .map_err(|e| errors::input(py, e.to_string(), &path))?
            .with_topics(t.mcap_topics().iter().copied());
        Ok(Messages { reader, topic: t, path })
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        let reader = &mut self.reader;
        let next = py.detach(|| {
            reader.next().map(|m| m.and_then(|m| Ok((m.log_time, m.decode()?, m.channel))))
        });
        match next {
            None => Ok(None),
            Some(Err(e)) => Err(self.failure(py, &e)),
            Some(Ok((log_time, decoded, channel))) => {
                self.value(py, log_time, &channel.topic, decoded).map(Some)
            }
        }
    }
}

impl Messages {
    fn failure(&self, py: Python<'_>, e: &LogReadError) -> PyErr {
        // The reader names the file for damage; a message's decode error names its topic.
        let text = e.to_string();
        let shown = self.path.display().to_string();
        let message = if text.contains(&shown) { text } else { format!("{shown}: {text}") };
        errors::input(py, message, &self.path)
    }

    fn value(
        &self,
        py: Python<'_>,
        log_time: u64,
        topic: &str,
        decoded: Decoded,
    ) -> PyResult<Py<PyAny>> {
        let d = PyDict::new(py);
        d.set_item("log_time_ns", log_time)?;
        match (self.topic, decoded) {
            (Topic::Swaths, Decoded::Swath(s)) => {
                d.set_item("ping", s.ping)?;
                d.set_item("time_utc_ns", s.time_utc_ns)?;
                d.set_item("utm_zone", s.utm_zone)?;
                let p = s.pose;
                let pose = [p.easting, p.northing, p.depth, p.roll, p.pitch, p.heading];
                d.set_item("pose", pose.to_vec())?;
                let swaths = std::slice::from_ref(&s);
                d.set_item("soundings", columns::soundings_dict(py, swaths, false)?)?;
            }
            (Topic::Poses, Decoded::Pose(r)) => {
                d.set_item("time_utc_ns", r.time_utc_ns)?;
                d.set_item("utm_zone", r.utm_zone)?;
                let p = r.pose;
                d.set_item("easting", p.easting)?;
                d.set_item("northing", p.northing)?;
                d.set_item("depth", p.depth)?;
                d.set_item("altitude", p.altitude)?;
                d.set_item("roll", p.roll)?;
                d.set_item("pitch", p.pitch)?;
                d.set_item("heading", p.heading)?;
            }
            (Topic::Corrections, Decoded::Json(v)) => {
                let update = seafuse_core::onboard::update::Update::from_json(&v).map_err(|e| {
                    errors::input(
                        py,
                        format!("{}: correction: {e}", self.path.display()),
                        &self.path,
                    )
                })?;
                d.set_item("time_utc_ns", update.time_utc_ns)?;
                d.set_item("state", update.state.name())?;
                d.set_item("accepted", update.accepted)?;
                d.set_item("reason", update.reason)?;
                let rows: Vec<Vec<f64>> = update.transform.iter().map(|r| r.to_vec()).collect();
                d.set_item("transform", PyArray2::from_vec2(py, &rows)?)?;
                d.set_item("fitness", update.fitness)?;
                d.set_item("inlier_rmse", update.inlier_rmse)?;
                d.set_item("correspondences", update.correspondences)?;
            }
            (Topic::Health, Decoded::Json(v)) => {
                d.set_item("topic", topic)?;
                let json = py.import("json")?;
                d.set_item("snapshot", json.call_method1("loads", (v.to_string(),))?)?;
            }
            (_, _) => {
                let message =
                    format!("{}: a {topic} message of an unexpected schema", self.path.display());
                return Err(errors::input(py, message, &self.path));
            }
        }
        Ok(d.into_any().unbind())
    }
}
