//! `seafuse report LOG.mcap --out DIR`: one self-contained HTML page
//! (`DIR/report.html`, pictures inline) and the same numbers as JSON
//! (`DIR/report.json`) for what the surveyors take home.
//!
//! The registration numbers (fitness, inlier RMSE, RMSE, mean and standard
//! deviation of the distance) are those of one registration of all accepted
//! soundings against the model, computed by the same function as
//! `seafuse register` (`survey::register_clouds`), so exporting the
//! accepted soundings and running `seafuse register` on them gives the same
//! numbers. Distances to the model in the pictures, the histogram, the
//! change map and the coverage use the soundings as the log corrected them
//! (`/registration/correction`), or as navigated when it has none (the page
//! says which).

use crate::figures::{self, Chart, MapFigure, Raster};
use crate::report_tally::{Extent, HISTOGRAM, MeanGrid, Tally, extent_of};
use crate::spill::Spill;
use crate::survey::{self, ModelArgs, SoundingsKind};
use crate::{export, pass};
use anyhow::Context;
use seafuse_core::change::{ChangeGrid, ChangeParams, ChangeSummary};
use seafuse_core::cloud::PointCloud;
use seafuse_core::coverage::{CoverageGrid, CoverageParams, CoverageSummary};
use seafuse_core::grid::SurfaceGrid;
use seafuse_core::onboard::timeline::CorrectionTrack;
use seafuse_core::registration::transform_point;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The processed log (MCAP): its file, its files when it rotated (any
    /// order), or its directory.
    #[arg(required = true)]
    pub log: Vec<PathBuf>,
    /// Directory for report.html and report.json (created).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Coverage grid cell, metres.
    #[arg(long, default_value_t = CoverageParams::default().cell_m)]
    pub coverage_cell: f64,
    /// Print where the report went as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Soundings a coverage cell needs.
    #[arg(long, default_value_t = CoverageParams::default().min_soundings)]
    pub min_soundings: u32,
    /// Soundings coloured from photographs (the output of `seafuse
    /// colour`): their coverage and two views of them join the report.
    #[arg(long)]
    pub coloured: Option<PathBuf>,
}

pub use crate::report_tally::FLAG_NAMES;

#[derive(Debug, Serialize)]
pub struct RegistrationNumbers {
    pub fitness: f64,
    pub inlier_rmse: f64,
    pub rmse: f64,
    pub mean_distance: f64,
    pub std_distance: f64,
    pub correspondences: usize,
    pub overlapping: usize,
    pub threshold: f64,
    pub converged: bool,
    pub transform: [[f64; 4]; 4],
}

#[derive(Debug, Serialize)]
pub struct FusionNumbers {
    /// Accepted soundings within the fusion distance of the model.
    pub matched: usize,
    pub signed_mean: f64,
    pub signed_std: f64,
    pub signed_median: f64,
    pub coloured: usize,
}

#[derive(Debug, Serialize)]
pub struct ReportNumbers {
    pub log: String,
    pub model: String,
    pub placement: String,
    pub epsg: Option<u32>,
    pub notes: Vec<String>,
    pub pings: usize,
    pub soundings: usize,
    pub accepted: usize,
    pub accepted_fraction: f64,
    /// Fraction of all soundings each filter flagged (a sounding may carry several).
    pub flagged_fraction: Vec<(String, f64)>,
    pub corrections: usize,
    pub corrections_accepted: usize,
    pub corrected_soundings: usize,
    pub registration: Result<RegistrationNumbers, String>,
    pub fusion: FusionNumbers,
    pub coverage: CoverageSummary,
    pub change: ChangeSummary,
    /// The last modem summary the service logged (`/health/modem`): what
    /// the operator saw on board at the end, change included.
    pub onboard: Option<seafuse_core::modem::ModemStatus>,
    /// IHO S-44 orders over the gridded surface (`report_grid.rs`).
    pub survey_order: crate::report_grid::SurveyOrder,
    /// The soundings coloured from photographs, with `--coloured`.
    pub colour: Option<crate::report_colour::ColourNumbers>,
}

/// What the first swath pass learns: the survey's size, where its
/// accepted soundings lie (the depth map's extent), the chart's time origin
/// and centre, and the sample that registration takes.
struct Scan {
    pings: usize,
    t0: Option<i64>,
    centre: [f64; 3],
    accepted_extent: [f64; 4],
    accepted: pass::Thinned,
}

fn scan(logs: &[PathBuf], track: &CorrectionTrack) -> anyhow::Result<(Scan, Option<i8>)> {
    let (mut pings, mut t0, mut sum, mut every50) = (0usize, None, [0.0; 3], 0.0);
    let mut extent = Extent::default();
    let mut accepted = pass::Thinned::new(export::REGISTRATION_SAMPLE);
    let zone = pass::for_each_batch(logs, |batch| {
        for w in batch {
            t0.get_or_insert(w.time_utc_ns);
            // Every 50th ping's position: the chart's centre.
            if pings.is_multiple_of(50) {
                let p = &w.pose;
                sum = [sum[0] + p.easting, sum[1] + p.northing, sum[2] - p.depth];
                every50 += 1.0;
            }
            pings += 1;
            let correction = track.smoothed_at(w.time_utc_ns);
            for x in w.soundings.iter().filter(|x| x.flags.accepted()) {
                let raw = [x.easting, x.northing, -x.depth];
                accepted.add(raw);
                let p = correction.map_or(raw, |t| transform_point(&t, raw));
                extent.add([p[0], p[1]]);
            }
        }
        Ok(())
    })?;
    let centre = sum.map(|v| v / f64::max(every50, 1.0));
    let accepted_extent = extent.rounded();
    Ok((Scan { pings, t0, centre, accepted_extent, accepted }, zone))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let progress = crate::progress::Progress::new(args.json, "report: reading the log", None);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let logs = survey::log_files(&args.log)?;
    // Read first: a wrong file is refused before the long passes over the log.
    let colour = args.coloured.as_deref().map(crate::report_colour::section).transpose()?;
    let corrections = pass::read_corrections(&logs)?;
    let track = &corrections.track;
    let file = survey::read_model(&args.model)?
        .context("no photogrammetry model: give --model (or a --config with registration.model)")?;
    let (scan, zone) = scan(&logs, track)?;
    let accepted_cloud = PointCloud::from_positions(scan.accepted.points.clone());
    let model = survey::place_model(file, &accepted_cloud)?;
    let fusion = survey::fusion_model(&model)?;
    let mut notes = vec![format!("Model {}: {}.", model.path.display(), model.placement)];
    if track.is_empty() {
        notes.push(format!(
            "The log has no accepted {} message: the soundings are shown as navigated (uncorrected), so navigation drift shows in the distances and the change map as well as real change.",
            survey::CORRECTION_TOPIC
        ));
    }
    if !scan.accepted.is_whole() {
        notes.push(format!(
            "Registration took {} of the {} accepted soundings (evenly thinned in log order), not all of them.",
            scan.accepted.points.len(),
            scan.accepted.seen()
        ));
    }

    // Registration: the same call `seafuse register` makes, on the same cloud an export gives.
    let registration = match &model.registration {
        Some(r) => Ok(r.clone()),
        None => {
            survey::register_clouds(&model.cloud, &accepted_cloud).map_err(|e| format!("{e:#}"))
        }
    };
    drop(accepted_cloud);
    drop(scan.accepted);
    let registration = registration.map(|r| RegistrationNumbers {
        fitness: r.metrics.fitness,
        inlier_rmse: r.metrics.inlier_rmse,
        rmse: r.metrics.rmse,
        mean_distance: r.metrics.mean_distance,
        std_distance: r.metrics.std_distance,
        correspondences: r.metrics.correspondences,
        overlapping: r.metrics.overlapping,
        threshold: r.metrics.threshold,
        converged: r.converged,
        transform: r.transform,
    });

    // Coverage and change in the model frame, the pictures' grids, the
    // distances: one pass over the fused soundings.
    let model_xy: Vec<[f64; 2]> = model.cloud.positions.iter().map(|p| [p[0], p[1]]).collect();
    let cov_params =
        CoverageParams { cell_m: args.coverage_cell, min_soundings: args.min_soundings };
    let model_extent = extent_of(model.cloud.positions.iter().map(|p| {
        let q = transform_point(&model.to_utm, *p);
        [q[0], q[1]]
    }));
    let mut tally = Tally {
        soundings: 0,
        accepted: 0,
        corrected: 0,
        flagged: [0; 9],
        coloured: 0,
        coverage: CoverageGrid::from_model(&model_xy, cov_params)?,
        change: ChangeGrid::new(ChangeParams::default())?,
        signed: Spill::create(&args.out.join("report.distances.tmp"))?,
        bins: vec![0; HISTOGRAM.2],
        outside: 0,
        depth: MeanGrid::new(scan.accepted_extent),
        distance: MeanGrid::new(model_extent),
        from_utm: model.from_utm,
        surface: SurfaceGrid::new(crate::report_grid::REPORT_CELL_M)?,
    };
    drop(model_xy);
    let pair = Some((&model, &fusion));
    pass::for_each_batch(&logs, |batch| {
        let fused = survey::fuse_swaths(batch, track, pair, SoundingsKind::Corrected, false);
        tally.add(&fused)
    })?;
    let n = tally.soundings;
    let matched = tally.signed.len() as usize;
    let (signed_mean, signed_std, signed_median) = tally.signed.stats()?;
    let flagged_fraction = FLAG_NAMES
        .iter()
        .zip(tally.flagged)
        .map(|((name, _), k)| (name.to_string(), if n == 0 { 0.0 } else { k as f64 / n as f64 }))
        .collect();
    let accepted = tally.accepted;
    let survey_order = crate::report_grid::survey_order(&tally.surface);
    let numbers = ReportNumbers {
        log: logs.iter().map(|l| l.display().to_string()).collect::<Vec<_>>().join(" "),
        model: model.path.display().to_string(),
        placement: model.placement.clone(),
        epsg: zone.and_then(seafuse_core::sounding::utm_epsg),
        notes,
        pings: scan.pings,
        soundings: n,
        accepted,
        accepted_fraction: if n == 0 { 0.0 } else { accepted as f64 / n as f64 },
        flagged_fraction,
        corrections: corrections.corrections.len(),
        corrections_accepted: track.len(),
        corrected_soundings: tally.corrected,
        registration,
        fusion: FusionNumbers {
            matched,
            signed_mean,
            signed_std,
            signed_median,
            coloured: tally.coloured,
        },
        coverage: tally.coverage.summary(),
        change: tally.change.summary(),
        onboard: corrections.last_modem,
        survey_order,
        colour: colour.as_ref().map(|(n, _)| n.clone()),
    };

    // Pictures.
    let mut figs = vec![
        depth_map(&tally.depth),
        distance_map(&tally.distance),
        coverage_map(&tally.coverage, &numbers.coverage),
        change_map(&tally.change, &tally.coverage),
        correction_chart(scan.t0, scan.centre, &corrections),
        histogram(&tally, matched, signed_mean),
    ];
    figs.extend(crate::report_grid::figures(&tally.surface, &numbers.survey_order));
    figs.extend(colour.map(|(_, html)| html));

    let html = page(&numbers, &figs, &tally.coverage.map(100));
    let html_path = args.out.join("report.html");
    std::fs::write(&html_path, html)
        .with_context(|| format!("cannot write {}", html_path.display()))?;
    let json_path = args.out.join("report.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&numbers)? + "\n")
        .with_context(|| format!("cannot write {}", json_path.display()))?;
    progress.finish();
    if args.json {
        let v = serde_json::json!({"ok": true, "html": html_path, "json": json_path});
        println!("{v}");
    } else {
        eprintln!("seafuse report: {} and {}", html_path.display(), json_path.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn raster_of(nx: usize, ny: usize, values: &[f64], colour: impl Fn(f64) -> [u8; 3]) -> Raster {
    let mut r = Raster::new(nx, ny, [255, 255, 255]);
    for j in 0..ny {
        for i in 0..nx {
            if let Some(v) = values.get(j * nx + i).filter(|v| v.is_finite()) {
                r.set(i, ny - 1 - j, colour(*v));
            }
        }
    }
    r
}

fn depth_map(grid: &MeanGrid) -> String {
    let (nx, ny, extent, depth) = (grid.nx, grid.ny, grid.extent, grid.mean());
    let mut d: Vec<f64> = depth.iter().copied().filter(|v| v.is_finite()).collect();
    d.sort_by(f64::total_cmp);
    let lo = d.get(d.len() / 100).copied().unwrap_or(0.0);
    let hi = d.get(d.len().saturating_sub(1 + d.len() / 100)).copied().unwrap_or(1.0).max(lo + 0.1);
    // Shallow is bright: the wreck stands out of the seabed.
    let raster = raster_of(nx, ny, &depth, |v| figures::sequential(1.0 - (v - lo) / (hi - lo)));
    let x_label = format!("easting − {:.0} m", extent[0]);
    let y_label = format!("northing − {:.0} m", extent[1]);
    MapFigure {
        title: "Plan view: depth of accepted soundings",
        raster: &raster,
        extent,
        axis_label: (&x_label, &y_label),
        bar: Some((|t| figures::sequential(1.0 - t), lo, hi, "depth, m")),
        legend: Vec::new(),
        markers: Vec::new(),
        boxes: Vec::new(),
    }
    .svg()
}

const DISTANCE_RANGE_M: f64 = 0.3;

fn distance_map(grid: &MeanGrid) -> String {
    let (nx, ny, extent, mean) = (grid.nx, grid.ny, grid.extent, grid.mean());
    let r = DISTANCE_RANGE_M;
    let raster = raster_of(nx, ny, &mean, |v| figures::diverging((v + r) / (2.0 * r)));
    let x_label = format!("easting − {:.0} m", extent[0]);
    let y_label = format!("northing − {:.0} m", extent[1]);
    MapFigure {
        title: "Plan view: signed distance of soundings to the model (red above, blue below)",
        raster: &raster,
        extent,
        axis_label: (&x_label, &y_label),
        bar: Some((figures::diverging, -r, r, "distance, m")),
        legend: Vec::new(),
        markers: Vec::new(),
        boxes: Vec::new(),
    }
    .svg()
}

const OUTSIDE: [u8; 3] = [235, 235, 235];
const UNCOVERED: [u8; 3] = [215, 48, 39];

fn coverage_map(grid: &CoverageGrid, summary: &CoverageSummary) -> String {
    let f = &grid.footprint;
    let mut raster = Raster::new(f.nx, f.ny, OUTSIDE);
    let n = f64::from(grid.params.min_soundings.max(1));
    for j in 0..f.ny {
        for i in 0..f.nx {
            if !f.is_inside(j * f.nx + i) {
                continue;
            }
            let c = f64::from(grid.count(i, j).unwrap_or(0));
            let colour = if c < n {
                UNCOVERED
            } else {
                figures::sequential(((c / n).log10() / 1.5).min(1.0))
            };
            raster.set(i, f.ny - 1 - j, colour);
        }
    }
    let extent = [
        f.origin[0],
        f.origin[1],
        f.origin[0] + f.nx as f64 * f.cell_m,
        f.origin[1] + f.ny as f64 * f.cell_m,
    ];
    let (mut markers, mut boxes) = (Vec::new(), Vec::new());
    if let Some(g) = &summary.largest_gap {
        markers.push((g.centre, format!("largest gap {:.1} m²", g.area_m2)));
        boxes.push(g.bounds);
    }
    let title = format!(
        "Coverage of the model footprint: {:.1} % at ≥ {} soundings per {} m cell",
        100.0 * summary.covered_fraction,
        summary.min_soundings,
        summary.cell_m
    );
    let legend = vec![
        (OUTSIDE, "outside the model".to_string()),
        (UNCOVERED, format!("< {} soundings", summary.min_soundings)),
        (figures::sequential(0.0), format!("{} soundings", summary.min_soundings)),
        (figures::sequential(1.0), format!("≥ {:.0} soundings", n * 31.6)),
    ];
    MapFigure {
        title: &title,
        raster: &raster,
        extent,
        axis_label: ("x (model frame), m", "y (model frame), m"),
        bar: None,
        legend,
        markers,
        boxes,
    }
    .svg()
}

fn change_map(change: &ChangeGrid, coverage: &CoverageGrid) -> String {
    let f = &coverage.footprint;
    let cells = change.cells();
    let cell = ChangeParams::default().cell_m;
    let extent = [
        f.origin[0],
        f.origin[1],
        f.origin[0] + f.nx as f64 * f.cell_m,
        f.origin[1] + f.ny as f64 * f.cell_m,
    ];
    let nx = ((extent[2] - extent[0]) / cell).ceil() as usize;
    let ny = ((extent[3] - extent[1]) / cell).ceil() as usize;
    let mut raster = Raster::new(nx.max(1), ny.max(1), OUTSIDE);
    for c in &cells {
        let i = ((c.centre[0] - extent[0]) / cell).floor();
        let j = ((c.centre[1] - extent[1]) / cell).floor();
        if i < 0.0 || j < 0.0 {
            continue;
        }
        let colour = if !c.changed {
            [255, 255, 255]
        } else if c.mean_m > 0.0 {
            [178, 24, 43]
        } else {
            [33, 102, 172]
        };
        raster.set(i as usize, ny.saturating_sub(1 + j as usize), colour);
    }
    let legend = vec![
        (OUTSIDE, "not judged".to_string()),
        ([255, 255, 255], "within uncertainty".to_string()),
        ([178, 24, 43], "above the model".to_string()),
        ([33, 102, 172], "below the model".to_string()),
    ];
    MapFigure {
        title: "Change since the photogrammetry survey: |mean distance| > 2 × combined uncertainty",
        raster: &raster,
        extent,
        axis_label: ("x (model frame), m", "y (model frame), m"),
        bar: None,
        legend,
        markers: Vec::new(),
        boxes: Vec::new(),
    }
    .svg()
}

fn correction_chart(t0: Option<i64>, centre: [f64; 3], survey: &pass::Corrections) -> String {
    let t0 = t0.unwrap_or(0);
    let mut series: Vec<(String, [u8; 3], Vec<[f64; 2]>)> = vec![
        ("east".into(), [33, 102, 172], Vec::new()),
        ("north".into(), [178, 24, 43], Vec::new()),
        ("up".into(), [60, 140, 60], Vec::new()),
    ];
    for c in survey.corrections.iter().filter(|c| c.accepted) {
        // Corrections map raw UTM to corrected UTM (`survey` module doc).
        let moved = transform_point(&c.transform, centre);
        let t = (c.time_utc_ns - t0) as f64 * 1e-9 / 60.0;
        for (k, s) in series.iter_mut().enumerate() {
            s.2.push([t, moved[k] - centre[k]]);
        }
    }
    let title = if survey.track.is_empty() {
        "Navigation correction over time: no accepted correction in this log".to_string()
    } else {
        format!(
            "Navigation correction over time ({} accepted updates), at the survey centre",
            survey.track.len()
        )
    };
    Chart {
        title: &title,
        x_label: "minutes since the first ping",
        y_label: "correction, m",
        series,
        bars: Vec::new(),
        vlines: Vec::new(),
    }
    .svg()
}

fn histogram(tally: &Tally, matched: usize, mean: f64) -> String {
    let (lo, hi, bins) = HISTOGRAM;
    let w = (hi - lo) / bins as f64;
    let bars =
        tally.bins.iter().enumerate().map(|(k, &c)| [lo + k as f64 * w, w, c as f64]).collect();
    let title = format!(
        "Signed distance of accepted soundings to the model ({} soundings, {} outside ±0.5 m)",
        matched, tally.outside
    );
    let vlines =
        if mean.is_finite() { vec![(mean, format!("mean {mean:+.3} m"))] } else { Vec::new() };
    Chart {
        title: &title,
        x_label: "distance, m (positive = above the model)",
        y_label: "soundings",
        series: Vec::new(),
        bars,
        vlines,
    }
    .svg()
}

fn f4(v: f64) -> String {
    if v.is_finite() { format!("{v:.4}") } else { "–".to_string() }
}

fn page(n: &ReportNumbers, figs: &[String], map: &[String]) -> String {
    let esc = figures::esc;
    let mut h = String::new();
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>seafuse report</title><style>");
    h.push_str("body{font-family:sans-serif;margin:24px;color:#222;max-width:1300px}h1{margin-bottom:4px}table{border-collapse:collapse;margin:8px 0 18px}td,th{border:1px solid #ccc;padding:4px 10px;text-align:left}td.n{text-align:right;font-variant-numeric:tabular-nums}th{background:#f0f0f0}.grid{display:flex;flex-wrap:wrap;gap:18px}.note{background:#fff6d5;border:1px solid #e0c060;padding:6px 10px;margin:4px 0}pre{font-size:10px;line-height:10px;background:#f7f7f7;padding:6px;display:inline-block}");
    h.push_str("</style></head><body>\n");
    let _ = write!(
        h,
        "<h1>seafuse survey report</h1><p>Log <code>{}</code>, model <code>{}</code>, CRS EPSG:{}</p>",
        esc(&n.log),
        esc(&n.model),
        n.epsg.map_or("unknown".into(), |e| e.to_string())
    );
    for note in &n.notes {
        let _ = write!(h, "<div class=\"note\">{}</div>", esc(note));
    }
    h.push_str(
        "<div class=\"grid\"><div><h2>Registration (as <code>seafuse register</code>)</h2><table>",
    );
    match &n.registration {
        Ok(r) => {
            for (k, v) in [
                ("fitness", f4(r.fitness)),
                ("inlier RMSE, m", f4(r.inlier_rmse)),
                ("RMSE, m", f4(r.rmse)),
                ("mean distance, m", f4(r.mean_distance)),
                ("std distance, m", f4(r.std_distance)),
                ("correspondences", r.correspondences.to_string()),
                ("soundings over the model", r.overlapping.to_string()),
                ("correspondence threshold, m", f4(r.threshold)),
                ("converged", r.converged.to_string()),
            ] {
                let _ = write!(h, "<tr><th>{k}</th><td class=\"n\">{v}</td></tr>");
            }
        }
        Err(e) => {
            let _ = write!(h, "<tr><th>failed</th><td>{}</td></tr>", esc(e));
        }
    }
    h.push_str("</table></div><div><h2>Soundings</h2><table>");
    for (k, v) in [
        ("pings", n.pings.to_string()),
        ("soundings", n.soundings.to_string()),
        ("accepted", format!("{} ({:.2} %)", n.accepted, 100.0 * n.accepted_fraction)),
        (
            "corrections in the log (accepted)",
            format!("{} ({})", n.corrections, n.corrections_accepted),
        ),
        ("corrected soundings", n.corrected_soundings.to_string()),
        ("matched to the model (accepted)", n.fusion.matched.to_string()),
        ("signed distance mean, m", f4(n.fusion.signed_mean)),
        ("signed distance std, m", f4(n.fusion.signed_std)),
        ("signed distance median, m", f4(n.fusion.signed_median)),
    ] {
        let _ = write!(h, "<tr><th>{k}</th><td class=\"n\">{v}</td></tr>");
    }
    h.push_str("</table></div><div><h2>Flagged, per filter</h2><table><tr><th>filter</th><th>fraction of soundings</th></tr>");
    for (k, v) in &n.flagged_fraction {
        let _ = write!(h, "<tr><td>{k}</td><td class=\"n\">{:.3} %</td></tr>", 100.0 * v);
    }
    h.push_str("</table></div><div><h2>Coverage and change</h2><table>");
    let c = &n.coverage;
    let gap = c.largest_gap.map_or("none".to_string(), |g| {
        format!("{:.1} m² at ({:.1}, {:.1}) m", g.area_m2, g.centre[0], g.centre[1])
    });
    let ch = &n.change;
    for (k, v) in [
        ("footprint, m²", format!("{:.1}", c.footprint_area_m2)),
        (
            "covered",
            format!(
                "{:.1} % (≥ {} per {} m cell)",
                100.0 * c.covered_fraction,
                c.min_soundings,
                c.cell_m
            ),
        ),
        ("uncovered patches", c.gaps.to_string()),
        ("largest uncovered patch", gap),
        ("change cells judged", format!("{} of {} m", ch.cells, ch.cell_m)),
        (
            "changed",
            format!(
                "{} cells, {:.2} m² ({} above, {} below)",
                ch.changed_cells, ch.changed_area_m2, ch.changed_above, ch.changed_below
            ),
        ),
        ("largest change, m", ch.largest_change_m.map_or("–".into(), |v| format!("{v:+.3}"))),
        ("on board, last modem summary", onboard_line(n.onboard.as_ref())),
    ] {
        let _ = write!(h, "<tr><th>{k}</th><td class=\"n\">{}</td></tr>", esc(&v));
    }
    h.push_str("</table></div></div>\n<div class=\"grid\">");
    for f in figs {
        let _ = write!(h, "<div>{f}</div>");
    }
    h.push_str("</div><h2>Coverage map (as <code>seafuse health</code> shows it)</h2><pre>");
    for l in map {
        h.push_str(&esc(l));
        h.push('\n');
    }
    h.push_str("</pre><p>Written by seafuse ");
    h.push_str(env!("CARGO_PKG_VERSION"));
    h.push_str(".</p></body></html>\n");
    h
}

/// What the vehicle reported live (the modem summary's coverage and change).
fn onboard_line(m: Option<&seafuse_core::modem::ModemStatus>) -> String {
    use seafuse_core::modem::{from_i16, from_u16};
    let Some(m) = m else { return "no /health/modem summary in the log".into() };
    let covered = from_u16(m.covered_permille, 1e-3)
        .map_or("coverage unknown".into(), |c| format!("{:.1} % covered", 100.0 * c));
    let change = match (from_i16(m.mean_distance_mm, 1e-3), from_u16(m.changed_cells, 1.0)) {
        (Some(d), Some(c)) => format!("mean distance {d:+.3} m, {c} changed cells"),
        _ => "change unknown (no on-board correction yet)".into(),
    };
    format!("{covered}; {change}")
}
