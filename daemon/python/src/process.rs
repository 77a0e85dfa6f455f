//! `seafuse.process`: recorded sonar and navigation files through the
//! pipeline `seafuse process` runs (`process_recorded`), the soundings out
//! as numpy columns.

use crate::{columns, errors};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use seafuse_config::Config;
use seafuse_core::pipeline::{NavFile, ProcessorError, process_recorded};
use std::path::{Path, PathBuf};

enum Failure {
    Read(PathBuf, std::io::Error),
    Processor(ProcessorError),
}

fn read(path: &Path) -> Result<Vec<u8>, Failure> {
    std::fs::read(path).map_err(|e| Failure::Read(path.to_path_buf(), e))
}

/// The native half of `seafuse.process`: returns (columns, summary).
#[pyfunction]
#[pyo3(signature = (sonar, nav=Vec::new(), config=None, accepted_only=false))]
pub fn process<'py>(
    py: Python<'py>,
    sonar: PathBuf,
    nav: Vec<PathBuf>,
    config: Option<PathBuf>,
    accepted_only: bool,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let config = match &config {
        Some(p) => Config::load(p).map_err(|e| errors::input(py, e.to_string(), p))?,
        None => Config::default(),
    };
    let run = py.detach(|| {
        // Navigation files are read first and named first, as the CLI does.
        let contents = nav.iter().map(|p| read(p)).collect::<Result<Vec<_>, _>>()?;
        let files: Vec<NavFile> =
            nav.iter().zip(&contents).map(|(path, bytes)| NavFile::at(path, bytes)).collect();
        let sonar_bytes = read(&sonar)?;
        process_recorded(&config, &sonar_bytes, &files).map_err(Failure::Processor)
    });
    let (swaths, counters) = match run {
        Ok(r) => r,
        Err(Failure::Read(path, e)) => {
            return Err(errors::input(py, format!("cannot read {}: {e}", path.display()), &path));
        }
        Err(Failure::Processor(e)) => {
            return Err(errors::settings(py, format!("cannot set up the pipeline: {e}")));
        }
    };
    let soundings = columns::soundings_dict(py, &swaths, accepted_only)?;
    let summary = PyDict::new(py);
    summary.set_item("pings", swaths.len() as u64 + counters.no_nav)?;
    summary.set_item("swaths", swaths.len())?;
    summary.set_item("no_nav_pings", counters.no_nav)?;
    summary.set_item("nav_samples", counters.nav_samples)?;
    let zone = swaths.first().map(|s| s.utm_zone);
    summary.set_item("utm_zone", zone)?;
    Ok((soundings, summary))
}
