//! `seafuse-sim SCENARIO.toml --out DIR`: runs a scenario and writes its
//! truth files, navigation samples and photogrammetry model.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

#[derive(Debug, Parser)]
#[command(about = "Simulate a Gavia survey over a wreck and write its ground truth")]
struct Args {
    /// Scenario file (see sim/scenarios/).
    scenario: PathBuf,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Also write the raw sensor channels as an MCAP log (as the daemon records them).
    #[arg(long)]
    mcap: bool,
    /// Also write the mission as recorded files: `sonar.s7k` and `ins.nmea`.
    #[arg(long)]
    files: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("seafuse-sim: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<(), seafuse_sim::SimError> {
    let mut scenario = seafuse_sim::Scenario::from_file(&args.scenario)?;
    if let Some(seed) = args.seed {
        scenario.seed = seed;
    }
    let t0 = std::time::Instant::now();
    let sim = seafuse_sim::Simulation::new(scenario)?;
    let prepared = t0.elapsed();
    let summary = seafuse_sim::write_run(&sim, &args.out)?;
    let truth_done = t0.elapsed();
    if args.mcap {
        let rec = seafuse_sim::record::write_mcap(&sim, &args.out, "sim").map_err(|e| {
            seafuse_sim::SimError::Parse { file: "mcap".into(), message: e.to_string() }
        })?;
        eprintln!("{}: {} bytes of raw sensor data", rec.file.display(), rec.bytes);
    }
    if args.files {
        let f = seafuse_sim::files::write_recorded(&sim, &args.out)?;
        eprintln!("{}, {}: {} pings", f.s7k.display(), f.nmea.display(), f.pings);
    }
    eprintln!(
        "{}: {:.1} s of mission, {} pings, {} detections ({} on the wreck), {} PG points; prepared in {:.2} s, truth and model written in {:.2} s, total {:.2} s",
        summary.scenario,
        summary.duration_s,
        summary.counts.pings,
        summary.counts.detections,
        summary.counts.wreck_detections,
        summary.pg_points,
        prepared.as_secs_f64(),
        truth_done.as_secs_f64(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
