//! The `seafuse` subcommands, one module each. Every module exposes an
//! `Args` (clap) and `run(args) -> anyhow::Result<ExitCode>`; the binary in
//! `src/bin/seafuse.rs` only dispatches.

pub mod convert;
pub mod decode;
pub mod demo;
pub mod demo_onboard;
pub mod export;
pub mod figures;
pub mod health;
pub mod process;
pub mod recover;
pub mod register;
pub mod report;
pub mod survey;
