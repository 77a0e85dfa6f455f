//! The `seafuse` subcommands, one module each. Every module exposes an
//! `Args` (clap) and `run(args) -> anyhow::Result<ExitCode>`; the binary in
//! `src/bin/seafuse.rs` only dispatches.

pub mod colour;
pub mod convert;
pub mod decode;
pub mod demo;
pub mod demo_onboard;
pub mod export;
pub mod figures;
pub mod grid;
pub mod health;
pub mod outcome;
pub mod pass;
pub mod process;
pub mod progress;
pub mod recover;
pub mod register;
pub mod report;
pub mod report_colour;
pub mod report_grid;
pub mod report_tally;
pub mod spill;
pub mod survey;
