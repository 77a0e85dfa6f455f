//! `seafuse._seafuse`, the native half of the `seafuse` Python package
//! (`python/`): thin wrappers over the same library functions the `seafuse`
//! command calls, so a script and the command line give the same figures.
//! Each call copies its input out of Python, releases the GIL for the work
//! and hands numpy arrays back without copying them again.

mod clouds;
mod columns;
mod errors;
mod export;
mod grid;
mod log;
mod process;
mod register;

use pyo3::prelude::*;

#[pymodule]
fn _seafuse(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(register::register, m)?)?;
    m.add_class::<register::RegistrationResult>()?;
    m.add_function(wrap_pyfunction!(process::process, m)?)?;
    m.add_function(wrap_pyfunction!(grid::grid, m)?)?;
    m.add_function(wrap_pyfunction!(export::export, m)?)?;
    m.add_class::<log::Messages>()?;
    Ok(())
}
