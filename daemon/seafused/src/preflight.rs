//! What `--check-config` proves beyond the file's syntax: that the service
//! started with it would find its model and could write its log, so a bad
//! deployment fails before the dive (`ExecStartPre=`) rather than during it.

use seafuse_config::Config;
use std::path::Path;

/// The first problem found, naming the configuration key.
pub fn check(config: &Config) -> Result<(), String> {
    if let Some(model) = &config.registration.model {
        check_model(model).map_err(|e| format!("registration.model: {e}"))?;
    }
    check_log_dir(&config.log.dir).map_err(|e| format!("log.dir: {e}"))
}

/// The model's header and point count only: loading a large model takes
/// the worker seconds, a header a millisecond.
fn check_model(model: &Path) -> Result<(), String> {
    match seafuse_core::cloud::cloud_point_count(model) {
        Ok(0) => Err(format!("{} holds no points", model.display())),
        Ok(_) => Ok(()),
        Err(e) => Err(with_cause(&e)),
    }
}

/// The directory must exist (the unit's `StateDirectory=` or the installer
/// makes it) and take a new file: the same probe the log writer makes at
/// start, run as the service user inside the unit's sandbox.
fn check_log_dir(dir: &Path) -> Result<(), String> {
    if !dir.is_dir() {
        return Err(format!("{} is not a directory", dir.display()));
    }
    seafuse_log::probe_writable(dir)
        .map_err(|e| format!("cannot create a file in {}: {e}", dir.display()))
}

/// An error and its sources on one line (`cannot read x: No such file`).
fn with_cause(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(&format!(": {s}"));
        source = s.source();
    }
    text
}
