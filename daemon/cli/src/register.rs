//! `seafuse register`: soundings against a photogrammetry model, no initial
//! alignment, no tuning. Prints the transform and the quality numbers
//! surveyors quote; `--json` gives one JSON object for scripts.

use anyhow::Context;
use seafuse::cloud::{self, PointCloud};
use seafuse::registration::{self, Params, PreparedModel};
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
    #[arg(long)]
    pub scale: bool,
    /// Least fraction of soundings over the model that must fit it.
    #[arg(long, default_value_t = Params::default().min_fitness)]
    pub min_fitness: f64,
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
    let params = Params {
        voxel: args.voxel,
        coarse_cell: args.coarse_cell,
        yaw_step_deg: args.yaw_step,
        estimate_scale: args.scale,
        min_fitness: args.min_fitness,
        ..Params::default()
    };
    let t = Instant::now();
    let model_cloud = cloud::read_cloud(&args.model)?;
    let soundings = cloud::read_cloud(&args.soundings)?;
    let load = t.elapsed().as_secs_f64();
    let model = PreparedModel::new(&model_cloud, &params)
        .with_context(|| format!("cannot prepare model {}", args.model.display()))?;
    let result = match &args.initial {
        Some(path) => registration::refine(&model, &soundings, &read_transform(path)?, &params),
        None => registration::register(&model, &soundings, &params),
    };
    let reg = match result {
        Ok(r) => r,
        Err(e) => {
            if args.json {
                let v = serde_json::json!({"ok": false, "error": e.to_string()});
                println!("{v}");
            } else {
                eprintln!("seafuse register: no transform: {e}");
            }
            return Ok(ExitCode::from(2));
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
