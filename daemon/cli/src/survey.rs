//! What `seafuse export` and `seafuse report` share: the survey as the log
//! holds it (`/mbes/swath` and `/registration/correction`), the
//! photogrammetry model and where it sits, and the fused soundings.
//!
//! Frames. Soundings are logged raw on the UTM grid. A correction `C` (the
//! on-board tracker's accepted `/registration/correction` updates) maps a
//! raw sounding to a corrected one, both on the UTM grid (`C = P · T`, see
//! `seafuse_core::onboard::tracker`). A finished log looks ahead: a ping takes
//! the latest accepted update within the service's default lag after it
//! carried back to it (across a loss or a longer gap, the nearer side; after
//! the last, the last carried forward at its drift rate): what
//! `/mbes/fused` gave it on board when the service ran with the default
//! `fused_lag_s` and `fused_return_wait_s` (`onboard::timeline::CorrectionTrack::smoothed_at`,
//! `seafuse_core::onboard::lag`). The model's placement on the UTM
//! grid, `P` (model frame → UTM), comes from, in order:
//! 1. `--model-to-utm FILE` (16 numbers, row-major);
//!    or else `registration.placement` of `--config`, when the model is
//!    that config's `registration.model`;
//! 2. the model file itself when its coordinates are UTM-sized
//!    (georeferenced model): `P` = identity;
//! 3. a rigid registration of all accepted soundings (as navigated) against
//!    the model, as `seafuse register` computes it.
//!
//! A corrected sounding on the UTM grid is `C(t) · raw`; a sounding without
//! a correction (before the first acceptance, or a log with none) stays raw
//! and is marked `corrected = 0`. Fusion compares the exported position,
//! brought into the model frame by `P⁻¹`, with the model.

use crate::pass;
use anyhow::Context;
use seafuse_core::cloud::{self, PointCloud, ScalarKind};
use seafuse_core::fusion::{FusionModel, FusionParams};
use seafuse_core::modem::ModemStatus;
use seafuse_core::onboard::Update;
use seafuse_core::onboard::timeline::CorrectionTrack;
use seafuse_core::registration::{self, Params, PreparedModel, Registration, transform_point};
use seafuse_core::sounding::{Swath, soundings_cloud};
use std::path::{Path, PathBuf};

pub use crate::pass::CORRECTION_TOPIC;

/// Point source ids (LAS Point Source ID, PLY/XYZ `source` attribute).
pub const SOURCE_MULTIBEAM: f64 = 1.0;
pub const SOURCE_PHOTOGRAMMETRY: f64 = 2.0;

/// How to find the model and where it sits (shared by export and report).
#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// Photogrammetry model (PLY, XYZ/TXT, LAS/LAZ). Default: `registration.model` of --config.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The model's placement on the UTM grid: 16 numbers, row-major 4×4, model frame → UTM.
    #[arg(long)]
    pub model_to_utm: Option<PathBuf>,
    /// The seafused configuration the log was recorded with (for
    /// `registration.model` and `registration.placement`).
    #[arg(long, default_value = "/etc/seafuse/seafused.toml")]
    pub config: PathBuf,
}

/// The log's contents that products need.
pub struct Survey {
    pub swaths: Vec<Swath>,
    /// Every correction message, accepted or not, in log order.
    pub corrections: Vec<Update>,
    pub track: CorrectionTrack,
    pub utm_zone: Option<i8>,
    /// The last `/health/modem` summary (what the operator saw on board at
    /// the end), decoded from the bytes as sent.
    pub last_modem: Option<ModemStatus>,
}

impl Survey {
    pub fn epsg(&self) -> Option<u32> {
        self.utm_zone.and_then(seafuse_core::sounding::utm_epsg)
    }

    pub fn soundings(&self) -> usize {
        self.swaths.iter().map(|s| s.soundings.len()).sum()
    }
}

/// The log files named on the command line, in the order the service wrote
/// them: a directory stands for its `.mcap` files, and a shell glob's name
/// order (`x-1.mcap` before `x.mcap`) is put right.
pub fn log_files(logs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for l in logs {
        if l.is_dir() {
            let found = seafuse_log::log_files_in(l)
                .with_context(|| format!("cannot list {}", l.display()))?;
            anyhow::ensure!(!found.is_empty(), "{}: no .mcap log files in it", l.display());
            files.extend(found);
        } else {
            // Asked before any model is read or output made: a mistyped
            // log is the first thing to report, as a file error.
            std::fs::metadata(l).with_context(|| format!("cannot read {}", l.display()))?;
            files.push(l.clone());
        }
    }
    anyhow::ensure!(!files.is_empty(), "no log given");
    seafuse_log::sort_log_files(&mut files);
    Ok(files)
}

/// Reads swaths, corrections and the last modem summary from the files of
/// one processed log (several when it rotated), in the order written: the
/// whole survey in memory, for small logs and as the reference the
/// streaming commands are checked against.
pub fn read_survey(logs: &[PathBuf]) -> anyhow::Result<Survey> {
    let c = pass::read_corrections(logs)?;
    let mut swaths = Vec::new();
    let utm_zone = pass::for_each_batch(logs, |b| {
        swaths.extend_from_slice(b);
        Ok(())
    })?;
    Ok(Survey {
        swaths,
        corrections: c.corrections,
        track: c.track,
        utm_zone,
        last_modem: c.last_modem,
    })
}

/// The model, in its own frame, and its placement on the grid.
pub struct Model {
    pub path: PathBuf,
    pub cloud: PointCloud,
    /// Model frame → UTM.
    pub to_utm: [[f64; 4]; 4],
    pub from_utm: [[f64; 4]; 4],
    /// Which rule placed it (see the module doc), for the notes.
    pub placement: String,
    /// The whole-survey registration when the last rule placed it.
    pub registration: Option<Registration>,
}

/// A model file and, when known, its placement (model → UTM).
type ModelAndPlacement = (Option<PathBuf>, Option<[[f64; 4]; 4]>);

/// The model and, when it is the configured one, its configured placement:
/// `--model`, else `registration.model` of `--config` (read once). A
/// `--model` that is not the configured model takes no placement from the
/// config, since `registration.placement` says where *that* model sits.
fn configured_model(args: &ModelArgs) -> anyhow::Result<ModelAndPlacement> {
    let config = if args.config.is_file() {
        Some(
            seafuse_config::Config::load(&args.config)
                .with_context(|| format!("cannot read {}", args.config.display()))?,
        )
    } else {
        None
    };
    let configured = config.as_ref().and_then(|c| c.registration.model.clone());
    let path = args.model.clone().or_else(|| configured.clone());
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    };
    let placement = match (&path, &configured, &config) {
        (Some(p), Some(c), Some(cfg)) if same(p, c) => {
            cfg.registration.placement.map(|p| p.model_to_world())
        }
        _ => None,
    };
    Ok((path, placement))
}

pub fn read_matrix(path: &Path) -> anyhow::Result<[[f64; 4]; 4]> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let values: Vec<f64> = text
        .split(|c: char| c.is_whitespace() || c == ',' || c == '[' || c == ']')
        .filter(|w| !w.is_empty())
        .map(|w| w.parse::<f64>().with_context(|| format!("{}: bad number {w:?}", path.display())))
        .collect::<anyhow::Result<_>>()?;
    let found = values.len();
    let flat: [f64; 16] = values.try_into().map_err(|_| {
        anyhow::anyhow!("{}: expected 16 numbers (4×4 row-major), found {found}", path.display())
    })?;
    Ok(seafuse_core::transform::from_flat(&flat))
}

fn invert(m: &[[f64; 4]; 4]) -> anyhow::Result<[[f64; 4]; 4]> {
    seafuse_core::transform::inverse(m).context("the transform is not invertible")
}

/// UTM-sized coordinates: easting within the zone's false-easting band and
/// a northing that is not near zero (local frames are centred near 0).
pub fn looks_georeferenced(cloud: &PointCloud) -> bool {
    let c = cloud.centre();
    (100_000.0..900_000.0).contains(&c[0]) && (10_000.0..10_000_000.0).contains(&c[1])
}

/// The registration `seafuse register` computes for these soundings and this model
/// (default parameters): the one function both the command and the report call.
pub fn register_clouds(model: &PointCloud, soundings: &PointCloud) -> anyhow::Result<Registration> {
    let params = Params::default();
    let prepared = PreparedModel::new(model, &params)?;
    Ok(registration::register(&prepared, soundings, &params)?)
}

/// A model file read, and its placement when a rule other than the
/// registration of the survey gives it.
pub struct ModelFile {
    pub path: PathBuf,
    pub cloud: PointCloud,
    pub placement: Option<([[f64; 4]; 4], String)>,
}

impl ModelFile {
    /// True when placing it takes a registration of the accepted soundings.
    pub fn needs_registration(&self) -> bool {
        self.placement.is_none()
    }
}

/// Reads the model (`--model` or the config's) and the placement the
/// first two rules of the module doc give; none without a model.
pub fn read_model(args: &ModelArgs) -> anyhow::Result<Option<ModelFile>> {
    let (path, configured_placement) = configured_model(args)?;
    let Some(path) = path else { return Ok(None) };
    let cloud = cloud::read_cloud(&path)?;
    let placement = if let Some(file) = &args.model_to_utm {
        Some((read_matrix(file)?, format!("placed on the grid by {}", file.display())))
    } else if let Some(m) = configured_placement {
        Some((m, format!("placed by registration.placement of {}", args.config.display())))
    } else if looks_georeferenced(&cloud) {
        Some((
            seafuse_core::transform::IDENTITY,
            "georeferenced (UTM coordinates in the file)".to_string(),
        ))
    } else {
        None
    };
    Ok(Some(ModelFile { path, cloud, placement }))
}

/// Places a model read by [`read_model`]: the last rule registers
/// `accepted` (all accepted soundings as navigated, or a thinned sample of
/// a long survey's) against it.
pub fn place_model(file: ModelFile, accepted: &PointCloud) -> anyhow::Result<Model> {
    let ModelFile { path, cloud, placement } = file;
    let (to_utm, placement, reg) = match placement {
        Some((m, by)) => (m, by, None),
        None => {
            let reg = register_clouds(&cloud, accepted)
                .context("the model is in a local frame: registering the whole survey to place it failed (give --model-to-utm)")?;
            (
                invert(&reg.transform)?,
                "placed by one rigid registration of all accepted soundings as navigated (give --model-to-utm for the survey's placement)"
                    .to_string(),
                Some(reg),
            )
        }
    };
    let from_utm = invert(&to_utm)?;
    Ok(Model { path, cloud, to_utm, from_utm, placement, registration: reg })
}

/// Loads the model and places it (module doc), the survey in memory.
pub fn load_model(args: &ModelArgs, survey: &Survey) -> anyhow::Result<Option<Model>> {
    let Some(file) = read_model(args)? else { return Ok(None) };
    let accepted = if file.needs_registration() {
        soundings_cloud(&survey.swaths, true)
    } else {
        PointCloud::default()
    };
    place_model(file, &accepted).map(Some)
}

/// Which sounding positions to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SoundingsKind {
    Raw,
    Corrected,
}

/// The multibeam part of the fused cloud, on the UTM grid (x = easting,
/// y = northing, z = elevation, negative down), with attributes `ping`,
/// `beam`, `flags` (0 = accepted), `uncertainty` (TPU, m), `time` (ping
/// UTC, s), `corrected` (1 when a correction was applied), `distance`
/// (signed, m, NaN unmatched), `model_index` (nearest model point, −1
/// unmatched), `model_sigma`, `source` = 1; colours from the model where
/// within the colour distance, else 0.
pub fn fused_soundings(
    survey: &Survey,
    model: Option<(&Model, &FusionModel)>,
    kind: SoundingsKind,
    accepted_only: bool,
) -> PointCloud {
    fuse_swaths(&survey.swaths, &survey.track, model, kind, accepted_only)
}

/// [`fused_soundings`] of some swaths: a survey's fused cloud is the
/// concatenation of its batches' in log order.
pub fn fuse_swaths(
    swaths: &[Swath],
    track: &CorrectionTrack,
    model: Option<(&Model, &FusionModel)>,
    kind: SoundingsKind,
    accepted_only: bool,
) -> PointCloud {
    fuse_swaths_into(swaths, track, model, kind, accepted_only, PointCloud::default())
}

/// [`fuse_swaths`] into the vectors of `spare` (a batch already written):
/// a pass that fuses batch after batch then reuses the same memory rather
/// than taking fresh pages from the system, and faulting them in, for
/// every batch.
pub fn fuse_swaths_into(
    swaths: &[Swath],
    track: &CorrectionTrack,
    model: Option<(&Model, &FusionModel)>,
    kind: SoundingsKind,
    accepted_only: bool,
    spare: PointCloud,
) -> PointCloud {
    let n: usize = swaths
        .iter()
        .map(|w| w.soundings.iter().filter(|s| !accepted_only || s.flags.accepted()).count())
        .sum();
    let reuse = |mut v: Vec<f64>| {
        v.clear();
        v.reserve(n);
        v
    };
    let mut positions = spare.positions;
    positions.clear();
    positions.reserve(n);
    let mut spare_cols = spare.attributes.into_iter().map(|a| a.values);
    let names = [
        ("ping", ScalarKind::U32),
        ("beam", ScalarKind::U16),
        ("flags", ScalarKind::U16),
        ("uncertainty", ScalarKind::F32),
        ("time", ScalarKind::F64),
        ("corrected", ScalarKind::U8),
        ("distance", ScalarKind::F32),
        ("model_index", ScalarKind::I32),
        ("model_sigma", ScalarKind::F32),
        ("source", ScalarKind::U8),
    ];
    let mut cols: [Vec<f64>; 10] =
        std::array::from_fn(|_| reuse(spare_cols.next().unwrap_or_default()));
    // Positions first, then fusion over all of them at once (on every core).
    let mut in_model: Vec<[f64; 3]> = Vec::with_capacity(if model.is_some() { n } else { 0 });
    for w in swaths {
        let correction = match kind {
            SoundingsKind::Corrected => track.smoothed_at(w.time_utc_ns),
            SoundingsKind::Raw => None,
        };
        let time = w.time_utc_ns as f64 * 1e-9;
        let corrected = f64::from(u8::from(correction.is_some()));
        let [ping, beam, flags, uncertainty, times, corrections, ..] = &mut cols;
        for s in w.soundings.iter().filter(|s| !accepted_only || s.flags.accepted()) {
            let raw = [s.easting, s.northing, -s.depth];
            let utm = correction.map_or(raw, |t| transform_point(&t, raw));
            if let Some((m, _)) = model {
                in_model.push(transform_point(&m.from_utm, utm));
            }
            positions.push(utm);
            ping.push(f64::from(s.ping));
            beam.push(f64::from(s.beam));
            flags.push(f64::from(s.flags.0));
            uncertainty.push(f64::from(s.uncertainty));
            times.push(time);
            corrections.push(corrected);
        }
    }
    let [.., distance, index, sigma, source] = &mut cols;
    let colours = match model {
        Some((_, f)) => {
            let fused = f.fuse_all(&in_model);
            for f in &fused {
                distance.push(f.map_or(f64::NAN, |f| f64::from(f.distance)));
                index.push(f.map_or(-1.0, |f| f64::from(f.index)));
                sigma.push(f.map_or(f64::NAN, |f| f64::from(f.model_sigma)));
            }
            fused.iter().map(|f| f.and_then(|f| f.colour).unwrap_or([0, 0, 0])).collect()
        }
        None => {
            // No model: every sounding unmatched.
            distance.resize(positions.len(), f64::NAN);
            index.resize(positions.len(), -1.0);
            sigma.resize(positions.len(), f64::NAN);
            let mut c = spare.colours.unwrap_or_default();
            c.clear();
            c.resize(positions.len(), [0, 0, 0]);
            c
        }
    };
    source.resize(positions.len(), SOURCE_MULTIBEAM);
    let mut cloud = PointCloud::from_positions(positions);
    cloud.colours = Some(colours);
    for ((name, kind), values) in names.iter().zip(cols) {
        // Lengths match by construction.
        let _ = cloud.set_attribute(name, *kind, values);
    }
    cloud
}

/// The model's points on the UTM grid with the same attributes as the
/// soundings (`source` = 2, `model_index` = own index, the rest 0 / NaN).
pub fn model_points(model: &Model, like: &PointCloud) -> PointCloud {
    model_points_in(model, like, 0..model.cloud.len())
}

/// [`model_points`] of the model points in `range` (clamped to the model).
pub fn model_points_in(
    model: &Model,
    like: &PointCloud,
    range: std::ops::Range<usize>,
) -> PointCloud {
    let end = range.end.min(model.cloud.len());
    let range = range.start.min(end)..end;
    let n = range.len();
    let mut cloud = PointCloud::from_positions(
        model
            .cloud
            .positions
            .get(range.clone())
            .unwrap_or(&[])
            .iter()
            .map(|p| transform_point(&model.to_utm, *p))
            .collect(),
    );
    cloud.colours = Some(match model.cloud.colours.as_ref().and_then(|c| c.get(range.clone())) {
        Some(c) => c.to_vec(),
        None => vec![[0, 0, 0]; n],
    });
    for a in &like.attributes {
        let values = match a.name.as_str() {
            "source" => vec![SOURCE_PHOTOGRAMMETRY; n],
            "model_index" => range.clone().map(|i| i as f64).collect(),
            "distance" | "model_sigma" | "time" | "uncertainty" => vec![f64::NAN; n],
            _ => vec![0.0; n],
        };
        let _ = cloud.set_attribute(&a.name, a.kind, values);
    }
    cloud
}

/// Appends `b` to `a` (same attributes in the same order, as the two functions above give).
pub fn concat(mut a: PointCloud, b: PointCloud) -> PointCloud {
    a.positions.extend(b.positions);
    match (&mut a.colours, b.colours) {
        (Some(ca), Some(cb)) => ca.extend(cb),
        (ca, _) => *ca = None,
    }
    for (x, y) in a.attributes.iter_mut().zip(b.attributes) {
        x.values.extend(y.values);
    }
    a
}

/// Prepares the model for fusion, in its own frame.
pub fn fusion_model(model: &Model) -> anyhow::Result<FusionModel> {
    FusionModel::new(&model.cloud, FusionParams::default())
        .with_context(|| format!("cannot prepare {} for fusion", model.path.display()))
}
