//! Where a registration's systematic error comes from: the signed error of
//! `register()` per axis, beside what one Gauss-Newton step of the polish's
//! least squares takes from the truth itself, split by the kind of surface
//! each sounding is matched on. At the truth every sounding lies on the
//! scene's surface (at zero range noise), so a step away from it is the
//! model surface's representation, not the soundings.
//!
//! cargo run --release -p seafuse-core --example register_bias -- [SEED ...] [--yaw-180 SEED ...]
//!     [--range-noise M] [--noise-seed K ...] [--model-noise M] [--model-spacing M] [--voxel M]
//!     [--modes centroids,raw,oracle,wide,plane,lever] [--no-register]
//!
//! Per seed and noise draw: the observed error (rotation vector, degrees;
//! displacement at the wreck in the model frame, mm), then the step from the
//! truth, in total and per group of matches (by the matched normal's
//! inclination and the voxel's curvature; the groups add up to the total),
//! for each way of matching:
//! - `centroids`: nearest fine centroid within two voxels (the polish's);
//! - `raw`: nearest raw model point, its fine voxel's normal;
//! - `oracle`: the centroid nearest the sounding before its range noise,
//!   with the same gate there: what noise does through the matching alone;
//! - `wide`: nearest centroid within four voxels: what the gate cuts;
//! - `plane`: the gate on the point-to-plane residual (two voxels) instead
//!   of on the distance to the centroid (the match itself within four);
//! - `lever`: the polish's matching and residual, but each sounding's lever
//!   arm for the rotation taken where it lay before its range noise: what
//!   the noise's component along the surface, correlated with its component
//!   across it, does to the rotation (errors in variables).
//!
//! With noise seeds, the means at the end are over every scene and draw.

use nalgebra::{Matrix6, Vector3, Vector6};
use seafuse_core::registration::kdtree::Tree;
use seafuse_core::registration::voxel::{VoxelGrid, voxel_of};
use seafuse_core::registration::{self, Params, PreparedModel};
use seafuse_sim::testscene::{self, Scene, SceneParams};

const GATE_VOXELS: f64 = 2.0;
const GROUPS: [&str; 6] = [
    "flat planar",
    "flat curved",
    "sloped planar",
    "sloped curved",
    "steep planar",
    "steep curved",
];

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Centroids,
    Raw,
    Oracle,
    Wide,
    Plane,
    Lever,
}

impl Mode {
    fn parse(s: &str) -> Result<Self, String> {
        Ok(match s {
            "centroids" => Mode::Centroids,
            "raw" => Mode::Raw,
            "oracle" => Mode::Oracle,
            "wide" => Mode::Wide,
            "plane" => Mode::Plane,
            "lever" => Mode::Lever,
            _ => return Err(format!("unknown mode {s}")),
        })
    }
    fn name(self) -> &'static str {
        match self {
            Mode::Centroids => "centroids",
            Mode::Raw => "raw model",
            Mode::Oracle => "oracle",
            Mode::Wide => "wide gate",
            Mode::Plane => "plane gate",
            Mode::Lever => "lever",
        }
    }
}

fn group(n: &[f32; 3], curvature: f32) -> usize {
    let nz = n[2].abs();
    let incl = if nz > 0.95 {
        0
    } else if nz > 0.5 {
        1
    } else {
        2
    };
    2 * incl + usize::from(curvature > 0.01)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut seeds = Vec::new();
    let (mut flipped, mut range_noise) = (false, 0.0);
    let (mut model_noise, mut model_spacing, mut voxel) = (None, None, None);
    let mut noise_seeds = Vec::new();
    let mut modes = vec![Mode::Centroids, Mode::Raw];
    let mut observe = true;
    while let Some(a) = args.next() {
        let mut value = || -> Result<f64, Box<dyn std::error::Error>> {
            Ok(args.next().ok_or("missing value")?.parse::<f64>()?)
        };
        match a.as_str() {
            "--yaw-180" => flipped = true,
            "--range-noise" => range_noise = value()?,
            "--noise-seed" => noise_seeds.push(value()? as u64),
            "--no-register" => observe = false,
            "--modes" => {
                let list = args.next().ok_or("--modes needs a list")?;
                modes = list.split(',').map(Mode::parse).collect::<Result<_, _>>()?;
            }
            "--model-noise" => model_noise = Some(value()?),
            "--model-spacing" => model_spacing = Some(value()?),
            "--voxel" => voxel = Some(value()?),
            _ => seeds.push((a.parse::<u64>()?, flipped)),
        }
    }
    let params = Params { voxel, ..Params::default() };
    if noise_seeds.is_empty() {
        noise_seeds.push(0);
    }
    let mut sums = vec![[0.0f64; 4]; modes.len() + 1];
    let mut runs = 0.0f64;
    for &(seed, yaw_180) in &seeds {
        for &k in &noise_seeds {
            let mut p = SceneParams::large(seed);
            if yaw_180 {
                p.yaw_deg = 180.0;
            }
            p.range_noise = range_noise;
            p.noise_seed = (k > 0).then_some(k);
            if let Some(m) = model_noise {
                p.model_noise = m;
            }
            if let Some(s) = model_spacing {
                p.model_spacing = s;
            }
            let scene = testscene::generate(&p);
            // The same rays without their range noise (the noise draws come
            // after every ray is cast, so the soundings pair one to one).
            let clean = modes
                .iter()
                .any(|m| matches!(m, Mode::Oracle | Mode::Lever))
                .then(|| testscene::generate(&SceneParams { range_noise: 0.0, ..p }));
            let model = PreparedModel::new(&scene.model, &params)?;
            runs += 1.0;
            let tag = format!("seed {seed}{} draw {k}", if yaw_180 { " (180)" } else { "" });
            if observe {
                let reg = registration::register(&model, &scene.soundings, &params)?;
                let (rv, dw) = error_of(&scene, &reg.transform);
                println!(
                    "{tag}: observed  r {:+.5} p {:+.5} y {:+.5} deg, wreck x {:+.3} y {:+.3} z {:+.3} mm",
                    rv.x, rv.y, rv.z, dw.x, dw.y, dw.z
                );
                for (k, v) in [rv.z, dw.x, dw.y, dw.z].iter().enumerate() {
                    sums[0][k] += v;
                }
            } else {
                println!("{tag}");
            }
            for (row, &mode) in modes.iter().enumerate() {
                let steps = step_from_truth(&scene, clean.as_ref(), &model, mode);
                let Some(total) = steps.last() else { continue };
                println!(
                    "  step from truth, {:<9}: y {:+.5} deg, wreck x {:+.3} y {:+.3} z {:+.3} mm",
                    mode.name(),
                    total.1.z,
                    total.2.x,
                    total.2.y,
                    total.2.z
                );
                for (k, v) in [total.1.z, total.2.x, total.2.y, total.2.z].iter().enumerate() {
                    sums[row + 1][k] += v;
                }
                for (name, (count, w, d)) in GROUPS.iter().zip(&steps) {
                    println!(
                        "    {name:<14} {count:>7}: y {:+.5} deg, wreck x {:+.3} y {:+.3} z {:+.3} mm",
                        w.z, d.x, d.y, d.z
                    );
                }
            }
        }
    }
    let n = runs.max(1.0);
    let names: Vec<String> = std::iter::once("observed".to_string())
        .chain(modes.iter().map(|m| format!("step ({})", m.name())))
        .collect();
    for (name, s) in names.iter().zip(sums) {
        println!(
            "mean {name:<17}: y {:+.5} deg, wreck x {:+.3} y {:+.3} z {:+.3} mm",
            s[0] / n,
            s[1] / n,
            s[2] / n,
            s[3] / n
        );
    }
    Ok(())
}

/// Rotation vector (degrees) and displacement at the wreck (mm, model frame).
fn error_of(scene: &Scene, estimate: &[[f64; 4]; 4]) -> (Vector3<f64>, Vector3<f64>) {
    let m3 = |a: &[[f64; 4]; 4]| nalgebra::Matrix3::from_fn(|i, j| a[i][j]);
    let turn =
        nalgebra::Rotation3::from_matrix_unchecked(m3(estimate) * m3(&scene.truth).transpose());
    let a = registration::transform_point(estimate, scene.wreck_in_soundings);
    let b = registration::transform_point(&scene.truth, scene.wreck_in_soundings);
    (turn.scaled_axis().map(f64::to_degrees), Vector3::from_fn(|i, _| (a[i] - b[i]) * 1e3))
}

/// One unweighted Gauss-Newton step of point-to-plane least squares from
/// the truth, per group and in total (last): (matches, rotation vector in
/// degrees, displacement at the wreck in mm).
fn step_from_truth(
    scene: &Scene,
    clean: Option<&Scene>,
    model: &PreparedModel,
    mode: Mode,
) -> Vec<(usize, Vector3<f64>, Vector3<f64>)> {
    let raw = mode == Mode::Raw;
    let Some(level) = model.levels.first() else { return Vec::new() };
    let o = Vector3::from(model.origin);
    let local = scene.model.local_f32(model.origin);
    let grid = VoxelGrid::from_points(&local, level.voxel as f32);
    let curv = seafuse_core::registration::normals::estimate(&grid).curvature;
    let tree = raw.then(|| Tree::new(&local));
    let gate = match mode {
        Mode::Wide | Mode::Plane => 2.0 * GATE_VOXELS,
        _ => GATE_VOXELS,
    };
    let gate2 = (gate * level.voxel).powi(2) as f32;
    let mut matched = Vec::new();
    let clean = clean.map(|c| c.soundings.positions.as_slice()).unwrap_or(&[]);
    for (at, s) in scene.soundings.positions.iter().enumerate() {
        let p = Vector3::from(registration::transform_point(&scene.truth, *s)) - o;
        let pf = [p.x as f32, p.y as f32, p.z as f32];
        let p0 = clean
            .get(at)
            .map(|c| Vector3::from(registration::transform_point(&scene.truth, *c)) - o);
        let look = match (mode, p0) {
            (Mode::Oracle, Some(pc)) => [pc.x as f32, pc.y as f32, pc.z as f32],
            _ => pf,
        };
        let lever = match (mode, p0) {
            (Mode::Lever, Some(pc)) => pc,
            _ => p,
        };
        let Some((i, d2)) = level.columns.nearest(&look) else { continue };
        if d2 > gate2 {
            continue;
        }
        let (Some(q), Some(n)) = (level.points.get(i), level.normals.get(i)) else { continue };
        // The centroid's voxel, for its curvature (and the raw point's normal).
        let (q, n, c) = match &tree {
            None => {
                let slot = grid.index.get(&seafuse_core::registration::voxel::pack(voxel_of(
                    *q,
                    level.voxel as f32,
                )));
                (*q, *n, slot.and_then(|&s| curv.get(s as usize)).copied().unwrap_or(1.0))
            }
            Some(t) => {
                let Some((j, _)) = t.nearest(&pf) else { continue };
                let Some(&qr) = local.get(j) else { continue };
                let key = seafuse_core::registration::voxel::pack(voxel_of(qr, level.voxel as f32));
                let Some(&slot) = grid.index.get(&key) else { continue };
                let nn = level.normals.get(slot as usize).copied().unwrap_or(*n);
                (qr, nn, curv.get(slot as usize).copied().unwrap_or(1.0))
            }
        };
        let g = group(&n, c);
        let n = Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
        let q = Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64);
        let r = n.dot(&(p - q));
        if mode == Mode::Plane && r.abs() > GATE_VOXELS * level.voxel {
            continue;
        }
        matched.push((lever, n, r, g));
    }
    if matched.len() < 12 {
        return Vec::new();
    }
    let c = matched.iter().fold(Vector3::zeros(), |s, m| s + m.0) / matched.len() as f64;
    let mut h = Matrix6::zeros();
    let mut g = vec![(0usize, Vector6::zeros()); GROUPS.len()];
    for (p, n, r, k) in &matched {
        let a = (p - c).cross(n);
        let j = Vector6::new(a.x, a.y, a.z, n.x, n.y, n.z);
        h += j * j.transpose();
        if let Some(e) = g.get_mut(*k) {
            e.0 += 1;
            e.1 += j * *r;
        }
    }
    let Some(h_inv) = h.try_inverse() else { return Vec::new() };
    let w =
        Vector3::from(registration::transform_point(&scene.truth, scene.wreck_in_soundings)) - o;
    let at = |gs: &Vector6<f64>| {
        let d = -(h_inv * gs);
        let omega = Vector3::new(d[0], d[1], d[2]);
        let v = Vector3::new(d[3], d[4], d[5]);
        (omega.map(f64::to_degrees), (v + omega.cross(&(w - c))) * 1e3)
    };
    let mut out: Vec<_> = g
        .iter()
        .map(|(count, gs)| {
            let (a, b) = at(gs);
            (*count, a, b)
        })
        .collect();
    let total = g.iter().fold(Vector6::zeros(), |s, e| s + e.1);
    let (a, b) = at(&total);
    out.push((matched.len(), a, b));
    out
}
