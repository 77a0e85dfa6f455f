//! `seafused`: the on-board service.

use clap::Parser;
use seafuse_config::Config;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(name = "seafused", version, about = "seafuse on-board processing service")]
struct Cli {
    /// Configuration file (TOML). Without it, safe defaults are used.
    #[arg(long, short = 'c')]
    config: Option<PathBuf>,
    /// Validate the configuration file and exit (0 valid, 2 invalid).
    #[arg(long, value_name = "FILE")]
    check_config: Option<PathBuf>,
    /// Override `log.dir`.
    #[arg(long)]
    log_dir: Option<PathBuf>,
    /// Override `health.socket`.
    #[arg(long)]
    socket: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(path) = &cli.check_config {
        return match Config::load(path) {
            Ok(_) => {
                println!("{}: ok", path.display());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("{e}");
                ExitCode::from(2)
            }
        };
    }
    let mut config = match &cli.config {
        Some(path) => match Config::load(path) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("{e}");
                return ExitCode::from(2);
            }
        },
        None => Config::default(),
    };
    if let Some(dir) = cli.log_dir {
        config.log.dir = dir;
    }
    if let Some(socket) = cli.socket {
        config.health.socket = socket;
    }
    eprintln!("seafused: the service pipeline is not built yet (issue 8)");
    ExitCode::FAILURE
}
