//! Log lines as `foxglove.Log`.

use super::error::DecodeError;
use super::exact::Time;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Foxglove log levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum LogLevel {
    Debug = 1,
    Info = 2,
    Warning = 3,
    Error = 4,
    Fatal = 5,
}

impl LogLevel {
    fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            1 => Self::Debug,
            2 => Self::Info,
            3 => Self::Warning,
            4 => Self::Error,
            5 => Self::Fatal,
            _ => return None,
        })
    }
}

/// One line on `/log`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogLine {
    pub time_utc_ns: i64,
    pub level: LogLevel,
    /// Which part of the service said it (e.g. `pipeline`, `sonar`).
    pub name: String,
    pub message: String,
}

#[derive(Serialize)]
struct LogOut<'a> {
    timestamp: Time,
    level: u8,
    message: &'a str,
    name: &'a str,
    file: &'a str,
    line: u32,
    time_utc_ns: i64,
}

#[derive(Deserialize)]
struct LogIn {
    level: u8,
    message: String,
    name: String,
    time_utc_ns: i64,
}

pub(crate) fn encode_log(
    time_utc_ns: i64,
    level: LogLevel,
    name: &str,
    message: &str,
    out: &mut Vec<u8>,
) -> Result<(), serde_json::Error> {
    let msg = LogOut {
        timestamp: Time::from_ns(time_utc_ns),
        level: level as u8,
        message,
        name,
        file: "",
        line: 0,
        time_utc_ns,
    };
    out.clear();
    serde_json::to_writer(&mut *out, &msg)
}

/// Reads a `/log` message (`foxglove.Log` JSON).
pub fn decode_log(data: &[u8]) -> Result<LogLine, DecodeError> {
    let m: LogIn = serde_json::from_slice(data)?;
    let level = LogLevel::from_code(m.level).ok_or(DecodeError::LogLevel(m.level))?;
    Ok(LogLine { time_utc_ns: m.time_utc_ns, level, name: m.name, message: m.message })
}

impl fmt::Display for LogLevel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Debug => "debug",
            Self::Info => "info",
            Self::Warning => "warning",
            Self::Error => "error",
            Self::Fatal => "fatal",
        })
    }
}
