//! Soundings as columns: one numpy array per attribute, moved out of the
//! Rust vectors without a copy. `process` and the log reader's swaths both
//! give these columns, so a script handles either the same way.

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use seafuse_core::sounding::Swath;

/// Every per-sounding attribute, in the order of the structured array.
#[derive(Default)]
struct Columns {
    ping: Vec<u32>,
    beam: Vec<u16>,
    time_utc_ns: Vec<i64>,
    easting: Vec<f64>,
    northing: Vec<f64>,
    depth: Vec<f64>,
    angle: Vec<f32>,
    range: Vec<f32>,
    across: Vec<f32>,
    along: Vec<f32>,
    below_sonar: Vec<f32>,
    quality: Vec<u32>,
    uncertainty: Vec<f32>,
    flags: Vec<u16>,
}

impl Columns {
    fn of(swaths: &[Swath], accepted_only: bool) -> Self {
        let mut c = Columns::default();
        for w in swaths {
            for s in &w.soundings {
                if accepted_only && !s.flags.accepted() {
                    continue;
                }
                c.ping.push(s.ping);
                c.beam.push(s.beam);
                c.time_utc_ns.push(w.time_utc_ns);
                c.easting.push(s.easting);
                c.northing.push(s.northing);
                c.depth.push(s.depth);
                c.angle.push(s.angle);
                c.range.push(s.range);
                c.across.push(s.across);
                c.along.push(s.along);
                c.below_sonar.push(s.below_sonar);
                c.quality.push(s.quality);
                c.uncertainty.push(s.uncertainty);
                c.flags.push(s.flags.0);
            }
        }
        c
    }
}

/// The soundings of `swaths` as a dict of numpy arrays (name → array).
pub fn soundings_dict<'py>(
    py: Python<'py>,
    swaths: &[Swath],
    accepted_only: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let c = py.detach(|| Columns::of(swaths, accepted_only));
    let d = PyDict::new(py);
    d.set_item("ping", c.ping.into_pyarray(py))?;
    d.set_item("beam", c.beam.into_pyarray(py))?;
    d.set_item("time_utc_ns", c.time_utc_ns.into_pyarray(py))?;
    d.set_item("easting", c.easting.into_pyarray(py))?;
    d.set_item("northing", c.northing.into_pyarray(py))?;
    d.set_item("depth", c.depth.into_pyarray(py))?;
    d.set_item("angle", c.angle.into_pyarray(py))?;
    d.set_item("range", c.range.into_pyarray(py))?;
    d.set_item("across", c.across.into_pyarray(py))?;
    d.set_item("along", c.along.into_pyarray(py))?;
    d.set_item("below_sonar", c.below_sonar.into_pyarray(py))?;
    d.set_item("quality", c.quality.into_pyarray(py))?;
    d.set_item("uncertainty", c.uncertainty.into_pyarray(py))?;
    d.set_item("flags", c.flags.into_pyarray(py))?;
    Ok(d)
}
