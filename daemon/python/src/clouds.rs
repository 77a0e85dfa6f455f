//! Point clouds in from Python: an (N, 3) float64 array or the path of a
//! file the CLI reads (PLY, XYZ/TXT, LAS/LAZ).

use crate::errors;
use numpy::PyReadonlyArray2;
use pyo3::prelude::*;
use seafuse_core::cloud::{self, PointCloud};
use std::path::PathBuf;

/// A cloud as the caller gave it. The Python wrapper has already turned
/// anything array-like into a C-ordered float64 array.
#[derive(FromPyObject)]
pub enum CloudArg<'py> {
    Array(PyReadonlyArray2<'py, f64>),
    Path(PathBuf),
}

/// What the cloud will be, taken while the GIL is held: an array's points
/// copied out (the registration owns its cloud), a path kept for reading
/// without the GIL.
pub enum CloudSource {
    Points(PointCloud),
    File(PathBuf),
}

impl CloudSource {
    pub fn from_arg(py: Python<'_>, arg: CloudArg<'_>, what: &str) -> PyResult<Self> {
        match arg {
            CloudArg::Path(p) => Ok(CloudSource::File(p)),
            CloudArg::Array(a) => {
                let view = a.as_array();
                let shape = view.shape();
                if shape.get(1) != Some(&3) {
                    let message = format!("{what}: expected an (N, 3) array, got shape {shape:?}");
                    return Err(errors::settings(py, message));
                }
                let positions = view.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect();
                Ok(CloudSource::Points(PointCloud::from_positions(positions)))
            }
        }
    }

    /// Reads a file (without the GIL: the caller has released it).
    pub fn load(self) -> Result<PointCloud, cloud::CloudError> {
        match self {
            CloudSource::Points(c) => Ok(c),
            CloudSource::File(p) => cloud::read_cloud(&p),
        }
    }

    pub fn name(&self) -> String {
        match self {
            CloudSource::Points(c) => format!("array of {} points", c.len()),
            CloudSource::File(p) => p.display().to_string(),
        }
    }
}
