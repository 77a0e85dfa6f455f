//! The library's typed errors as the exceptions of `seafuse.errors`. The
//! classes live in Python (`python/seafuse/errors.py`), where they carry
//! their documentation and `SettingsError` can also be a `ValueError`; this
//! maps each Rust error to its class, as the CLI maps it to an exit code:
//! a file that cannot be read or is malformed is an `InputError` (exit 3),
//! good input with no answer a `NoResultError` (exit 4).

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use seafuse_core::cloud::CloudError;
use seafuse_core::registration::RegistrationError;
use std::path::Path;

/// The kinds of `seafuse.errors`.
#[derive(Debug, Clone, Copy)]
pub enum Kind {
    Input,
    Settings,
    NoResult,
}

impl Kind {
    fn class(self) -> &'static str {
        match self {
            Kind::Input => "InputError",
            Kind::Settings => "SettingsError",
            Kind::NoResult => "NoResultError",
        }
    }
}

/// An exception of `kind` with `message`; an `InputError` also gets `path`.
pub fn error(py: Python<'_>, kind: Kind, message: String, path: Option<&Path>) -> PyErr {
    let made = || -> PyResult<PyErr> {
        let class = py.import("seafuse.errors")?.getattr(kind.class())?;
        let value = class.call1((message.clone(),))?;
        if let Kind::Input = kind {
            value.setattr("path", path.map(|p| p.display().to_string()))?;
        }
        Ok(PyErr::from_value(value))
    };
    // Without the package's Python half the message still reaches the user.
    made().unwrap_or_else(|e| PyRuntimeError::new_err(format!("{message} (and: {e})")))
}

pub fn input(py: Python<'_>, message: String, path: &Path) -> PyErr {
    error(py, Kind::Input, message, Some(path))
}

pub fn settings(py: Python<'_>, message: String) -> PyErr {
    error(py, Kind::Settings, message, None)
}

pub fn cloud(py: Python<'_>, e: &CloudError) -> PyErr {
    let path = match e {
        CloudError::Io { path, .. }
        | CloudError::Parse { path, .. }
        | CloudError::Las { path, .. }
        | CloudError::UnknownFormat { path } => Some(path.as_path()),
        CloudError::Shape { .. } => None,
    };
    // The I/O cause (not found, permission) is the part a user acts on.
    let message = match e {
        CloudError::Io { source, .. } => format!("{e}: {source}"),
        _ => e.to_string(),
    };
    match path {
        Some(p) => error(py, Kind::Input, message, Some(p)),
        None => error(py, Kind::Settings, message, None),
    }
}

pub fn no_result(py: Python<'_>, e: &RegistrationError) -> PyErr {
    error(py, Kind::NoResult, format!("no transform: {e}"), None)
}

/// An error of the CLI library's passes (`seafuse_cli::export`, `grid`) as
/// the class of its exit code: a bad file an `InputError` (with the file
/// its cause names), no result a `NoResultError`, anything else a
/// `SettingsError` (the arguments: no model for the points asked, logs in
/// two UTM zones).
pub fn from_cli(py: Python<'_>, e: &anyhow::Error) -> PyErr {
    use seafuse_cli::outcome::{Code, code_of};
    let message = format!("{e:#}");
    match code_of(e) {
        Code::BadFile => error(py, Kind::Input, message, failed_path(e).as_deref()),
        Code::NoResult => error(py, Kind::NoResult, message, None),
        _ => settings(py, message),
    }
}

/// The file an error is about, where its cause names one.
fn failed_path(e: &anyhow::Error) -> Option<std::path::PathBuf> {
    use seafuse_log::LogReadError;
    e.chain().find_map(|c| {
        if let Some(
            CloudError::Io { path, .. }
            | CloudError::Parse { path, .. }
            | CloudError::Las { path, .. }
            | CloudError::UnknownFormat { path },
        ) = c.downcast_ref()
        {
            return Some(path.clone());
        }
        match c.downcast_ref() {
            Some(
                LogReadError::Open { file, .. }
                | LogReadError::Io { file, .. }
                | LogReadError::Truncated { file, .. }
                | LogReadError::UnknownChannel { file, .. },
            ) => Some(file.into()),
            _ => None,
        }
    })
}
