//! `seafuse.export`: the fused cloud `seafuse export` writes (LAS, LAZ, PLY,
//! XYZ), by the command's own pass (`seafuse_cli::export::export`), so the
//! files are the command's byte for byte. The keywords become the
//! command's flags and clap reads them, so the defaults and the checks of
//! each value are the command's too.

use crate::errors;
use clap::Parser;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// `seafuse export`'s arguments, as the binary parses them.
#[derive(Parser)]
#[command(name = "export")]
struct Command {
    #[command(flatten)]
    args: seafuse_cli::export::Args,
}

/// The native half of `seafuse.export`: `argv` are the command's arguments
/// after `export`; returns its `--json` summary.
#[pyfunction]
pub fn export<'py>(py: Python<'py>, argv: Vec<String>) -> PyResult<Bound<'py, PyDict>> {
    // `--json` keeps the progress bar off the terminal a script shares;
    // nothing is printed either way, the summary is returned.
    // First, as the wrapper ends `argv` with `--` and the logs.
    let words = ["export".to_string(), "--json".to_string()].into_iter().chain(argv);
    let command = Command::try_parse_from(words)
        .map_err(|e| errors::settings(py, format!("export: {}", e.render().to_string().trim())))?;
    let args = command.args;
    let summary = py.detach(|| seafuse_cli::export::export(&args));
    let summary = summary.map_err(|e| errors::from_cli(py, &e))?;
    let json = py.import("json")?;
    Ok(json.call_method1("loads", (summary.to_string(),))?.cast_into::<PyDict>()?)
}
