//! How every `seafuse` command ends: its exit code, and its error as one
//! JSON object on stdout under `--json` (or a line on stderr without).
//! The binary's dispatch is the only caller of [`finish`]; a command body
//! returns an error (or [`refuse`] for a code of its own) and never prints
//! one itself, so the rules hold for every command alike.

use serde_json::json;
use std::process::ExitCode;

/// The exit codes, as `--help` lists them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Code {
    /// The command did what was asked.
    Done = 0,
    /// It failed: a result out of bounds (`demo`), a service that is not
    /// `ok` (`health`), or an error no other code names.
    Failed = 1,
    /// The command line is wrong.
    Usage = 2,
    /// A file, log or configuration cannot be read or written, or is not
    /// what it should be; the message names it.
    BadFile = 3,
    /// Good input with nothing to give: no transform (`register`), no
    /// sounding to grid (`grid`).
    NoResult = 4,
    /// No service answers on the socket (`health`).
    Unreachable = 5,
}

impl Code {
    pub fn exit(self) -> ExitCode {
        ExitCode::from(self as u8)
    }
}

/// The list `--help` ends with.
pub const EXIT_CODES_HELP: &str = "\
Exit codes:
  0  done
  1  failed: a result out of bounds (demo), a service that is not ok (health), any other error
  2  usage: the command line is wrong
  3  bad file: a file, log or configuration cannot be read or written, or is malformed
  4  no result: good input, nothing to give (register: no transform; grid: no sounding)
  5  unreachable: no service answers on the socket (health)

Under --json every error is one JSON object on stdout: {\"ok\":false,\"error\":\"...\",\"exit_code\":N}.
Data goes to stdout, summaries and progress to stderr (progress only on a terminal, never under --json).";

/// An error that carries its own exit code.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct Refusal {
    pub code: Code,
    pub message: String,
}

/// An error ending the command with `code`.
pub fn refuse(code: Code, message: impl Into<String>) -> anyhow::Error {
    Refusal { code, message: message.into() }.into()
}

/// The code an error ends the command with: a [`Refusal`]'s own, else
/// [`Code::BadFile`] when anything in its chain is a file, log or
/// configuration error, else [`Code::Failed`].
pub fn code_of(e: &anyhow::Error) -> Code {
    for cause in e.chain() {
        if let Some(r) = cause.downcast_ref::<Refusal>() {
            return r.code;
        }
    }
    let bad_file = e.chain().any(|c| {
        c.is::<std::io::Error>()
            || c.is::<seafuse_core::cloud::CloudError>()
            || c.is::<seafuse_config::ConfigError>()
            || c.is::<seafuse_log::LogReadError>()
            || c.is::<seafuse_log::RecoverError>()
            || c.is::<seafuse_core::geotiff::GeoTiffError>()
            || c.is::<seafuse_core::colour::CameraError>()
            || c.is::<seafuse_core::colour::ImageError>()
            || c.is::<seafuse_core::colour::colourer::ColourError>()
            || c.is::<seafuse_log::Ros2Error>()
    });
    if bad_file { Code::BadFile } else { Code::Failed }
}

/// The JSON object of an error.
pub fn error_json(message: &str, code: Code) -> serde_json::Value {
    json!({"ok": false, "error": message, "exit_code": code as u8})
}

/// Ends a command: its own exit code, or its error reported by the rules.
pub fn finish(command: &str, result: anyhow::Result<ExitCode>, json: bool) -> ExitCode {
    match result {
        Ok(code) => code,
        Err(e) => {
            let code = code_of(&e);
            let message = format!("{e:#}");
            if json {
                println!("{}", error_json(&message, code));
            } else {
                eprintln!("seafuse {command}: {message}");
            }
            code.exit()
        }
    }
}

/// Whether `--json` is among the arguments: known before (or without) a
/// successful parse, so that a usage error is JSON too.
pub fn wants_json<I: IntoIterator<Item = std::ffi::OsString>>(args: I) -> bool {
    args.into_iter().any(|a| a == "--json")
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn codes_follow_the_chain() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        let e = anyhow::Error::from(io).context("cannot read x.ply");
        assert_eq!(code_of(&e), Code::BadFile);
        let e = refuse(Code::NoResult, "no transform").context("register");
        assert_eq!(code_of(&e), Code::NoResult);
        let e: anyhow::Result<()> = Err(anyhow::anyhow!("bounds")).context("demo");
        assert_eq!(code_of(&e.unwrap_err()), Code::Failed);
        let v = error_json("x", Code::Usage);
        assert_eq!(v["ok"], false);
        assert_eq!(v["exit_code"], 2);
    }
}
