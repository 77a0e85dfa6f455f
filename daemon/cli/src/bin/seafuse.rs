//! `seafuse`: the operator's and surveyor's command line.

use clap::{Parser, Subcommand};
use seafuse_cli::{convert, decode, demo, export, health, process, recover, register, report};
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "seafuse",
    version,
    about = "seafuse: multibeam + photogrammetry fusion for survey AUVs"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate a short survey over the bundled wreck and run it through the pipeline.
    Demo(demo::Args),
    /// Look inside a sensor file: counts, skipped bytes, errors with offsets.
    Decode(decode::Args),
    /// Georeference and filter recorded sonar + navigation files into soundings.
    Process(process::Args),
    /// Register soundings against a photogrammetry model.
    Register(Box<register::Args>),
    /// Ask a running seafused how it is.
    Health(health::Args),
    /// Write the fused cloud from a log.
    Export(export::Args),
    /// Write an HTML report from a log.
    Report(report::Args),
    /// Rewrite a cut-off MCAP log into a finished one.
    Recover(recover::Args),
    /// Convert a log for other tools (`--ros2`: a rosbag2 MCAP).
    Convert(convert::Args),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        // Colour for a person at a terminal, never in a file or a pipe.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(a) => demo::run(a),
        Command::Decode(a) => decode::run(a),
        Command::Process(a) => process::run(a),
        Command::Register(a) => register::run(*a),
        Command::Health(a) => health::run(a),
        Command::Export(a) => export::run(a),
        Command::Report(a) => report::run(a),
        Command::Recover(a) => recover::run(a),
        Command::Convert(a) => convert::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("seafuse: {e:#}");
            ExitCode::FAILURE
        }
    }
}
