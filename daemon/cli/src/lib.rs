//! The `seafuse` subcommands, one module each. Every module exposes an
//! `Args` (clap) and `run(args) -> anyhow::Result<ExitCode>`; the binary in
//! `src/bin/seafuse.rs` only dispatches. Without the `commands` feature
//! only the product passes remain (`export`, `grid` and what they share),
//! for the Python package.

#[cfg(feature = "commands")]
pub mod colour;
#[cfg(feature = "commands")]
pub mod convert;
#[cfg(feature = "commands")]
pub mod decode;
#[cfg(feature = "commands")]
pub mod demo;
#[cfg(feature = "commands")]
pub mod demo_onboard;
pub mod export;
#[cfg(feature = "commands")]
pub mod figures;
pub mod grid;
#[cfg(feature = "commands")]
pub mod health;
pub mod outcome;
pub mod pass;
#[cfg(feature = "commands")]
pub mod process;
pub mod progress;
#[cfg(feature = "commands")]
pub mod recover;
#[cfg(feature = "commands")]
pub mod register;
#[cfg(feature = "commands")]
pub mod report;
#[cfg(feature = "commands")]
pub mod report_colour;
#[cfg(feature = "commands")]
pub mod report_grid;
#[cfg(feature = "commands")]
pub mod report_tally;
#[cfg(feature = "commands")]
pub mod spill;
pub mod survey;
pub mod totals;
