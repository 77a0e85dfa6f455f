//! `seafuse process`: recorded sonar and navigation files through the same
//! pipeline the vehicle runs, into georeferenced, filtered soundings.

use anyhow::Context;
use seafuse_config::Config;
use seafuse_core::pipeline::{NavFile, process_recorded};
use seafuse_core::sounding::{Swath, soundings_cloud, utm_epsg};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration (mounting, filters, ...); MB2250-on-Gavia defaults without it.
    /// Recorded files carry no receive times, so every time stamp is taken
    /// as UTC; a sensor whose clock is known to be off gets
    /// `[time.offset_s] <name> = UTC minus its stamps` (the sonar is
    /// `sonar`, a navigation file is named by its file stem).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The sonar recording (.s7k).
    #[arg(long)]
    sonar: PathBuf,
    /// Navigation files (NMEA log, PD0, PD6); without any, the navigation
    /// records inside the 7k stream are used.
    #[arg(long, num_args = 1..)]
    nav: Vec<PathBuf>,
    /// Soundings out: .xyz (easting northing z, z negative down), .ply, .las or .laz.
    #[arg(long)]
    out: PathBuf,
    /// Write only accepted soundings.
    #[arg(long)]
    accepted_only: bool,
    /// Summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// What `process` did.
#[derive(Debug, serde::Serialize)]
pub struct Summary {
    pub pings: u64,
    pub soundings: u64,
    pub accepted: u64,
    pub no_nav_pings: u64,
    /// Navigation samples taken from the files (or the 7k stream).
    pub nav_samples: u64,
    pub first_ping_utc_ns: Option<i64>,
    pub last_ping_utc_ns: Option<i64>,
    pub span_s: f64,
    pub out: String,
}

/// Runs the pipeline over whole files (`seafuse_core::pipeline::process_recorded`:
/// navigation first, then the sonar). Returns the swaths in ping order.
pub fn process_files(
    config: &Config,
    sonar: &Path,
    nav: &[PathBuf],
) -> anyhow::Result<(Vec<Swath>, seafuse_core::pipeline::ProcessorCounters)> {
    let mut contents = Vec::new();
    for path in nav {
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        contents.push(bytes);
    }
    let files: Vec<NavFile> =
        nav.iter().zip(&contents).map(|(path, bytes)| NavFile::at(path, bytes)).collect();
    let sonar_bytes =
        std::fs::read(sonar).with_context(|| format!("cannot read {}", sonar.display()))?;
    Ok(process_recorded(config, &sonar_bytes, &files)?)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let progress = crate::progress::Progress::new(args.json, "process: georeferencing", None);
    let config = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    let (swaths, counters) = process_files(&config, &args.sonar, &args.nav)?;
    let no_nav = counters.no_nav;
    let cloud = soundings_cloud(&swaths, args.accepted_only);
    let epsg = swaths.first().and_then(|s| utm_epsg(s.utm_zone));
    seafuse_core::cloud::write_cloud(&args.out, &cloud, epsg)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let soundings: u64 = swaths.iter().map(|s| s.soundings.len() as u64).sum();
    let accepted: u64 = swaths.iter().map(|s| s.accepted().count() as u64).sum();
    let first = swaths.iter().map(|s| s.time_utc_ns).min();
    let last = swaths.iter().map(|s| s.time_utc_ns).max();
    let summary = Summary {
        pings: swaths.len() as u64 + no_nav,
        soundings,
        accepted,
        no_nav_pings: no_nav,
        nav_samples: counters.nav_samples,
        first_ping_utc_ns: first,
        last_ping_utc_ns: last,
        span_s: match (first, last) {
            (Some(a), Some(b)) => (b - a) as f64 / 1e9,
            _ => 0.0,
        },
        out: args.out.display().to_string(),
    };
    progress.finish();
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        eprintln!(
            "{} pings ({} without navigation), {} soundings ({} accepted), {:.1} s -> {}",
            summary.pings,
            summary.no_nav_pings,
            summary.soundings,
            summary.accepted,
            summary.span_s,
            summary.out
        );
    }
    Ok(ExitCode::SUCCESS)
}
