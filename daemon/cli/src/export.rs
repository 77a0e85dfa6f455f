//! `seafuse export LOG.mcap --out FILE.{ply,las,laz,xyz}`: the fused cloud
//! the archaeologists take home: soundings (corrected by the on-board
//! registration where it had a correction) and the photogrammetry model in
//! one frame on the UTM grid, with the CRS recorded where the format holds
//! it (LAS/LAZ GeoTIFF keys, a `comment crs EPSG:…` line in PLY, a `#`
//! line in XYZ).
//!
//! Per point (PLY properties, LAS Extra Bytes): `ping`, `beam`, `flags`
//! (the filter bits, 0 = accepted), `uncertainty`, `time`, `corrected`,
//! `distance` (signed distance to the model surface, positive above /
//! outside, NaN unmatched), `model_index`, `model_sigma`, `source` (1 =
//! multibeam, 2 = photogrammetry; in LAS also the Point Source ID); colour
//! from the model for soundings within 0.1 m of it. XYZ keeps positions and
//! colours only. Frames and the model's placement: see `survey.rs`.

use crate::survey::{self, ModelArgs, SoundingsKind};
use anyhow::Context;
use seafuse_core::cloud::{self, CloudFormat, PointCloud};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Source {
    All,
    Multibeam,
    Photogrammetry,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The processed log (MCAP) with `/mbes/swath` (and `/registration/correction`):
    /// its file, its files when it rotated (any order), or its directory.
    #[arg(required = true)]
    pub log: Vec<PathBuf>,
    /// Output file; the format follows the extension (.ply, .las, .laz,
    /// .xyz). Repeat it to write several formats from one pass over the log.
    #[arg(long, required = true)]
    pub out: Vec<PathBuf>,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Sounding positions: as navigated, or corrected by the registration.
    #[arg(long, value_enum, default_value_t = SoundingsKind::Corrected)]
    pub soundings: SoundingsKind,
    /// Leave out soundings a filter flagged.
    #[arg(long)]
    pub accepted_only: bool,
    /// Which points to write.
    #[arg(long, value_enum, default_value_t = Source::All)]
    pub source: Source,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let progress =
        crate::progress::Progress::new(args.json, "export: reading and fusing the log", None);
    let started = std::time::Instant::now();
    for out in &args.out {
        CloudFormat::from_path(out)?;
    }
    let survey = survey::read_survey(&survey::log_files(&args.log)?)?;
    let mut notes = Vec::new();
    let model = survey::load_model(&args.model, &survey)?;
    if model.is_none() && args.source != Source::Multibeam {
        anyhow::bail!(
            "no photogrammetry model: give --model (or a --config with registration.model), or --source multibeam"
        );
    }
    let fusion = model.as_ref().map(survey::fusion_model).transpose()?;
    if let Some(m) = &model {
        notes.push(format!("model {}: {}", m.path.display(), m.placement));
    }
    if args.soundings == SoundingsKind::Corrected && survey.track.is_empty() {
        notes.push(format!(
            "the log has no accepted {} message: soundings are uncorrected (as navigated)",
            survey::CORRECTION_TOPIC
        ));
    }
    let pair = model.as_ref().zip(fusion.as_ref());
    let soundings = survey::fused_soundings(&survey, pair, args.soundings, args.accepted_only);
    let corrected = soundings
        .attribute("corrected")
        .map_or(0, |a| a.values.iter().filter(|v| **v > 0.0).count());
    let matched = soundings
        .attribute("distance")
        .map_or(0, |a| a.values.iter().filter(|v| v.is_finite()).count());
    let n_mbes = if args.source == Source::Photogrammetry { 0 } else { soundings.len() };
    let cloud = match (args.source, &model) {
        (Source::Multibeam, _) => soundings,
        (Source::Photogrammetry, Some(m)) => survey::model_points(m, &soundings),
        (Source::All, Some(m)) => {
            let pg = survey::model_points(m, &soundings);
            survey::concat(soundings, pg)
        }
        (_, None) => PointCloud::default(),
    };
    let epsg = survey.epsg();
    let prepare_seconds = started.elapsed().as_secs_f64();
    if epsg.is_none() {
        notes.push("the log has no swaths: no UTM zone to record".to_string());
    }
    let mut seconds = Vec::with_capacity(args.out.len());
    for out in &args.out {
        let started = std::time::Instant::now();
        cloud::write_cloud(out, &cloud, epsg)
            .with_context(|| format!("cannot write {}", out.display()))?;
        seconds.push(started.elapsed().as_secs_f64());
    }
    let n_pg = cloud.len() - n_mbes;
    let outs: Vec<String> = args.out.iter().map(|p| p.display().to_string()).collect();
    progress.finish();
    let summary = serde_json::json!({
        "out": outs,
        "write_seconds": seconds,
        "prepare_seconds": prepare_seconds,
        "epsg": epsg,
        "points": cloud.len(),
        "multibeam": n_mbes,
        "photogrammetry": n_pg,
        "corrected": corrected,
        "matched": matched,
        "corrections_accepted": survey.track.len(),
        "notes": notes,
    });
    if args.json {
        println!("{summary}");
    } else {
        eprintln!(
            "seafuse export: {} points to {} ({} multibeam, {} of them corrected and {} matched to the model; {} photogrammetry), EPSG:{}",
            cloud.len(),
            outs.join(", "),
            n_mbes,
            corrected,
            matched,
            n_pg,
            epsg.map_or("none".to_string(), |e| e.to_string())
        );
        for n in &notes {
            eprintln!("  note: {n}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
