//! The demo survey coloured from photographs, as the survey this project
//! automates first got it to work: photographs rendered from the
//! photogrammetry model at known poses, their cameras exported in the
//! model's local frame. `seafuse colour` is given no placement, so it
//! places the model (and the cameras with it) by registering the demo's
//! soundings, and `seafuse report --coloured` shows the result.

use seafuse_core::cloud;
use seafuse_core::colour::camera::grid_rotation;
use seafuse_sim::photos::divers::{DiverPlan, write_photographs};
use serde_json::Value;
use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

fn seafuse(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_seafuse")).args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The model's colours and positions averaged over cells of `cell` (model
/// units), with the model's point-to-point colour jitter averaged out.
struct Cells {
    cell: f64,
    mean: HashMap<[i64; 3], ([f64; 3], [f64; 3])>,
}

impl Cells {
    fn new(points: &[[f64; 3]], colours: &[[u8; 3]], cell: f64) -> Self {
        let mut sums: HashMap<[i64; 3], ([f64; 3], [f64; 3], f64)> = HashMap::new();
        for (p, c) in points.iter().zip(colours) {
            let e = sums.entry(p.map(|v| (v / cell).floor() as i64)).or_default();
            for k in 0..3 {
                e.0[k] += p[k];
                e.1[k] += f64::from(c[k]);
            }
            e.2 += 1.0;
        }
        let mean = sums.into_iter().map(|(k, (p, c, n))| (k, (p.map(|v| v / n), c.map(|v| v / n))));
        Cells { cell, mean: mean.collect() }
    }

    /// What a sounding at `q` should look like: the colour of the cell,
    /// among `q`'s and its neighbours, whose mean point is nearest to `q`
    /// (a sounding lies a few centimetres off the surface, in its own cell
    /// or the next), if that point is within one cell.
    fn colour_at(&self, q: [f64; 3]) -> Option<[f64; 3]> {
        let at = q.map(|v| (v / self.cell).floor() as i64);
        let mut best: Option<(f64, [f64; 3])> = None;
        for d in 0..27i64 {
            let key = [at[0] + d % 3 - 1, at[1] + d / 3 % 3 - 1, at[2] + d / 9 - 1];
            if let Some((p, c)) = self.mean.get(&key) {
                let r2: f64 = (0..3).map(|k| (p[k] - q[k]).powi(2)).sum();
                if best.is_none_or(|(b, _)| r2 < b) {
                    best = Some((r2, *c));
                }
            }
        }
        best.filter(|(r2, _)| *r2 <= self.cell * self.cell).map(|(_, c)| c)
    }
}

#[test]
fn the_demo_survey_is_coloured_from_photographs_placed_by_registration() {
    let tmp = tempfile::tempdir().unwrap();
    let demo = tmp.path().join("demo");
    let (ok, stdout, stderr) = seafuse(&["demo", "--json", "--out", s(&demo)]);
    assert!(ok, "{stderr}");
    let demo_json: Value = serde_json::from_str(&stdout).unwrap();
    let log = demo_json["processed_log"].as_str().unwrap().to_string();

    // The divers' photographs, rendered from the model in its own frame.
    let model = cloud::read_cloud(&demo.join("photogrammetry.ply")).unwrap();
    let colours = model.colours.clone().unwrap();
    let true_placement = seafuse_cli::survey::read_matrix(&demo.join("model_to_utm.txt")).unwrap();
    let (to_metres, _) = grid_rotation(&true_placement).unwrap();
    let per_metre = 1.0 / to_metres;
    let divers = tmp.path().join("divers");
    let plan = DiverPlan::for_scale(per_metre);
    let cameras =
        write_photographs(&divers, &model.positions, &colours, &plan, 0.02 * per_metre).unwrap();
    assert!(cameras.len() > 50, "{} cameras", cameras.len());

    let coloured = tmp.path().join("coloured.ply");
    let (ok, stdout, stderr) = seafuse(&[
        "colour",
        "--cameras",
        s(&divers.join("cameras.xml")),
        "--images",
        s(&divers.join("photos")),
        "--model",
        s(&demo.join("photogrammetry.ply")),
        "--soundings",
        &log,
        "--out",
        s(&coloured),
        "--json",
    ]);
    assert!(ok, "{stderr}");
    eprintln!("{stdout}");
    let v: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert!(v["placement"].as_str().unwrap().contains("registration"), "{stdout}");
    let placed: [[f64; 4]; 4] = serde_json::from_value(v["model_to_utm"].clone()).unwrap();
    // Registration found the placement the simulator used (with the UTM
    // scale factor it cannot fit) to a centimetre, over the whole model.
    let (lo, hi) =
        model.positions.iter().fold(([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]), |(lo, hi), p| {
            ([0, 1, 2].map(|k| lo[k].min(p[k])), [0, 1, 2].map(|k| hi[k].max(p[k])))
        });
    let off = (0..8)
        .map(|c| {
            let corner = [0, 1, 2].map(|k| if c >> k & 1 == 1 { hi[k] } else { lo[k] });
            let a = seafuse_core::transform::apply(&placed, corner);
            let b = seafuse_core::transform::apply(&true_placement, corner);
            (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
        })
        .fold(0.0, f64::max);
    eprintln!("registration placed the model's corners within {off:.4} m of the simulator's");
    assert!(off < 0.02, "placed {off:.4} m from the true placement at a corner of the model");

    // Each coloured sounding against the model's colour where registration put it.
    let out = cloud::read_cloud(&coloured).unwrap();
    let views = out.attribute("views").unwrap();
    let got = out.colours.as_ref().unwrap();
    let cell = 0.05 * per_metre;
    let cells = Cells::new(&model.positions, &colours, cell);
    let from_utm = seafuse_core::transform::inverse(&placed).unwrap();
    let (mut sum, mut baseline, mut n) = (0.0, 0.0, 0usize);
    let mean_model = {
        let m = colours.iter().fold([0.0; 3], |a, c| [0, 1, 2].map(|k| a[k] + f64::from(c[k])));
        m.map(|v| v / colours.len() as f64)
    };
    for ((p, c), views) in out.positions.iter().zip(got).zip(&views.values) {
        if *views == 0.0 {
            continue;
        }
        let q = seafuse_core::transform::apply(&from_utm, *p);
        let Some(want) = cells.colour_at(q) else { continue };
        sum += (0..3).map(|k| (f64::from(c[k]) - want[k]).powi(2)).sum::<f64>() / 3.0;
        baseline += (0..3).map(|k| (mean_model[k] - want[k]).powi(2)).sum::<f64>() / 3.0;
        n += 1;
    }
    let coloured_count = v["coverage"]["coloured"].as_u64().unwrap() as usize;
    assert!(n > 50_000 && n * 10 > coloured_count * 8, "{n} of {coloured_count} compared");
    let (rmse, flat) = ((sum / n as f64).sqrt(), (baseline / n as f64).sqrt());
    eprintln!("RGB RMSE {rmse:.2} over {n} soundings; one flat colour would give {flat:.2}");
    // The model's colours jitter by ±12 point to point, so a few units of
    // error remain however well the views are placed.
    assert!(rmse < 12.0 && rmse < 0.5 * flat, "RMSE {rmse:.2}, flat {flat:.2}");

    // The report shows them.
    let report = tmp.path().join("report");
    let (ok, _, stderr) = seafuse(&[
        "report",
        &log,
        "--model",
        s(&demo.join("photogrammetry.ply")),
        "--model-to-utm",
        s(&demo.join("model_to_utm.txt")),
        "--coloured",
        s(&coloured),
        "--out",
        s(&report),
    ]);
    assert!(ok, "{stderr}");
    let html = std::fs::read_to_string(report.join("report.html")).unwrap();
    assert!(html.contains("Colour from the photographs"));
    assert_eq!(html.matches("<img alt=\"from ").count(), 2);
    let numbers: Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("report.json")).unwrap())
            .unwrap();
    assert_eq!(numbers["colour"]["coloured"].as_u64().unwrap() as usize, coloured_count);
    if let Ok(dir) = std::env::var("SEAFUSE_COLOUR_DEMO_OUT") {
        // For a person to look at: the report and the coloured cloud.
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::copy(report.join("report.html"), Path::new(&dir).join("report.html")).unwrap();
        std::fs::copy(&coloured, Path::new(&dir).join("coloured.ply")).unwrap();
    }

    // A file that is not `seafuse colour`'s output is refused by name.
    let (ok, _, stderr) = seafuse(&[
        "report",
        &log,
        "--model",
        s(&demo.join("photogrammetry.ply")),
        "--coloured",
        s(&demo.join("fused.ply")),
        "--out",
        s(&report),
    ]);
    assert!(!ok && stderr.contains("fused.ply") && stderr.contains("views"), "{stderr}");
}
