//! `seafused`: the on-board service.

mod logging;
mod preflight;

use clap::Parser;
use seafuse_config::Config;
use seafuse_service::Mode;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(name = "seafused", version, about = "seafuse on-board processing service")]
struct Cli {
    /// Configuration file (TOML). Without it, safe defaults are used.
    #[arg(long, short = 'c')]
    config: Option<PathBuf>,
    /// Validate the configuration file, the model it names and its log
    /// directory (after `--log-dir`), and exit (0 valid, 2 invalid).
    #[arg(long, value_name = "FILE")]
    check_config: Option<PathBuf>,
    /// Override `log.dir`.
    #[arg(long)]
    log_dir: Option<PathBuf>,
    /// Override `health.socket`.
    #[arg(long)]
    socket: Option<PathBuf>,
    /// Re-run a recording's raw channels through the pipeline into a new log.
    #[arg(long, value_name = "LOG.mcap")]
    replay: Option<PathBuf>,
    /// Replay speed: `max` or a factor of real time (`1.0`).
    #[arg(long, default_value = "max", requires = "replay")]
    speed: String,
    /// Don't serve the health socket (live; a replay serves none anyway).
    #[arg(long)]
    no_health_socket: bool,
    /// Serve the health socket during a replay too. Off by default, so a
    /// replay on the vehicle never competes with the live service's socket.
    #[arg(long, requires = "replay", conflicts_with = "no_health_socket")]
    health_socket: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(path) = &cli.check_config {
        return match Config::load(path) {
            Ok(mut config) => {
                // The same overrides the service would run with.
                if let Some(dir) = &cli.log_dir {
                    config.log.dir = dir.clone();
                }
                if let Err(e) = preflight::check(&config) {
                    eprintln!("{}: {e}", path.display());
                    return ExitCode::from(2);
                }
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
    let mode = match cli.replay {
        Some(path) => {
            let speed = match cli.speed.as_str() {
                "max" => None,
                s => match s.parse::<f64>() {
                    Ok(v) if v > 0.0 && v.is_finite() => Some(v),
                    _ => {
                        eprintln!(
                            "seafused: --speed must be `max` or a positive number, not {s:?}"
                        );
                        return ExitCode::from(2);
                    }
                },
            };
            Mode::Replay { path, speed }
        }
        None => Mode::Live,
    };
    logging::init();
    let runtime = match tokio::runtime::Builder::new_multi_thread().enable_all().build() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("seafused: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    runtime.block_on(async move {
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        tokio::spawn(async move {
            wait_for_stop_signal().await;
            // First, so systemd knows the stop is under way while the log finishes.
            if let Some(n) = seafuse_service::notify::Notifier::from_env() {
                let _ = n.stopping();
            }
            tracing::info!("stop signal: draining and finishing the log");
            let _ = stop_tx.send(true);
        });
        let serve_health = match mode {
            Mode::Live => !cli.no_health_socket,
            Mode::Replay { .. } => cli.health_socket,
        };
        match seafuse_service::run(config, mode, stop_rx, serve_health).await {
            Ok(report) => {
                // A replay or a recording's end stops without a signal.
                if let Some(n) = seafuse_service::notify::Notifier::from_env() {
                    let _ = n.stopping();
                }
                let c = &report.counters;
                tracing::info!(
                    pings = c.pings,
                    soundings = c.soundings,
                    no_nav = c.no_nav,
                    "finished; log: {}",
                    report
                        .log
                        .as_ref()
                        .and_then(|l| l.file.as_ref())
                        .map(|f| f.display().to_string())
                        .unwrap_or_else(|| "none".into())
                );
                match report.log_error {
                    Some(e) => {
                        eprintln!("seafused: log: {e}");
                        ExitCode::FAILURE
                    }
                    None => ExitCode::SUCCESS,
                }
            }
            Err(e) => {
                eprintln!("seafused: {e}");
                ExitCode::FAILURE
            }
        }
    })
}

/// SIGTERM (systemd stop) or SIGINT (Ctrl-C).
async fn wait_for_stop_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    let (Ok(mut term), Ok(mut int)) =
        (signal(SignalKind::terminate()), signal(SignalKind::interrupt()))
    else {
        return std::future::pending().await;
    };
    tokio::select! {
        _ = term.recv() => {}
        _ = int.recv() => {}
    }
}
