//! `seafuse grid LOG|SOUNDINGS... --out SURFACE.tif [--cell M]`: the
//! gridded surface a hydrographer delivers, as a GeoTIFF on the UTM grid
//! (bands: `seafuse_core::grid::raster::BANDS`), with the IHO S-44 figures
//! of its cells.
//!
//! Inputs are processed logs (their files or directories) or sounding
//! files with an `uncertainty` attribute (what `seafuse export` writes;
//! flagged soundings and photogrammetry points in them are left out). A log
//! is read swath by swath into the incremental grid, so the memory is the
//! grid's (fixed by the site) and one swath, however long the survey: first
//! its corrections (a small topic; the fixed-lag rule needs the update
//! after a ping), then its swaths, each corrected as `seafuse export` does.
//! With `--model`, the model's points go into the grid's difference band
//! (placed as in `survey.rs`, except by a registration of the whole survey,
//! which would need every sounding at once: give `--model-to-utm`).

use crate::outcome::{Code, refuse};
use crate::survey::{self, CORRECTION_TOPIC, ModelArgs, SoundingsKind};
use anyhow::Context;
use seafuse_core::cloud::{self, CloudFormat};
use seafuse_core::grid::{SurfaceGrid, raster};
use seafuse_core::onboard::Update;
use seafuse_core::onboard::timeline::CorrectionTrack;
use seafuse_core::registration::transform_point;
use seafuse_log::{Decoded, LogReader, SWATH_TOPIC};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Processed logs (MCAP files or their directories) or sounding files
    /// (.las, .laz, .ply, .xyz with an `uncertainty` attribute).
    #[arg(required = true)]
    pub input: Vec<PathBuf>,
    /// The GeoTIFF to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Cell size, m.
    #[arg(long, default_value_t = 0.25)]
    pub cell: f64,
    /// The UTM zone's EPSG code of sounding files (logs carry their own).
    #[arg(long)]
    pub epsg: Option<u32>,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Sounding positions from a log: as navigated, or corrected by the registration.
    #[arg(long, value_enum, default_value_t = SoundingsKind::Corrected)]
    pub soundings: SoundingsKind,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Logs and sounding files among the inputs.
fn split_inputs(inputs: &[PathBuf]) -> anyhow::Result<(Vec<PathBuf>, Vec<PathBuf>)> {
    let (mut logs, mut files) = (Vec::new(), Vec::new());
    for p in inputs {
        let is_log = p.is_dir() || p.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
        if is_log {
            logs.push(p.clone());
        } else {
            CloudFormat::from_path(p)?;
            files.push(p.clone());
        }
    }
    let logs = if logs.is_empty() { logs } else { survey::log_files(&logs)? };
    Ok((logs, files))
}

/// The accepted corrections of the logs (only the correction topic is decoded).
pub fn corrections(logs: &[PathBuf]) -> anyhow::Result<Vec<Update>> {
    let mut out = Vec::new();
    for log in logs {
        let reader = LogReader::open(log)
            .with_context(|| format!("cannot open {}", log.display()))?
            .with_topics([CORRECTION_TOPIC]);
        for m in reader {
            let m = m.with_context(|| format!("reading {}", log.display()))?;
            if let Decoded::Json(v) = m.decode()? {
                out.push(Update::from_json(&v).map_err(|e| {
                    anyhow::anyhow!(
                        "{}: {CORRECTION_TOPIC} message {}: {e}",
                        log.display(),
                        m.sequence
                    )
                })?);
            }
        }
    }
    Ok(out)
}

/// Feeds every swath of the logs into the grid; returns the UTM zone.
pub fn grid_logs(
    logs: &[PathBuf],
    track: &CorrectionTrack,
    grid: &mut SurfaceGrid,
    progress: &crate::progress::Progress,
) -> anyhow::Result<Option<i8>> {
    let mut zone: Option<i8> = None;
    for log in logs {
        let reader = LogReader::open(log)
            .with_context(|| format!("cannot open {}", log.display()))?
            .with_topics([SWATH_TOPIC]);
        for m in reader {
            let m = m.with_context(|| format!("reading {}", log.display()))?;
            let Decoded::Swath(s) = m.decode()? else { continue };
            match zone {
                Some(z) if z != s.utm_zone => anyhow::bail!(
                    "{}: swaths in UTM zones {z} and {} (ping {}); grid one zone at a time",
                    log.display(),
                    s.utm_zone,
                    s.ping
                ),
                _ => zone = Some(s.utm_zone),
            }
            grid.add_corrected_swath(&s, track);
            progress.inc(s.soundings.len() as u64);
        }
    }
    Ok(zone)
}

/// The model's points into the grid's difference band, placed as `export`
/// places it (`survey::load_model`: given, from the configuration, or by
/// registering); returns the note saying how. `None` without a model.
pub fn add_model(
    grid: &mut SurfaceGrid,
    model: &ModelArgs,
    track: CorrectionTrack,
    corrections: Vec<Update>,
    utm_zone: Option<i8>,
) -> anyhow::Result<Option<String>> {
    let stub =
        survey::Survey { swaths: Vec::new(), track, corrections, utm_zone, last_modem: None };
    let Some(m) = survey::load_model(model, &stub)? else { return Ok(None) };
    for p in &m.cloud.positions {
        grid.add_model_point(transform_point(&m.to_utm, *p));
    }
    Ok(Some(format!("model {}: {}", m.path.display(), m.placement)))
}

/// Feeds a sounding file's accepted multibeam soundings into the grid.
fn grid_file(path: &Path, grid: &mut SurfaceGrid) -> anyhow::Result<()> {
    let c = cloud::read_cloud(path)?;
    grid.add_cloud(&c).map_err(|e| refuse(Code::BadFile, format!("{}: {e}", path.display())))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let started = std::time::Instant::now();
    let mut grid =
        SurfaceGrid::new(args.cell).map_err(|e| refuse(Code::Usage, format!("--cell: {e}")))?;
    let (logs, files) = split_inputs(&args.input)?;
    if logs.is_empty() && args.epsg.is_none() {
        return Err(refuse(Code::Usage, "sounding files carry no UTM zone here: give --epsg"));
    }
    let updates = match args.soundings {
        SoundingsKind::Corrected => corrections(&logs)?,
        SoundingsKind::Raw => Vec::new(),
    };
    let track = CorrectionTrack::new(&updates);
    let progress = crate::progress::Progress::new(args.json, "gridding soundings", None);
    let zone = grid_logs(&logs, &track, &mut grid, &progress)?;
    for f in &files {
        grid_file(f, &mut grid)?;
    }
    progress.finish();
    let epsg = match (zone.and_then(seafuse_core::sounding::utm_epsg), args.epsg) {
        (Some(a), Some(b)) if a != b => {
            anyhow::bail!("--epsg {b} is not the logs' UTM zone (EPSG:{a})")
        }
        (Some(e), _) | (None, Some(e)) => e,
        (None, None) => {
            anyhow::bail!("no UTM zone: the logs have no swath; give --epsg for sounding files")
        }
    };
    let mut notes = Vec::new();
    if args.soundings == SoundingsKind::Corrected && !logs.is_empty() && track.is_empty() {
        notes.push(format!(
            "the logs have no accepted {CORRECTION_TOPIC} message: soundings are as navigated"
        ));
    }
    notes.extend(add_model(&mut grid, &args.model, track, updates, zone)?);
    let Some(extent) = grid.extent() else {
        return Err(refuse(
            Code::NoResult,
            format!("no accepted sounding to grid in {} input(s)", args.input.len()),
        ));
    };
    let file = std::fs::File::create(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut out = std::io::BufWriter::new(file);
    raster::write_geotiff(&mut out, &grid, epsg)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let (cells, orders) = raster::order_fractions(&grid);
    let (soundings, skipped) = grid.soundings();
    let summary = serde_json::json!({
        "ok": true,
        "out": args.out.display().to_string(),
        "epsg": epsg,
        "cell_m": args.cell,
        "columns": extent.columns(),
        "rows": extent.rows(),
        "cells": cells,
        "soundings": soundings,
        "skipped": skipped,
        "grid_bytes": grid.bytes(),
        "model_difference": grid.has_model(),
        "s44": orders,
        "seconds": started.elapsed().as_secs_f64(),
        "notes": notes,
    });
    if args.json {
        println!("{summary}");
    } else {
        eprintln!(
            "seafuse grid: {soundings} soundings into {cells} cells of {} m ({} × {}) to {}, EPSG:{epsg}",
            args.cell,
            extent.columns(),
            extent.rows(),
            args.out.display()
        );
        for o in &orders {
            eprintln!(
                "  S-44 order {:<9} {:6.2} % of cells ({})",
                o.order,
                100.0 * o.fraction,
                o.cells_meeting
            );
        }
        for n in &notes {
            eprintln!("  note: {n}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
