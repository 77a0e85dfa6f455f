//! `seafuse export LOG.mcap --out FILE.{ply,las,laz,xyz}`: the fused cloud
//! the archaeologists take home: soundings (corrected by the on-board
//! registration where it had a correction) and the photogrammetry model in
//! one frame on the UTM grid, with the CRS recorded where the format holds
//! it (LAS/LAZ an OGC WKT compound CRS, a `comment crs EPSG:…` line in PLY, a `#`
//! line in XYZ).
//!
//! Per point (PLY properties, LAS Extra Bytes): `ping`, `beam`, `flags`
//! (the filter bits, 0 = accepted), `uncertainty`, `time`, `corrected`,
//! `distance` (signed distance to the model surface, positive above /
//! outside, NaN unmatched), `model_index`, `model_sigma`, `source` (1 =
//! multibeam, 2 = photogrammetry; in LAS also the Point Source ID); colour
//! from the model for soundings within 0.1 m of it. XYZ keeps positions and
//! colours only. Frames and the model's placement: see `survey.rs`.

use crate::pass;
use crate::survey::{self, ModelArgs, SoundingsKind};
use crate::totals::{Known, TotalsDisagree};
use anyhow::Context;
use seafuse_core::cloud::{Bounds, CloudError, CloudFormat, CloudLayout, CloudWriter, PointCloud};
use seafuse_core::onboard::timeline::CorrectionTrack;
use seafuse_core::registration::transform_point;
use seafuse_core::sounding::Swath;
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

/// How many model points go to the files at once.
const MODEL_BATCH: usize = 1 << 16;

/// Accepted soundings kept to place a local model by registration: all of
/// them up to this many (every sounding of the demo), a thinned sample of
/// a longer survey's.
pub const REGISTRATION_SAMPLE: usize = 1 << 22;

/// The output files, fed batch by batch, with the time spent writing each.
struct Outputs {
    writers: Vec<(CloudWriter, f64)>,
}

impl Outputs {
    fn add(&mut self, batch: &PointCloud) -> anyhow::Result<()> {
        for (w, seconds) in &mut self.writers {
            let started = std::time::Instant::now();
            w.write(batch).with_context(|| format!("cannot write {}", w.path().display()))?;
            *seconds += started.elapsed().as_secs_f64();
        }
        Ok(())
    }

    /// Finishes every file, then names them: none appears unless all are whole.
    fn finish(self) -> anyhow::Result<Vec<f64>> {
        let mut whole = Vec::with_capacity(self.writers.len());
        let mut times = Vec::with_capacity(self.writers.len());
        for (w, seconds) in self.writers {
            let started = std::time::Instant::now();
            let path = w.path().to_path_buf();
            whole.push((
                w.complete().with_context(|| format!("cannot write {}", path.display()))?,
                path,
            ));
            times.push(seconds + started.elapsed().as_secs_f64());
        }
        for (f, path) in whole {
            f.persist().with_context(|| format!("cannot write {}", path.display()))?;
        }
        Ok(times)
    }
}

/// What the first swath pass learns: how many soundings the files get and
/// where they lie (the LAS offsets), and the sample that places a local
/// model.
struct Scan {
    soundings: u64,
    bounds: Bounds,
    accepted: Option<pass::Thinned>,
}

impl Scan {
    fn new(sample: bool) -> Self {
        Scan {
            soundings: 0,
            bounds: Bounds::default(),
            accepted: sample.then(|| pass::Thinned::new(REGISTRATION_SAMPLE)),
        }
    }

    /// A batch of swaths; `track` given: also the bounds of the positions
    /// written (corrected by it when asked).
    fn add(&mut self, batch: &[Swath], track: Option<&CorrectionTrack>, args: &Args) {
        for w in batch {
            let correction = match (args.soundings, track) {
                (SoundingsKind::Corrected, Some(t)) => t.smoothed_at(w.time_utc_ns),
                _ => None,
            };
            for x in &w.soundings {
                let raw = [x.easting, x.northing, -x.depth];
                if let Some(a) = &mut self.accepted
                    && x.flags.accepted()
                {
                    a.add(raw);
                }
                if args.accepted_only && !x.flags.accepted() {
                    continue;
                }
                self.soundings += 1;
                if track.is_some() {
                    self.bounds.add(correction.map_or(raw, |t| transform_point(&t, raw)));
                }
            }
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let summary = export(&args)?;
    if args.json {
        println!("{summary}");
    } else {
        let count = |k: &str| summary[k].as_u64().unwrap_or(0);
        let outs: Vec<String> = args.out.iter().map(|p| p.display().to_string()).collect();
        eprintln!(
            "seafuse export: {} points to {} ({} multibeam, {} of them corrected and {} matched to the model; {} photogrammetry), EPSG:{}",
            count("points"),
            outs.join(", "),
            count("multibeam"),
            count("corrected"),
            count("matched"),
            count("photogrammetry"),
            summary["epsg"].as_u64().map_or("none".to_string(), |e| e.to_string())
        );
        for n in summary["notes"].as_array().into_iter().flatten() {
            eprintln!("  note: {}", n.as_str().unwrap_or_default());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Writes the files of `args` and returns the `--json` summary; prints
/// nothing, so the Python package's `seafuse.export` is this same pass.
pub fn export(args: &Args) -> anyhow::Result<serde_json::Value> {
    let mut with_totals = false;
    match export_with(args, true, &mut with_totals) {
        Err(e) if with_totals && belied_totals(&e) => {
            // Written from the files' totals, which the log belies: again,
            // the way a log without totals is read. Nothing of the first
            // attempt is left (`CloudWriter`).
            let mut summary = export_with(args, false, &mut with_totals)?;
            if let Some(notes) = summary["notes"].as_array_mut() {
                notes.push(format!("{e:#}: exported without the files' totals").into());
            }
            Ok(summary)
        }
        r => r,
    }
}

/// Whether `e` is what totals that lie make of an export: a disagreement
/// found as the log streams, or a file refusing the points or the count
/// that its header took from them (a point off the LAS grid, a count
/// short). Not a read or write of the disk, nor a log the passes would
/// refuse too: those are reported as they are, without a second attempt.
fn belied_totals(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.is::<TotalsDisagree>()
            || matches!(
                c.downcast_ref::<CloudError>(),
                Some(CloudError::Las { .. } | CloudError::Shape { .. })
            )
    })
}

/// [`export`], with each file's totals (`totals.rs`) when `use_totals`
/// and every file has them; `with_totals` says whether they were used.
fn export_with(
    args: &Args,
    use_totals: bool,
    with_totals: &mut bool,
) -> anyhow::Result<serde_json::Value> {
    let progress =
        crate::progress::Progress::new(args.json, "export: reading and fusing the log", None);
    let started = std::time::Instant::now();
    for (i, out) in args.out.iter().enumerate() {
        CloudFormat::from_path(out)?;
        if args.out.get(..i).is_some_and(|before| before.contains(out)) {
            anyhow::bail!("--out {} is given twice", out.display());
        }
    }
    let logs = survey::log_files(&args.log)?;
    let mut notes = Vec::new();
    let model_file = survey::read_model(&args.model)?;
    if model_file.is_none() && args.source != Source::Multibeam {
        anyhow::bail!(
            "no photogrammetry model: give --model (or a --config with registration.model), or --source multibeam"
        );
    }
    let sample = model_file.as_ref().is_some_and(survey::ModelFile::needs_registration);
    let mut scan = Scan::new(sample);
    // LAS/LAZ offsets need the bounds of the corrected soundings, so the
    // corrections come first; PLY and XYZ headers need only the count,
    // learnt in the same pass as the corrections (from the swaths' lengths
    // unless some are left out or a sample is drawn). A log whose files
    // all carry their totals gives the corrections and the count, and the
    // bounds of the positions as logged, without a pass; the sample still
    // needs one.
    let las = args
        .out
        .iter()
        .any(|o| matches!(CloudFormat::from_path(o), Ok(CloudFormat::Las | CloudFormat::Laz)));
    let known = match use_totals && !sample {
        true => Known::read(&logs).unwrap_or_else(|why| {
            notes.push(format!("{why}: exported without the files' totals"));
            None
        }),
        false => None,
    };
    *with_totals = known.is_some();
    let (corrections, zone, known) = match known {
        Some(mut k) => {
            let c = pass::corrections_of(std::mem::take(&mut k.updates));
            // Written as logged: no correction applies to any sounding.
            let as_logged = args.soundings == SoundingsKind::Raw || c.track.is_empty();
            let bounds = las && as_logged;
            if las && !as_logged {
                pass::for_each_batch(&logs, |b| {
                    scan.add(b, Some(&c.track), args);
                    Ok(())
                })?;
            } else {
                scan.soundings = k.soundings(args.accepted_only);
                if bounds {
                    scan.bounds = k.bounds(args.accepted_only);
                }
            }
            (c, k.utm_zone(), Some((k, bounds)))
        }
        None if las => {
            let c = pass::read_corrections(&logs)?;
            let zone = pass::for_each_batch(&logs, |b| {
                scan.add(b, Some(&c.track), args);
                Ok(())
            })?;
            (c, zone, None)
        }
        None if !args.accepted_only && scan.accepted.is_none() => {
            // Only the count: the points need not be decoded for it.
            let (c, zone, n) = pass::read_corrections_and_counts(&logs)?;
            scan.soundings = n;
            (c, zone, None)
        }
        None => {
            let (c, zone) = pass::read_corrections_and_batches(&logs, |b| {
                scan.add(b, None, args);
                Ok(())
            })?;
            (c, zone, None)
        }
    };
    let track = &corrections.track;
    let model = match model_file {
        Some(f) => {
            let accepted = match &scan.accepted {
                Some(a) => {
                    if !a.is_whole() {
                        notes.push(format!(
                            "the model was placed by registering {} of the {} accepted soundings (every {}th)",
                            a.points.len(),
                            a.seen(),
                            a.seen() / a.points.len().max(1) as u64
                        ));
                    }
                    PointCloud::from_positions(a.points.clone())
                }
                None => PointCloud::default(),
            };
            Some(survey::place_model(f, &accepted)?)
        }
        None => None,
    };
    let fusion = model.as_ref().map(survey::fusion_model).transpose()?;
    if let Some(m) = &model {
        notes.insert(0, format!("model {}: {}", m.path.display(), m.placement));
    }
    if args.soundings == SoundingsKind::Corrected && track.is_empty() {
        notes.push(format!(
            "the log has no accepted {} message: soundings are uncorrected (as navigated)",
            survey::CORRECTION_TOPIC
        ));
    }
    let pair = model.as_ref().zip(fusion.as_ref());
    let epsg = zone.and_then(seafuse_core::sounding::utm_epsg);
    // The layout of the cloud as one file: soundings, then the model.
    let like = survey::fuse_swaths(&[], track, pair, args.soundings, args.accepted_only);
    let with_mbes = args.source != Source::Photogrammetry;
    let pg = match (args.source, &model) {
        (Source::Photogrammetry | Source::All, Some(m)) => Some(m),
        _ => None,
    };
    let mut bounds = if with_mbes { scan.bounds } else { Bounds::default() };
    let n_mbes = if with_mbes { scan.soundings } else { 0 };
    let n_pg = pg.map_or(0, |m| m.cloud.len() as u64);
    if let Some(m) = pg {
        for p in &m.cloud.positions {
            bounds.add(transform_point(&m.to_utm, *p));
        }
    }
    let mut layout = CloudLayout::of(&like, epsg);
    // Counted soundings never overflow; claimed ones may.
    let points = n_mbes.checked_add(n_pg).ok_or_else(|| TotalsDisagree {
        file: logs.first().map_or(String::new(), |l| l.display().to_string()),
        what: "its soundings and the model's points overflow a count".to_string(),
    })?;
    (layout.points, layout.centre) = (points, bounds.centre());
    let mut outputs = Outputs { writers: Vec::with_capacity(args.out.len()) };
    for out in &args.out {
        let w = CloudWriter::create(out, &layout)
            .with_context(|| format!("cannot write {}", out.display()))?;
        outputs.writers.push((w, 0.0));
    }
    let (mut corrected, mut matched) = (0usize, 0usize);
    let check = known.as_ref().map(|(k, bounds)| pass::Check {
        files: &k.files,
        corrections: &corrections.corrections,
        per_file: &k.per_file,
        bounds: *bounds,
    });
    let mut spare = PointCloud::default();
    let write = |batch: &[Swath]| -> anyhow::Result<()> {
        let soundings = survey::fuse_swaths_into(
            batch,
            track,
            pair,
            args.soundings,
            args.accepted_only,
            std::mem::take(&mut spare),
        );
        corrected += soundings
            .attribute("corrected")
            .map_or(0, |a| a.values.iter().filter(|v| **v > 0.0).count());
        matched += soundings
            .attribute("distance")
            .map_or(0, |a| a.values.iter().filter(|v| v.is_finite()).count());
        if with_mbes {
            outputs.add(&soundings)?;
        }
        spare = soundings;
        Ok(())
    };
    let write_zone = match check {
        Some(c) => pass::for_each_batch_checked(&logs, c, write)?,
        None => pass::for_each_batch(&logs, write)?,
    };
    if known.is_some() && write_zone != zone {
        // The header's zone came from the totals, which the log belies.
        let file = logs.first().map_or(String::new(), |l| l.display().to_string());
        let what = format!("its swaths are in UTM zone {write_zone:?}, not {zone:?}");
        return Err(TotalsDisagree { file, what }.into());
    }
    if let Some(m) = pg {
        for start in (0..m.cloud.len()).step_by(MODEL_BATCH) {
            outputs.add(&survey::model_points_in(m, &like, start..start + MODEL_BATCH))?;
        }
    }
    if epsg.is_none() {
        notes.push("the log has no swaths: no UTM zone to record".to_string());
    }
    let seconds = outputs.finish()?;
    let write_total: f64 = seconds.iter().sum();
    let prepare_seconds = started.elapsed().as_secs_f64() - write_total;
    let outs: Vec<String> = args.out.iter().map(|p| p.display().to_string()).collect();
    progress.finish();
    let summary = serde_json::json!({
        "out": outs,
        "write_seconds": seconds,
        "prepare_seconds": prepare_seconds,
        "epsg": epsg,
        "points": points,
        "multibeam": n_mbes,
        "photogrammetry": n_pg,
        "corrected": corrected,
        "matched": matched,
        "corrections_accepted": track.len(),
        "notes": notes,
    });
    Ok(summary)
}
