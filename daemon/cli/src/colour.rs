//! `seafuse colour`: soundings coloured from the divers' photographs, with
//! the cameras a photogrammetry solver placed (Metashape XML or a COLMAP
//! text model) brought onto the grid by the model's placement.
//!
//! Placement (model frame → UTM), as `export` finds it: `--model-to-utm`,
//! else the model itself when it is in UTM coordinates, else one rigid
//! registration of the soundings against the model, as `seafuse register`
//! computes it. Soundings are a cloud file on the UTM grid, or a processed
//! log (its accepted soundings, corrected as `export` corrects them).

use crate::survey::{self, SoundingsKind};
use anyhow::Context;
use seafuse_core::cloud::{self, PointCloud, ScalarKind};
use seafuse_core::colour::colmap::parse_colmap;
use seafuse_core::colour::metashape::parse_metashape;
use seafuse_core::colour::{
    Camera, CameraSet, ColourParams, ImageError, ImageSource, RgbImage, colour_soundings,
    decode_image,
};
use seafuse_core::transform;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Cameras: a Metashape camera XML file, or a COLMAP text model's
    /// directory (cameras.txt, images.txt).
    #[arg(long)]
    pub cameras: PathBuf,
    /// The photographs (JPEG or PNG), named as the cameras are labelled.
    #[arg(long)]
    pub images: PathBuf,
    /// The photogrammetry model the cameras were solved with (its frame).
    #[arg(long)]
    pub model: PathBuf,
    /// The model's placement on the UTM grid: 16 numbers, row-major 4×4, model frame → UTM.
    #[arg(long)]
    pub model_to_utm: Option<PathBuf>,
    /// Soundings: a cloud file on the UTM grid, or a processed log (file or directory).
    #[arg(long)]
    pub soundings: PathBuf,
    /// The coloured soundings (.ply, .las, .laz, .xyz): colour and `views`.
    #[arg(long)]
    pub out: PathBuf,
    /// Farthest a photograph colours, metres.
    #[arg(long, default_value_t = ColourParams::default().max_range_m)]
    pub max_range: f64,
    /// Widest angle of view to the surface normal, degrees.
    #[arg(long, default_value_t = ColourParams::default().max_incidence_deg)]
    pub max_incidence: f64,
    /// Print one JSON object instead of the readable summary.
    #[arg(long)]
    pub json: bool,
}

/// The cameras of a Metashape XML file or a COLMAP text model directory,
/// in the model frame.
pub fn read_cameras(path: &Path) -> anyhow::Result<CameraSet> {
    let read = |p: &Path| {
        std::fs::read(p)
            .with_context(|| format!("cannot read {}", p.display()))
            .map(|b| String::from_utf8_lossy(&b).into_owned())
    };
    if path.is_dir() {
        let (c, i) = (path.join("cameras.txt"), path.join("images.txt"));
        Ok(parse_colmap(&c, &read(&c)?, &i, &read(&i)?)?)
    } else {
        Ok(parse_metashape(path, &read(path)?)?)
    }
}

/// Photographs in a folder, found by the camera's label: the file itself,
/// or one whose name without its extension is the label.
pub struct FolderImages {
    dir: PathBuf,
    by_stem: HashMap<String, PathBuf>,
}

impl FolderImages {
    pub fn new(dir: &Path) -> anyhow::Result<Self> {
        let mut by_stem = HashMap::new();
        let entries =
            std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))?;
        for e in entries {
            let p = e.with_context(|| format!("cannot list {}", dir.display()))?.path();
            let ext = p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
            if matches!(ext.as_deref(), Some("jpg" | "jpeg" | "png"))
                && let Some(stem) = p.file_stem().and_then(|s| s.to_str())
            {
                // Two photographs of one name (a.jpg and a.png): which is
                // meant cannot be told, and read_dir's order is the file
                // system's, so neither is taken silently.
                if let Some(other) = by_stem.insert(stem.to_string(), p.clone()) {
                    anyhow::bail!(
                        "{} and {}: two photographs named {stem}; keep one",
                        other.display(),
                        p.display()
                    );
                }
            }
        }
        Ok(FolderImages { dir: dir.to_path_buf(), by_stem })
    }

    fn find(&self, label: &str) -> Option<PathBuf> {
        let direct = self.dir.join(label);
        if direct.is_file() {
            return Some(direct);
        }
        let stem = Path::new(label).file_stem().and_then(|s| s.to_str()).unwrap_or(label);
        self.by_stem.get(label).or_else(|| self.by_stem.get(stem)).cloned()
    }
}

impl ImageSource for FolderImages {
    fn image(&mut self, camera: &Camera) -> Result<Option<RgbImage>, ImageError> {
        let Some(path) = self.find(&camera.label) else { return Ok(None) };
        let name = path.display().to_string();
        let bytes = std::fs::read(&path)
            .map_err(|e| ImageError { name: name.clone(), reason: format!("cannot read: {e}") })?;
        decode_image(&name, &bytes).map(Some)
    }
}

/// Soundings on the UTM grid (with whatever attributes they carry) and the
/// CRS, from a cloud file or a processed log; the log's survey too, for
/// placing the model by registration.
fn read_soundings(path: &Path) -> anyhow::Result<(PointCloud, Option<u32>)> {
    let is_log = path.is_dir() || path.extension().is_some_and(|e| e == "mcap");
    if !is_log {
        return Ok((cloud::read_cloud(path)?, None));
    }
    let files = survey::log_files(&[path.to_path_buf()])?;
    let s = survey::read_survey(&files)?;
    anyhow::ensure!(s.soundings() > 0, "{}: no soundings in the log", path.display());
    Ok((survey::fused_soundings(&s, None, SoundingsKind::Corrected, true), s.epsg()))
}

/// Model frame → UTM (module doc).
fn placement(
    args: &Args,
    model: &PointCloud,
    soundings: &PointCloud,
) -> anyhow::Result<([[f64; 4]; 4], String)> {
    if let Some(file) = &args.model_to_utm {
        return Ok((survey::read_matrix(file)?, format!("placed by {}", file.display())));
    }
    if survey::looks_georeferenced(model) {
        return Ok((transform::IDENTITY, "georeferenced (UTM coordinates in the file)".into()));
    }
    let reg = survey::register_clouds(model, soundings).context(
        "the model is in a local frame: registering the soundings to place it failed (give --model-to-utm)",
    )?;
    let m = transform::inverse(&reg.transform).context("the registration is not invertible")?;
    Ok((m, "placed by one rigid registration of the soundings".into()))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let t = Instant::now();
    let set = read_cameras(&args.cameras)?;
    let model = cloud::read_cloud(&args.model)?;
    let (mut soundings, epsg) = read_soundings(&args.soundings)?;
    let (to_utm, placed) = placement(&args, &model, &soundings)?;
    let on_grid = set.moved(&to_utm).with_context(|| {
        format!(
            "the placement of {} is not a rotation, a grid scale and an offset",
            args.model.display()
        )
    })?;
    let model_utm: Vec<[f64; 3]> =
        model.positions.iter().map(|p| transform::apply(&to_utm, *p)).collect();
    let params = ColourParams {
        max_range_m: args.max_range,
        max_incidence_deg: args.max_incidence,
        ..ColourParams::default()
    };
    let mut images = FolderImages::new(&args.images)?;
    let prepared = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let out =
        colour_soundings(&on_grid.cameras, &mut images, &model_utm, &soundings.positions, &params)?;
    let coloured = t.elapsed().as_secs_f64();
    soundings.colours = Some(out.colours.iter().map(|c| c.unwrap_or([0, 0, 0])).collect());
    soundings.set_attribute(
        "views",
        ScalarKind::U8,
        out.views.iter().map(|v| f64::from(*v)).collect(),
    )?;
    cloud::write_cloud(&args.out, &soundings, epsg)?;
    let c = out.coverage;
    if args.json {
        let v = serde_json::json!({
            "ok": true,
            "coverage": c,
            "fraction_coloured": c.fraction_coloured(),
            "cameras": on_grid.cameras.len(),
            "unaligned": on_grid.unaligned,
            "placement": placed,
            "model_to_utm": to_utm,
            "seconds": {"prepare": prepared, "colour": coloured},
        });
        println!("{v}");
    } else {
        // A summary for a person: stderr, as every command gives it.
        eprintln!(
            "cameras: {} ({} unaligned in the file); {placed}",
            on_grid.cameras.len(),
            on_grid.unaligned.len()
        );
        eprintln!(
            "photographs: {} used, {} not in {}, {} with no sounding in view",
            c.images_used,
            c.images_missing,
            args.images.display(),
            c.images_idle
        );
        eprintln!(
            "coloured {} of {} soundings ({:.1} %); {} in view but hidden, too oblique or masked; {} seen by no camera",
            c.coloured,
            c.soundings,
            100.0 * c.fraction_coloured(),
            c.hidden,
            c.unseen
        );
        eprintln!(
            "wrote {} ({prepared:.2} s reading, {coloured:.2} s colouring)",
            args.out.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
