//! `seafuse.grid`: the gridded surface `seafuse grid` builds, from the same
//! inputs (processed logs, by the command's own passes over them; sounding
//! files with `uncertainty`) and also from numpy columns, fed by the same
//! core rules (`seafuse_core::grid::feed`).
//! The bands come back as numpy arrays, the S-44 figures as the CLI's JSON
//! has them, and the GeoTIFF is written only when asked for.

use crate::errors::{self, Kind};
use numpy::{IntoPyArray, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use seafuse_cli::grid as cli_grid;
use seafuse_cli::progress::Progress;
use seafuse_core::cloud::{self, CloudError, PointCloud, ScalarKind};
use seafuse_core::grid::{SurfaceGrid, raster};
use seafuse_core::onboard::timeline::CorrectionTrack;
use seafuse_core::sounding::utm_epsg;
use seafuse_log::REGISTRATION_TOPIC;
use std::path::PathBuf;

/// Where `seafuse grid` looks for the configuration by default.
const DEFAULT_CONFIG: &str = "/etc/seafuse/seafused.toml";

/// Why a grid could not be made, each becoming one `seafuse.errors` class.
enum Failure {
    /// From the CLI's log passes, mapped as the command maps it to an exit code.
    Cli(anyhow::Error),
    Input(String, PathBuf),
    Settings(String),
    NoResult(String),
    Cloud(CloudError),
}

/// What the caller asked for, copied out of Python so the work runs without the GIL.
struct Request {
    logs: Vec<PathBuf>,
    files: Vec<PathBuf>,
    points: Option<PointCloud>,
    cell: f64,
    epsg: Option<u32>,
    corrected: bool,
    /// The photogrammetry model and its placement file, for the
    /// difference band (`seafuse grid --model --model-to-utm`).
    model: Option<PathBuf>,
    model_to_utm: Option<PathBuf>,
    out: Option<PathBuf>,
}

struct Built {
    grid: SurfaceGrid,
    epsg: u32,
    notes: Vec<String>,
}

fn build(r: Request) -> Result<Built, Failure> {
    let mut grid = SurfaceGrid::new(r.cell).map_err(|e| Failure::Settings(format!("cell: {e}")))?;
    // The command's own passes over the logs: the same files in the same
    // order, the same corrections, the same swaths (its progress bar hidden).
    let logs = if r.logs.is_empty() {
        Vec::new()
    } else {
        seafuse_cli::survey::log_files(&r.logs).map_err(Failure::Cli)?
    };
    if logs.is_empty() && r.epsg.is_none() {
        return Err(Failure::Settings(
            "sounding files and arrays carry no UTM zone: give epsg".into(),
        ));
    }
    let updates =
        if r.corrected { cli_grid::corrections(&logs).map_err(Failure::Cli)? } else { Vec::new() };
    let track = CorrectionTrack::new(&updates);
    let hidden = Progress::new(true, "", None);
    let zone = cli_grid::grid_logs(&logs, &track, &mut grid, &hidden).map_err(Failure::Cli)?;
    for f in &r.files {
        let c = cloud::read_cloud(f).map_err(Failure::Cloud)?;
        grid.add_cloud(&c)
            .map_err(|e| Failure::Input(format!("{}: {e}", f.display()), f.clone()))?;
    }
    if let Some(c) = &r.points {
        // The wrapper always gives `uncertainty`, so this cannot refuse; kept
        // as an error rather than assumed.
        grid.add_cloud(c).map_err(|e| Failure::Settings(format!("soundings: {e}")))?;
    }
    let epsg = match (zone.and_then(utm_epsg), r.epsg) {
        (Some(a), Some(b)) if a != b => {
            return Err(Failure::Settings(format!(
                "epsg {b} is not the logs' UTM zone (EPSG:{a})"
            )));
        }
        (Some(e), _) | (None, Some(e)) => e,
        (None, None) => {
            let message = "no UTM zone: the logs have no swath; give epsg for sounding files";
            return Err(Failure::Settings(message.into()));
        }
    };
    let mut notes = Vec::new();
    if r.corrected && !logs.is_empty() && track.is_empty() {
        notes.push(format!(
            "the logs have no accepted {REGISTRATION_TOPIC} message: soundings are as navigated"
        ));
    }
    if r.model.is_some() {
        // The command's own placement; its default configuration path is
        // kept so a placement recorded there is found as the command finds it.
        let args = seafuse_cli::survey::ModelArgs {
            model: r.model,
            model_to_utm: r.model_to_utm,
            config: PathBuf::from(DEFAULT_CONFIG),
        };
        let note =
            cli_grid::add_model(&mut grid, &args, track, updates, zone).map_err(Failure::Cli)?;
        notes.extend(note);
    }
    if grid.extent().is_none() {
        return Err(Failure::NoResult("no accepted sounding to grid".into()));
    }
    if let Some(out) = &r.out {
        let failed = |e: &dyn std::fmt::Display| {
            Failure::Input(format!("cannot write {}: {e}", out.display()), out.clone())
        };
        let file = std::fs::File::create(out).map_err(|e| failed(&e))?;
        let mut w = std::io::BufWriter::new(file);
        raster::write_geotiff(&mut w, &grid, epsg).map_err(|e| failed(&e))?;
        std::io::Write::flush(&mut w).map_err(|e| failed(&e))?;
    }
    Ok(Built { grid, epsg, notes })
}

/// The most cells the bands hand back as arrays: five float32 bands of
/// 100 M cells are 2 GB. The extent comes from the soundings, so one far
/// outlier in a file could otherwise ask for more memory than exists (an
/// allocation failure aborts the interpreter); the GeoTIFF written with
/// `out=` goes tile by tile and has no such bound.
const MAX_BAND_CELLS: u64 = 100_000_000;

/// The bands of the GeoTIFF as (rows, columns) float32 arrays, north row
/// first, NaN where a cell has no sounding (the file's nodata value).
fn bands(grid: &SurfaceGrid) -> Result<Vec<(&'static str, Vec<f32>)>, Failure> {
    let Some(e) = grid.extent() else { return Ok(Vec::new()) };
    let cells = e.columns().checked_mul(e.rows()).filter(|n| *n <= MAX_BAND_CELLS);
    let Some(n) = cells.and_then(|n| usize::try_from(n).ok()) else {
        return Err(Failure::Settings(format!(
            "the soundings span {} × {} cells, more than the {MAX_BAND_CELLS} the bands may hold: \
             use a larger cell (a GeoTIFF asked for with out= is written whatever its extent)",
            e.columns(),
            e.rows()
        )));
    };
    let mut out: Vec<(&'static str, Vec<f32>)> =
        ["elevation", "uncertainty", "soundings", "tvu", "order"]
            .map(|b| (b, vec![f32::NAN; n]))
            .into();
    if grid.has_model() {
        out.push(("difference", vec![f32::NAN; n]));
    }
    for (k, j) in (e.j0..=e.j1).rev().enumerate() {
        for (l, i) in (e.i0..=e.i1).enumerate() {
            let Some(c) = grid.cell(i, j) else { continue };
            let values = [
                c.estimate.elevation as f32,
                c.estimate.uncertainty as f32,
                c.estimate.count as f32,
                c.tvu as f32,
                f32::from(raster::order_code(c.order)),
                c.model_difference.map_or(f32::NAN, |d| d as f32),
            ];
            let at = k * e.columns() as usize + l;
            for ((_, band), v) in out.iter_mut().zip(values) {
                if let Some(slot) = band.get_mut(at) {
                    *slot = v;
                }
            }
        }
    }
    Ok(out)
}

/// The native half of `seafuse.grid`: returns (bands, summary).
#[pyfunction]
#[pyo3(signature = (logs, files, points=None, cell=0.25, epsg=None, corrected=true, model=None, model_to_utm=None, out=None))]
#[allow(clippy::too_many_arguments)] // the keywords of the Python call, one each
pub fn grid<'py>(
    py: Python<'py>,
    logs: Vec<PathBuf>,
    files: Vec<PathBuf>,
    points: Option<PyReadonlyArray2<'py, f64>>,
    cell: f64,
    epsg: Option<u32>,
    corrected: bool,
    model: Option<PathBuf>,
    model_to_utm: Option<PathBuf>,
    out: Option<PathBuf>,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let points = match points {
        Some(a) => Some(columns_cloud(py, &a)?),
        None => None,
    };
    let out_name = out.as_ref().map(|p| p.display().to_string());
    let request = Request { logs, files, points, cell, epsg, corrected, model, model_to_utm, out };
    let started = std::time::Instant::now();
    let built = py.detach(|| {
        let b = build(request)?;
        let bands = bands(&b.grid)?;
        Ok((b, bands))
    });
    let (b, bands) = match built {
        Ok(x) => x,
        Err(Failure::Cli(e)) => return Err(errors::from_cli(py, &e)),
        Err(Failure::Input(m, p)) => return Err(errors::input(py, m, &p)),
        Err(Failure::Settings(m)) => return Err(errors::settings(py, m)),
        Err(Failure::NoResult(m)) => return Err(errors::error(py, Kind::NoResult, m, None)),
        Err(Failure::Cloud(e)) => return Err(errors::cloud(py, &e)),
    };
    let seconds = started.elapsed().as_secs_f64();
    let Some(extent) = b.grid.extent() else {
        return Err(errors::error(py, Kind::NoResult, "no accepted sounding to grid".into(), None));
    };
    let shape = [extent.rows() as usize, extent.columns() as usize];
    let arrays = PyDict::new(py);
    for (name, values) in bands {
        arrays.set_item(name, values.into_pyarray(py).reshape(shape)?)?;
    }
    let (cells, orders) = raster::order_fractions(&b.grid);
    let (soundings, skipped) = b.grid.soundings();
    let [left, _] = b.grid.corner(extent.i0, extent.j0);
    let [_, top] = b.grid.corner(extent.i0, extent.j1 + 1);
    // The keys of `seafuse grid --json` (without `ok`), then where the
    // arrays lie: the north-west corner of their first pixel.
    let summary = serde_json::json!({
        "out": out_name,
        "epsg": b.epsg,
        "cell_m": b.grid.cell_m(),
        "columns": extent.columns(),
        "rows": extent.rows(),
        "cells": cells,
        "soundings": soundings,
        "skipped": skipped,
        "grid_bytes": b.grid.bytes(),
        "model_difference": b.grid.has_model(),
        "s44": orders,
        "seconds": seconds,
        "notes": b.notes,
        "top_left": [left, top],
    });
    let json = py.import("json")?;
    let summary = json.call_method1("loads", (summary.to_string(),))?.cast_into::<PyDict>()?;
    Ok((arrays, summary))
}

/// Soundings from numpy: rows of easting, northing, elevation (m, up),
/// uncertainty (1 σ, m) and flags (0 = accepted), as a cloud the core feeds
/// like a sounding file.
fn columns_cloud(py: Python<'_>, a: &PyReadonlyArray2<'_, f64>) -> PyResult<PointCloud> {
    let view = a.as_array();
    // Checked here, so the rows below can be indexed up to 4.
    if view.shape().get(1) != Some(&5) {
        let message = format!("soundings: expected (N, 5) rows, got shape {:?}", view.shape());
        return Err(errors::settings(py, message));
    }
    let mut c =
        PointCloud::from_positions(view.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect());
    let column = |k: usize| view.column(k).to_vec();
    let set = |c: &mut PointCloud, name: &str, kind: ScalarKind, k: usize| {
        c.set_attribute(name, kind, column(k)).map_err(|e| errors::cloud(py, &e))
    };
    set(&mut c, "uncertainty", ScalarKind::F32, 3)?;
    set(&mut c, "flags", ScalarKind::U16, 4)?;
    Ok(c)
}
