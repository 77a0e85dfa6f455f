//! `seafuse`: the operator's and surveyor's command line.

use clap::{Parser, Subcommand};
use seafuse_cli::outcome::{self, Code, EXIT_CODES_HELP};
use seafuse_cli::{
    colour, convert, decode, demo, export, grid, health, process, recover, register, report,
};
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "seafuse",
    version,
    about = "seafuse: multibeam + photogrammetry fusion for survey AUVs",
    after_help = EXIT_CODES_HELP
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate a short survey over the bundled wreck and run it through the pipeline.
    #[command(after_help = EXIT_CODES_HELP)]
    Demo(demo::Args),
    /// Look inside a sensor file: counts, skipped bytes, errors with offsets.
    #[command(after_help = EXIT_CODES_HELP)]
    Decode(decode::Args),
    /// Georeference and filter recorded sonar + navigation files into soundings.
    #[command(after_help = EXIT_CODES_HELP)]
    Process(process::Args),
    /// Register soundings against a photogrammetry model.
    #[command(after_help = EXIT_CODES_HELP)]
    Register(Box<register::Args>),
    /// Ask a running seafused how it is.
    #[command(after_help = EXIT_CODES_HELP)]
    Health(health::Args),
    /// Write the fused cloud from a log.
    #[command(after_help = EXIT_CODES_HELP)]
    Export(export::Args),
    /// Write an HTML report from a log.
    #[command(after_help = EXIT_CODES_HELP)]
    Report(report::Args),
    /// Rewrite a cut-off MCAP log into a finished one.
    #[command(after_help = EXIT_CODES_HELP)]
    Recover(recover::Args),
    /// Grid soundings into a GeoTIFF surface with uncertainty and S-44 orders.
    #[command(after_help = EXIT_CODES_HELP)]
    Grid(grid::Args),
    /// Colour soundings from the divers' photographs.
    #[command(after_help = EXIT_CODES_HELP)]
    Colour(colour::Args),
    /// Convert a log for other tools (`--ros2`: a rosbag2 MCAP).
    #[command(after_help = EXIT_CODES_HELP)]
    Convert(convert::Args),
}

impl Command {
    fn name(&self) -> &'static str {
        match self {
            Command::Demo(_) => "demo",
            Command::Decode(_) => "decode",
            Command::Process(_) => "process",
            Command::Register(_) => "register",
            Command::Health(_) => "health",
            Command::Export(_) => "export",
            Command::Report(_) => "report",
            Command::Recover(_) => "recover",
            Command::Grid(_) => "grid",
            Command::Colour(_) => "colour",
            Command::Convert(_) => "convert",
        }
    }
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
    let json = outcome::wants_json(std::env::args_os());
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(), // --help, --version: done
        Err(e) if json => {
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or("usage error").trim_start_matches("error: ");
            println!("{}", outcome::error_json(first, Code::Usage));
            return Code::Usage.exit();
        }
        Err(e) => {
            let _ = e.print();
            return Code::Usage.exit();
        }
    };
    let name = cli.command.name();
    let result = match cli.command {
        Command::Demo(a) => demo::run(a),
        Command::Decode(a) => decode::run(a),
        Command::Process(a) => process::run(a),
        Command::Register(a) => register::run(*a),
        Command::Health(a) => health::run(a),
        Command::Export(a) => export::run(a),
        Command::Report(a) => report::run(a),
        Command::Recover(a) => recover::run(a),
        Command::Grid(a) => grid::run(a),
        Command::Colour(a) => colour::run(a),
        Command::Convert(a) => convert::run(a),
    };
    outcome::finish(name, result, json)
}
