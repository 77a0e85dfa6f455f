//! `seafuse demo`: a short simulated survey over the bundled wreck, run
//! through the same pipeline the vehicle runs (as a replay of the raw log
//! the simulator wrote), scored against the simulator's truth.

use anyhow::Context;
use seafuse_config::Config;
use seafuse_core::cloud::PointCloud;
use seafuse_core::filters::{Score, Truth, score};
use seafuse_core::registration::{self, Params, PreparedModel};
use seafuse_core::sounding::{Flags, Swath, soundings_cloud};
use seafuse_log::{Decoded, LogReader, SWATH_TOPIC};
use seafuse_service::Mode;
use seafuse_sim::score::{distance, percentile};
use seafuse_sim::truth::Outlier;
use seafuse_sim::{PingTruth, Scenario, Simulation};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The scenario the demo flies when none is given (built into the binary,
/// so the demo runs from any directory).
const NOMINAL: &str = include_str!("../../../sim/scenarios/nominal.toml");

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Where the logs, truth and fused cloud go.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Another scenario file instead of the bundled nominal survey.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// The report as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Leave the on-board drift tracker out of the replay (by default it
    /// runs, and its corrections are scored against truth).
    #[arg(long)]
    pub no_onboard: bool,
    /// The default; kept so older scripts still run.
    #[arg(long, hide = true, conflicts_with = "no_onboard")]
    pub onboard: bool,
}

/// Bounds the demo holds itself to; exit status 1 when one is missed.
pub const MIN_RECALL: f64 = 0.95;
pub const MAX_GOOD_FLAGGED: f64 = 0.03;
// One rigid registration of the whole survey cannot undo navigation drift
// that differs from line to line (that is the on-board incremental
// registration's job), so the demo asks only that it moves the soundings
// on the wreck closer to where they truly are.

/// The demo's findings.
#[derive(Debug, Clone, Serialize)]
pub struct DemoReport {
    pub scenario: String,
    pub seconds_of_data: f64,
    pub raw_log: String,
    pub processed_log: String,
    pub fused_cloud: String,
    /// The configuration the replay ran with (`seafused --config`).
    pub config: String,
    pub pings: u64,
    pub no_nav_pings: u64,
    pub soundings: u64,
    pub accepted: u64,
    pub filter_score: Score,
    pub outlier_recall: f64,
    pub outlier_precision: f64,
    pub good_flagged_fraction: f64,
    pub registration: Option<RegistrationSummary>,
    pub clock: ClockSummary,
    /// The on-board tracker's corrections against truth (none with `--no-onboard`).
    pub onboard: Option<crate::demo_onboard::OnboardSummary>,
    pub failures: Vec<String>,
}

/// The clock model against the simulated clocks.
#[derive(Debug, Clone, Serialize)]
pub struct ClockSummary {
    /// How the pings were put on UTC.
    pub ping_time: seafuse_core::pipeline::QualityCounts,
    /// Host clock state against PPS at the end.
    pub pps_state: String,
    /// UTC minus the sonar's time stamp at the last ping: estimated, true.
    pub sonar_offset_s: f64,
    pub sonar_offset_truth_s: f64,
    /// Their difference, microseconds.
    pub sonar_offset_error_us: f64,
}

/// Pings that must be on PPS-disciplined time, and the sonar offset error
/// allowed (issue 5: better than 100 µs).
const MIN_PPS_PINGS: f64 = 0.9;
const MAX_SONAR_OFFSET_ERROR_US: f64 = 100.0;

#[derive(Debug, Clone, Serialize)]
pub struct RegistrationSummary {
    pub fitness: f64,
    pub inlier_rmse: f64,
    pub converged: bool,
    pub degenerate: Vec<String>,
    /// Median / 95th percentile distance, metres, between each registered
    /// accepted sounding and where its true seabed point lies in the model frame.
    pub error_median_m: f64,
    pub error_p95_m: f64,
    /// Median distance of the soundings from truth before registration (navigation drift).
    pub drift_median_m: f64,
    /// The same two, for soundings on the wreck only (where the model is).
    pub wreck_error_median_m: f64,
    pub wreck_drift_median_m: f64,
    pub seconds: f64,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let progress =
        crate::progress::Progress::new(args.json, "demo: simulating and replaying", None);
    let report = run_demo_with(&args.out, args.scenario.as_deref(), !args.no_onboard)?;
    progress.finish();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report);
    }
    Ok(if report.failures.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// Simulates, replays through the pipeline (with the on-board tracker),
/// registers and scores.
pub fn run_demo(out: &Path, scenario: Option<&Path>) -> anyhow::Result<DemoReport> {
    run_demo_with(out, scenario, true)
}

/// [`run_demo`], with the on-board tracker in the replay when `onboard`.
pub fn run_demo_with(
    out: &Path,
    scenario: Option<&Path>,
    onboard: bool,
) -> anyhow::Result<DemoReport> {
    let scenario = match scenario {
        Some(p) => Scenario::from_file(p)?,
        None => Scenario::from_toml(NOMINAL, "sim/scenarios/nominal.toml")?,
    };
    let name = scenario.name.clone();
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let sim = Simulation::new(scenario)?;

    // 1. The raw log, shaped as the vehicle records it.
    let raw_dir = out.join("raw");
    clean_dir(&raw_dir)?;
    let recorded = seafuse_sim::record::write_mcap(&sim, &raw_dir, "demo")?;

    // 2. Replayed through the service pipeline into a processed log.
    let mut config = config_for(&sim);
    let log_dir = out.join("log");
    clean_dir(&log_dir)?;
    config.log.dir = log_dir.clone();
    if onboard {
        crate::demo_onboard::configure(&sim, out, &mut config)?;
    }
    // The configuration the replay ran with, so `seafused --replay
    // RAW --config out/seafused.toml` reproduces the processed log.
    let config_file = out.join("seafused.toml");
    std::fs::write(&config_file, config.to_toml_string()?)
        .with_context(|| format!("cannot write {}", config_file.display()))?;
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let (_stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let run = runtime.block_on(seafuse_service::run(
        config,
        Mode::Replay { path: recorded.file.clone(), speed: None },
        stop_rx,
        false,
    ))?;
    if let Some(e) = &run.log_error {
        anyhow::bail!("processed log: {e}");
    }
    let processed = newest_mcap(&log_dir)?.context("the replay wrote no log")?;
    // Every file of the replay: the log may rotate (its first file is named
    // by whichever entry came first, data or host time).
    let processed_files = seafuse_log::log_files_in(&log_dir)
        .with_context(|| format!("cannot list {}", log_dir.display()))?;
    let mut swaths = Vec::new();
    for f in &processed_files {
        swaths.extend(read_swaths(f)?);
    }

    // 3. Filters against the injected outliers.
    let truth: BTreeMap<u32, PingTruth> =
        (0..sim.ping_count()).filter_map(|i| sim.ping(i)).map(|(_, t)| (t.ping, t)).collect();
    let (flags, labels) = labelled(&swaths, &truth);
    let filter_score = score(&flags, &labels)?;
    let outliers = [filter_score.spike, filter_score.water_column, filter_score.nadir];
    let outlier_total: u64 = outliers.iter().map(|t| t.total).sum();
    let outlier_flagged: u64 = outliers.iter().map(|t| t.flagged).sum();
    let recall =
        if outlier_total == 0 { 1.0 } else { outlier_flagged as f64 / outlier_total as f64 };
    let flagged_total = outlier_flagged + filter_score.good.flagged;
    let precision =
        if flagged_total == 0 { 1.0 } else { outlier_flagged as f64 / flagged_total as f64 };
    let good_flagged = filter_score.good.fraction();

    // 4. Registration of the accepted soundings against the photogrammetry model.
    let pg = seafuse_sim::photogrammetry::generate(&sim.scenario, &sim.world, &sim.grid);
    let mut model = PointCloud::from_positions(
        pg.points.iter().map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]).collect(),
    );
    model.colours = Some(pg.colours.clone());
    // The model and its true placement, for `seafuse export` / `report` on this log.
    pg.write_ply(&out.join("photogrammetry.ply"))?;
    let rows = pg.local_to_utm_rows();
    let text: String =
        rows.iter().map(|r| format!("{} {} {} {}\n", r[0], r[1], r[2], r[3])).collect();
    std::fs::write(out.join("model_to_utm.txt"), text)?;
    let accepted = soundings_cloud(&swaths, true);
    let utm_to_local = seafuse_core::transform::inverse(&rows)
        .context("the simulated photogrammetry placement is not invertible")?;
    let registration = register_and_score(&model, &accepted, &swaths, &truth, &utm_to_local);

    // 5. The fused cloud: registered soundings and the model, in the model frame.
    let fused = out.join("fused.ply");
    if let Ok((reg, _)) = &registration {
        let mut cloud = accepted.clone();
        for p in &mut cloud.positions {
            *p = registration::transform_point(&reg.transform, *p);
        }
        let n_mbes = cloud.len();
        cloud.positions.extend_from_slice(&model.positions);
        let mut colours = vec![[40, 120, 255]; n_mbes];
        colours.extend_from_slice(&pg.colours);
        cloud.colours = Some(colours);
        let mut source = vec![0.0; n_mbes];
        source.resize(cloud.len(), 1.0);
        for a in &mut cloud.attributes {
            a.values.resize(cloud.positions.len(), 0.0);
        }
        cloud.set_attribute("source", seafuse_core::cloud::ScalarKind::U8, source)?;
        seafuse_core::cloud::write_cloud(&fused, &cloud, None)?;
    }

    let sonar = run.time.sensors.iter().find(|s| s.sensor == seafuse_sim::SensorId::Sonar.name());
    let last_ping = sim.ping_count().checked_sub(1).and_then(|i| sim.ping(i));
    let truth_offset =
        last_ping.map_or(f64::NAN, |(p, _)| (p.stamp.utc_ns - p.stamp.sensor_ns) as f64 / 1e9);
    let estimated = sonar.and_then(|s| s.offset_s).unwrap_or(f64::NAN);
    let clock = ClockSummary {
        ping_time: run.counters.ping_time,
        pps_state: run.time.pps.state.to_string(),
        sonar_offset_s: estimated,
        sonar_offset_truth_s: truth_offset,
        sonar_offset_error_us: (estimated - truth_offset) * 1e6,
    };

    let mut failures = Vec::new();
    let on_pps = clock.ping_time.pps as f64 / run.counters.pings.max(1) as f64;
    if on_pps < MIN_PPS_PINGS {
        failures.push(format!("only {on_pps:.3} of the pings on PPS time (< {MIN_PPS_PINGS})"));
    }
    let offset_ok = clock.sonar_offset_error_us.abs() <= MAX_SONAR_OFFSET_ERROR_US;
    if !offset_ok {
        failures.push(format!(
            "sonar clock offset off by {:.1} µs (> {MAX_SONAR_OFFSET_ERROR_US})",
            clock.sonar_offset_error_us
        ));
    }
    if recall < MIN_RECALL {
        failures.push(format!("outlier recall {recall:.3} < {MIN_RECALL}"));
    }
    if good_flagged > MAX_GOOD_FLAGGED {
        failures.push(format!("good soundings flagged {good_flagged:.4} > {MAX_GOOD_FLAGGED}"));
    }
    let registration = match registration {
        Ok((_, summary)) => {
            let improved = summary.wreck_error_median_m < summary.wreck_drift_median_m;
            if !improved {
                failures.push(format!(
                    "registration left the wreck soundings {:.3} m from truth, no better than the {:.3} m of navigation drift",
                    summary.wreck_error_median_m, summary.wreck_drift_median_m
                ));
            }
            Some(summary)
        }
        Err(e) => {
            failures.push(format!("registration failed: {e}"));
            None
        }
    };
    let onboard = if onboard {
        let o = crate::demo_onboard::score(&sim, &processed_files, &swaths, &truth)?;
        if o.accepted == 0 {
            failures.push("on-board registration accepted no correction".into());
        }
        Some(o)
    } else {
        None
    };
    let soundings = swaths.iter().map(|s| s.soundings.len() as u64).sum();
    Ok(DemoReport {
        scenario: name,
        seconds_of_data: sim.duration(),
        raw_log: recorded.file.display().to_string(),
        processed_log: processed.display().to_string(),
        fused_cloud: fused.display().to_string(),
        config: config_file.display().to_string(),
        pings: run.counters.pings,
        no_nav_pings: run.counters.no_nav,
        soundings,
        accepted: accepted.len() as u64,
        filter_score,
        outlier_recall: recall,
        outlier_precision: precision,
        good_flagged_fraction: good_flagged,
        registration,
        clock,
        onboard,
        failures,
    })
}

/// The newest `.mcap` file in `dir` (file names carry their UTC start).
pub fn newest_mcap(dir: &Path) -> anyhow::Result<Option<PathBuf>> {
    let mut files =
        seafuse_log::log_files_in(dir).with_context(|| format!("cannot list {}", dir.display()))?;
    Ok(files.pop())
}

fn clean_dir(dir: &Path) -> anyhow::Result<()> {
    if dir.exists() {
        std::fs::remove_dir_all(dir).with_context(|| format!("cannot clear {}", dir.display()))?;
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))
}

/// The pipeline configuration that matches the simulated vehicle.
pub fn config_for(sim: &Simulation) -> Config {
    let mut c = Config::default();
    c.vehicle.name = "demo".into();
    c.health.socket = PathBuf::from("/nonexistent/demo.sock");
    c.georef.utm_zone = sim.utm_zone;
    c.georef.utm_south = !sim.north;
    let s = &sim.scenario.sonar;
    c.georef.sonar.lever_arm_m = s.lever_arm_m;
    c.georef.sonar.roll_deg = s.mount_rpy_deg[0];
    c.georef.sonar.pitch_deg = s.mount_rpy_deg[1];
    c.georef.sonar.yaw_deg = s.mount_rpy_deg[2];
    c.georef.ins.lever_arm_m = [0.0; 3];
    // The transport latencies an integrator would have measured.
    let clocks = &sim.scenario.clocks;
    for (sensor, clock) in [("sonar", &clocks.sonar), ("ins", &clocks.ins), ("dvl", &clocks.dvl)] {
        c.time.latency_s.insert(sensor.to_string(), clock.latency_s);
    }
    c
}

/// Every swath on the processed log's swath topic, in order.
pub fn read_swaths(path: &Path) -> anyhow::Result<Vec<Swath>> {
    let reader = LogReader::open(path)?.with_topics([SWATH_TOPIC]);
    let mut swaths = Vec::new();
    for m in reader {
        if let Decoded::Swath(s) = m?.decode()? {
            swaths.push(s);
        }
    }
    Ok(swaths)
}

fn labelled(swaths: &[Swath], truth: &BTreeMap<u32, PingTruth>) -> (Vec<Flags>, Vec<Truth>) {
    let mut flags = Vec::new();
    let mut labels = Vec::new();
    for s in swaths {
        let Some(t) = truth.get(&s.ping) else { continue };
        for sounding in &s.soundings {
            let Some(b) = t.beam(sounding.beam) else { continue };
            let label = match b.outlier {
                Outlier::Spike => Truth::Spike,
                Outlier::WaterColumn => Truth::WaterColumn,
                Outlier::Nadir => Truth::Nadir,
                Outlier::None if b.measured_range.is_finite() => Truth::Good,
                Outlier::None => Truth::NoDetection,
            };
            flags.push(sounding.flags);
            labels.push(label);
        }
    }
    (flags, labels)
}

fn register_and_score(
    model: &PointCloud,
    accepted: &PointCloud,
    swaths: &[Swath],
    truth: &BTreeMap<u32, PingTruth>,
    utm_to_local: &[[f64; 4]; 4],
) -> anyhow::Result<(registration::Registration, RegistrationSummary)> {
    let started = std::time::Instant::now();
    let params = Params::default();
    let prepared = PreparedModel::new(model, &params)?;
    let reg = registration::register(&prepared, accepted, &params)?;
    let seconds = started.elapsed().as_secs_f64();
    let mut errors = Vec::new();
    let mut drift = Vec::new();
    let mut wreck_errors = Vec::new();
    let mut wreck_drift = Vec::new();
    for s in swaths {
        let Some(t) = truth.get(&s.ping) else { continue };
        for sounding in s.accepted() {
            let Some(b) = t.beam(sounding.beam).filter(|b| b.outlier == Outlier::None) else {
                continue;
            };
            let measured = [sounding.easting, sounding.northing, -sounding.depth];
            let true_utm = [b.point_utm[0], b.point_utm[1], -b.point_utm[2]];
            let got = registration::transform_point(&reg.transform, measured);
            let want = registration::transform_point(utm_to_local, true_utm);
            errors.push(distance(got, want));
            drift.push(distance(measured, true_utm));
            if matches!(b.surface, Some(seafuse_sim::world::Surface::Wreck(_))) {
                wreck_errors.push(distance(got, want));
                wreck_drift.push(distance(measured, true_utm));
            }
        }
    }
    let summary = RegistrationSummary {
        fitness: reg.metrics.fitness,
        inlier_rmse: reg.metrics.inlier_rmse,
        converged: reg.converged,
        degenerate: reg.degenerate.iter().map(|d| d.name().to_string()).collect(),
        error_median_m: percentile(&mut errors, 0.5),
        error_p95_m: percentile(&mut errors, 0.95),
        drift_median_m: percentile(&mut drift, 0.5),
        wreck_error_median_m: percentile(&mut wreck_errors, 0.5),
        wreck_drift_median_m: percentile(&mut wreck_drift, 0.5),
        seconds,
    };
    Ok((reg, summary))
}

fn print_report(r: &DemoReport) {
    eprintln!("seafuse demo: scenario {} ({:.0} s of survey data)", r.scenario, r.seconds_of_data);
    eprintln!("  pings              {:>10} ({} without navigation)", r.pings, r.no_nav_pings);
    eprintln!("  soundings          {:>10} ({} accepted)", r.soundings, r.accepted);
    eprintln!(
        "  filters vs truth   recall {:.3} of {} injected outliers (spike {:.3}, water column {:.3}, nadir {:.3}); precision {:.3}; good flagged {:.2} %",
        r.outlier_recall,
        r.filter_score.spike.total + r.filter_score.water_column.total + r.filter_score.nadir.total,
        r.filter_score.spike.fraction(),
        r.filter_score.water_column.fraction(),
        r.filter_score.nadir.fraction(),
        r.outlier_precision,
        100.0 * r.good_flagged_fraction
    );
    match &r.registration {
        Some(g) => eprintln!(
            "  registration       fitness {:.3}, inlier RMSE {:.4} m, converged {}, degenerate {:?}; soundings vs truth: median {:.3} m, p95 {:.3} m (navigation drift before: {:.3} m); on the wreck: {:.3} m (drift {:.3} m); {:.2} s",
            g.fitness,
            g.inlier_rmse,
            g.converged,
            g.degenerate,
            g.error_median_m,
            g.error_p95_m,
            g.drift_median_m,
            g.wreck_error_median_m,
            g.wreck_drift_median_m,
            g.seconds
        ),
        None => eprintln!("  registration       failed"),
    }
    {
        let c = &r.clock;
        eprintln!(
            "  clock              PPS {}; pings on PPS time {} of {} (locking {}, holdover {}, host time {}); sonar offset {:.6} s vs true {:.6} s ({:+.1} µs)",
            c.pps_state,
            c.ping_time.pps,
            r.pings,
            c.ping_time.pps_locking,
            c.ping_time.pps_holdover,
            c.ping_time.host_latency,
            c.sonar_offset_s,
            c.sonar_offset_truth_s,
            c.sonar_offset_error_us
        );
    }
    if let Some(o) = &r.onboard {
        crate::demo_onboard::print(o);
    }
    eprintln!("  raw log            {}", r.raw_log);
    eprintln!("  processed log      {}", r.processed_log);
    eprintln!("  replay config      {}", r.config);
    eprintln!("  fused cloud        {}", r.fused_cloud);
    if r.failures.is_empty() {
        eprintln!("  result             all within bounds");
    } else {
        for f in &r.failures {
            eprintln!("  OUT OF BOUNDS      {f}");
        }
    }
}
