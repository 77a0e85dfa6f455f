//! `seafuse register`: soundings against a photogrammetry model, no initial
//! alignment, no tuning. Prints the transform and the quality numbers
//! surveyors quote; `--json` gives one JSON object for scripts.

use crate::outcome::Code;
use anyhow::Context;
use seafuse_core::cloud::{self, PointCloud};
use seafuse_core::registration::{self, CoarseMethod, Params, PreparedModel};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Photogrammetry model (PLY, XYZ/TXT, LAS/LAZ).
    #[arg(long)]
    pub model: PathBuf,
    /// Soundings (XYZ easting northing z with z negative down, PLY, LAS/LAZ).
    #[arg(long)]
    pub soundings: PathBuf,
    /// Print one JSON object instead of the readable summary.
    #[arg(long)]
    pub json: bool,
    /// Write the 4×4 transform (row-major, soundings → model) as text.
    #[arg(long)]
    pub out_transform: Option<PathBuf>,
    /// Write the soundings transformed into the model frame (format by extension).
    #[arg(long)]
    pub out_cloud: Option<PathBuf>,
    /// Start from this transform (a file as written by --out-transform) instead of searching.
    #[arg(long)]
    pub initial: Option<PathBuf>,
    /// Fine working resolution, metres (default: from the model's point spacing).
    #[arg(long)]
    pub voxel: Option<f64>,
    /// Coarse search cell, metres (default: model diagonal / 48).
    #[arg(long)]
    pub coarse_cell: Option<f64>,
    /// Yaw sweep step, degrees (default: what the cell resolves).
    #[arg(long)]
    pub yaw_step: Option<f64>,
    /// Estimate a scale factor as well (PG model of uncertain scale).
    #[arg(long, alias = "scale")]
    pub estimate_scale: bool,
    /// Least fraction of soundings over the model that must fit it (default 0.7).
    #[arg(long)]
    pub min_fitness: Option<f64>,
    /// Least number of soundings over the model (default 200).
    #[arg(long)]
    pub min_overlap: Option<usize>,
    /// Coarse search: auto (4-DOF for a z-up model, else or if unsure 6-DOF), gravity, global.
    #[arg(long)]
    pub coarse: Option<CoarseMethod>,
    /// Seabed inclination difference above which the model is not z-up, degrees (default 5).
    #[arg(long)]
    pub max_tilt: Option<f64>,
    /// Global search voxel, metres (default: model horizontal diagonal / 100).
    #[arg(long)]
    pub global_voxel: Option<f64>,
    /// RANSAC triples drawn by the global search (default 60000).
    #[arg(long)]
    pub global_iterations: Option<usize>,
    /// Seed of the global search's sampler.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Approximate placement of a local-frame model: its origin "E,N,Z" in the soundings' frame.
    #[arg(long, value_name = "E,N,Z")]
    pub placement_origin: Option<String>,
    /// Placement heading: the model's +y axis, degrees clockwise from grid north.
    #[arg(long, requires = "placement_origin")]
    pub placement_heading: Option<f64>,
    /// Placement scale: metres per model unit.
    #[arg(long, requires = "placement_origin")]
    pub placement_scale: Option<f64>,
    /// Take the `[registration]` settings of a seafused config; the flags above override them.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

fn parse_origin(text: &str) -> anyhow::Result<[f64; 3]> {
    let v: Vec<f64> = text
        .split(',')
        .map(|w| {
            w.trim().parse::<f64>().with_context(|| format!("--placement-origin: bad number {w:?}"))
        })
        .collect::<anyhow::Result<_>>()?;
    match v.as_slice() {
        [e, n, z] => Ok([*e, *n, *z]),
        [e, n] => Ok([*e, *n, 0.0]),
        _ => anyhow::bail!("--placement-origin: expected E,N or E,N,Z, got {text:?}"),
    }
}

/// Config section (or defaults), then the flags on top, validated as the service would.
fn settings(args: &Args) -> anyhow::Result<Params> {
    let mut c = match &args.config {
        Some(path) => seafuse_config::Config::load(path)?.registration,
        None => seafuse_config::RegistrationConfig::default(),
    };
    c.voxel_m = args.voxel.or(c.voxel_m);
    c.coarse_cell_m = args.coarse_cell.or(c.coarse_cell_m);
    c.yaw_step_deg = args.yaw_step.or(c.yaw_step_deg);
    c.estimate_scale |= args.estimate_scale;
    c.min_fitness = args.min_fitness.unwrap_or(c.min_fitness);
    c.min_overlap = args.min_overlap.unwrap_or(c.min_overlap);
    c.max_tilt_deg = args.max_tilt.unwrap_or(c.max_tilt_deg);
    c.global_voxel_m = args.global_voxel.or(c.global_voxel_m);
    c.global_iterations = args.global_iterations.unwrap_or(c.global_iterations);
    c.seed = args.seed.unwrap_or(c.seed);
    if let Some(o) = &args.placement_origin {
        c.placement = Some(seafuse_config::ModelPlacement::new(
            parse_origin(o)?,
            args.placement_heading.unwrap_or(0.0),
            args.placement_scale.unwrap_or(1.0),
        ));
    }
    let problems = c.problems();
    if !problems.is_empty() {
        let text: Vec<String> = problems.iter().map(|p| p.to_string()).collect();
        anyhow::bail!("bad registration settings: {}", text.join("; "));
    }
    let mut params = Params::from_config(&c);
    if let Some(m) = args.coarse {
        params.coarse = m;
    }
    Ok(params)
}

fn read_transform(path: &PathBuf) -> anyhow::Result<[[f64; 4]; 4]> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let values: Vec<f64> = text
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|w| !w.is_empty())
        .map(|w| w.parse::<f64>().with_context(|| format!("{}: bad number {w:?}", path.display())))
        .collect::<anyhow::Result<_>>()?;
    if values.len() != 16 {
        anyhow::bail!(
            "{}: expected 16 numbers (4×4 row-major), found {}",
            path.display(),
            values.len()
        );
    }
    let mut m = [[0.0; 4]; 4];
    for (i, v) in values.iter().enumerate() {
        m[i / 4][i % 4] = *v;
    }
    Ok(m)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let progress = crate::progress::Progress::new(args.json, "register: registering", None);
    let params = settings(&args)?;
    // The soundings are read while the model is read and prepared (neither
    // needs the other until the registration): on two cores that hides the
    // reading of one file. `load` is the time spent reading, less the overlap.
    let (model, soundings, load) = std::thread::scope(|s| -> anyhow::Result<_> {
        let reading = s.spawn(|| cloud::read_cloud(&args.soundings));
        let t = Instant::now();
        let model_cloud = cloud::read_cloud(&args.model)?;
        let mut load = t.elapsed().as_secs_f64();
        let model = PreparedModel::new(&model_cloud, &params)
            .with_context(|| format!("cannot prepare model {}", args.model.display()));
        let t = Instant::now();
        // A file that cannot be read is named before a model that cannot be prepared.
        let soundings = reading.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
        load += t.elapsed().as_secs_f64();
        Ok((model?, soundings, load))
    })?;
    let result = match &args.initial {
        Some(path) => registration::refine(&model, &soundings, &read_transform(path)?, &params),
        None => registration::register(&model, &soundings, &params),
    };
    progress.finish();
    let reg = match result {
        Ok(r) => r,
        Err(e) => {
            if args.json {
                let v = serde_json::json!({"ok": false, "error": e.to_string(), "exit_code": Code::NoResult as u8});
                println!("{v}");
            } else {
                eprintln!("seafuse register: no transform: {e}");
            }
            return Ok(Code::NoResult.exit());
        }
    };
    if let Some(path) = &args.out_transform {
        let text: String = reg
            .transform
            .iter()
            .map(|r| format!("{:.12} {:.12} {:.12} {:.12}\n", r[0], r[1], r[2], r[3]))
            .collect();
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(path) = &args.out_cloud {
        let mut moved: PointCloud = soundings.clone();
        for p in &mut moved.positions {
            *p = registration::transform_point(&reg.transform, *p);
        }
        moved.normals = None;
        cloud::write_cloud(path, &moved, None)?;
    }
    if args.json {
        let mut v = serde_json::to_value(&reg)?;
        if let Some(obj) = v.as_object_mut() {
            obj.insert("ok".into(), true.into());
            if let Some(s) = obj.get_mut("seconds").and_then(|s| s.as_object_mut()) {
                s.insert("load".into(), load.into());
            }
        }
        println!("{v}");
    } else {
        let m = &reg.metrics;
        println!("transform (soundings -> model, row-major):");
        for r in &reg.transform {
            println!("  {:14.6} {:14.6} {:14.6} {:16.4}", r[0], r[1], r[2], r[3]);
        }
        let yaw = reg.transform[1][0].atan2(reg.transform[0][0]).to_degrees();
        println!("yaw {yaw:.3} deg, scale {:.5}, voxel {:.3} m", reg.scale, reg.voxel);
        println!(
            "fitness {:.4}  inlier_rmse {:.4} m  correspondences {} (threshold {:.3} m)",
            m.fitness, m.inlier_rmse, m.correspondences, m.threshold
        );
        println!(
            "over the model: {} soundings, rmse {:.4} m, mean {:.4} m, std {:.4} m",
            m.overlapping, m.rmse, m.mean_distance, m.std_distance
        );
        let names: Vec<&str> = reg.degenerate.iter().map(|d| d.name()).collect();
        println!("converged {}  degenerate [{}]", reg.converged, names.join(", "));
        let s = &reg.seconds;
        println!(
            "seconds: load {load:.3} model {:.3} soundings {:.3} coarse {:.3} fine {:.3} metrics {:.3}",
            s.prepare_model, s.prepare_soundings, s.coarse, s.fine, s.metrics
        );
    }
    Ok(ExitCode::SUCCESS)
}
