//! seafuse's own registration error over range-noise draws of the same
//! scenes, beside what least squares predicts for it: is the spread left
//! over the estimator's (its weighting, its model surface), or the noise's?
//!
//! cargo run --release -p seafuse-core --example register_spread -- [DRAWS] [SEED ...] [--yaw-180 SEED ...] [--range-noise M]
//!
//! Each scene is `register_scene`'s large one (the Open3D side-by-side's),
//! redrawn with noise seeds 1..=DRAWS. Per draw it prints the error's
//! components (rotation vector, degrees; displacement at the wreck, mm) and
//! their predicted standard deviations (the sandwich below); per scene and
//! over all of them, the RMS of the rotation angle and of the displacement
//! at the wreck, observed and predicted both ways.
//!
//! The prediction is σ² (JᵀJ)⁻¹ of point-to-plane least squares at the
//! answer: every sounding matched to the nearest fine-level model centroid
//! within the polish's gate (two voxels), its residual along that
//! centroid's normal, σ the residuals' robust scale (1.4826 · MAD). The
//! polish's kernel (six sigmas) weighs almost every match by nearly one, so
//! this is what an unweighted estimator on every sounding can reach with
//! these soundings and this model surface. Beside it the sandwich
//! H⁻¹ (Σ rᵢ² Jᵢ Jᵢᵀ) H⁻¹, the same estimator's variance when the noise's
//! size varies from sounding to sounding (as it does with beam angle and
//! incidence). An observed RMS near the sandwich means the spread is the
//! noise's as this estimator weighs it; the sandwich below σ² (JᵀJ)⁻¹ means
//! the soundings that constrain the answer are quieter than the average
//! one.

use nalgebra::{Matrix3, Matrix6, Rotation3, SMatrix, Vector3, Vector6};
use seafuse_core::registration::{self, Params, PreparedModel};
use seafuse_sim::testscene::{self, Scene, SceneParams};

/// The polish's gate, in fine voxels (`POLISH_FLOOR_VOXELS` in the library).
const GATE_VOXELS: f64 = 2.0;

struct Draw {
    /// Observed: rotation angle (deg), displacement at the wreck (m).
    rot: f64,
    trans: f64,
    /// Predicted mean squares of the same two.
    rot2: f64,
    trans2: f64,
    /// The same from the sandwich.
    rot2_sandwich: f64,
    trans2_sandwich: f64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let draws: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(3);
    let (mut seeds, mut flipped, mut range_noise) = (Vec::new(), false, None);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--yaw-180" => flipped = true,
            "--range-noise" => {
                range_noise = Some(args.next().ok_or("--range-noise needs metres")?.parse::<f64>()?)
            }
            _ => seeds.push((a.parse::<u64>()?, flipped)),
        }
    }
    if seeds.is_empty() {
        seeds = vec![(1, false), (2, false), (3, false)];
    }
    let params = Params::default();
    let mut all = Vec::new();
    for &(seed, yaw_180) in &seeds {
        let mut scene_draws = Vec::new();
        for k in 1..=draws {
            let mut p = SceneParams::large(seed);
            if yaw_180 {
                p.yaw_deg = 180.0;
            }
            p.noise_seed = Some(k);
            if let Some(noise) = range_noise {
                p.range_noise = noise;
            }
            let scene = testscene::generate(&p);
            let model = PreparedModel::new(&scene.model, &params)?;
            let reg = registration::register(&model, &scene.soundings, &params)?;
            let d = observe_and_predict(&scene, &model, &reg.transform, seed, k)
                .ok_or("no prediction: too few matches or a singular system")?;
            scene_draws.push(d);
        }
        summary(&format!("seed {seed}{}", if yaw_180 { " (yaw 180)" } else { "" }), &scene_draws);
        all.extend(scene_draws);
    }
    summary("all", &all);
    Ok(())
}

fn observe_and_predict(
    scene: &Scene,
    model: &PreparedModel,
    estimate: &[[f64; 4]; 4],
    seed: u64,
    draw: u64,
) -> Option<Draw> {
    let m3 = |a: &[[f64; 4]; 4]| Matrix3::from_fn(|i, j| a[i][j]);
    let turn = Rotation3::from_matrix_unchecked(m3(estimate) * m3(&scene.truth).transpose());
    let rv = turn.scaled_axis().map(f64::to_degrees);
    let (rot, trans) = testscene::errors(scene, estimate);
    let a = registration::transform_point(estimate, scene.wreck_in_soundings);
    let b = registration::transform_point(&scene.truth, scene.wreck_in_soundings);
    let dw = Vector3::from_fn(|i, _| (a[i] - b[i]) * 1e3);

    // Least squares at the answer, in the model's local frame.
    let level = model.levels.first()?;
    let o = Vector3::from(model.origin);
    let gate2 = (GATE_VOXELS * level.voxel).powi(2) as f32;
    let mut matched = Vec::new();
    for s in &scene.soundings.positions {
        let p = Vector3::from(registration::transform_point(estimate, *s)) - o;
        let Some((i, d2)) = level.columns.nearest(&[p.x as f32, p.y as f32, p.z as f32]) else {
            continue;
        };
        if d2 > gate2 {
            continue;
        }
        let (Some(q), Some(n)) = (level.points.get(i), level.normals.get(i)) else { continue };
        let n = Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
        let q = Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64);
        matched.push((p, n, n.dot(&(p - q))));
    }
    if matched.len() < 12 {
        return None;
    }
    let c = matched.iter().fold(Vector3::zeros(), |s, m| s + m.0) / matched.len() as f64;
    let mut h = Matrix6::zeros();
    for (p, n, _) in &matched {
        let a = (p - c).cross(n);
        let j = Vector6::new(a.x, a.y, a.z, n.x, n.y, n.z);
        h += j * j.transpose();
    }
    let mut abs: Vec<f64> = matched.iter().map(|m| m.2.abs()).collect();
    let mid = abs.len() / 2;
    abs.select_nth_unstable_by(mid, f64::total_cmp);
    let sigma = 1.4826 * abs.get(mid).copied()?;
    let h_inv = h.try_inverse()?;
    let cov = h_inv * (sigma * sigma);
    // The same estimator's variance with each sounding's own squared
    // residual in place of σ² (the sandwich): right under noise whose size
    // varies from sounding to sounding, which σ² (JᵀJ)⁻¹ is not.
    let mut meat = Matrix6::zeros();
    for (p, n, r) in &matched {
        let a = (p - c).cross(n);
        let j = Vector6::new(a.x, a.y, a.z, n.x, n.y, n.z);
        meat += j * j.transpose() * (r * r);
    }
    let sandwich = h_inv * meat * h_inv;
    // The displacement of the wreck under a small step (ω, v) about c:
    // v + ω × (w − c).
    let w =
        Vector3::from(registration::transform_point(&scene.truth, scene.wreck_in_soundings)) - o;
    let mut at_wreck = SMatrix::<f64, 3, 6>::zeros();
    at_wreck.fixed_view_mut::<3, 3>(0, 0).copy_from(&-(w - c).cross_matrix());
    at_wreck.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
    let cov_w = at_wreck * cov * at_wreck.transpose();
    let sandwich_w = at_wreck * sandwich * at_wreck.transpose();
    let sd = |i: usize| sandwich[(i, i)].sqrt().to_degrees();
    let sw = |i: usize| sandwich_w[(i, i)].sqrt() * 1e3;
    println!(
        "seed {seed} draw {draw}: rotation {rot:.5}° (r {:+.5} p {:+.5} y {:+.5}; sandwich sd {:.5} {:.5} {:.5}), \
         wreck {:.3} mm (x {:+.3} y {:+.3} z {:+.3}; sandwich sd {:.3} {:.3} {:.3}), {} matched, σ {:.1} mm",
        rv.x,
        rv.y,
        rv.z,
        sd(0),
        sd(1),
        sd(2),
        trans * 1e3,
        dw.x,
        dw.y,
        dw.z,
        sw(0),
        sw(1),
        sw(2),
        matched.len(),
        sigma * 1e3,
    );
    let angle2 =
        |c: &Matrix6<f64>| (0..3).map(|i| c[(i, i)]).sum::<f64>() * 1f64.to_degrees().powi(2);
    Some(Draw {
        rot,
        trans,
        rot2: angle2(&cov),
        trans2: cov_w.trace(),
        rot2_sandwich: angle2(&sandwich),
        trans2_sandwich: sandwich_w.trace(),
    })
}

fn summary(name: &str, draws: &[Draw]) {
    let n = draws.len().max(1) as f64;
    let rms = |f: &dyn Fn(&Draw) -> f64| (draws.iter().map(f).sum::<f64>() / n).sqrt();
    let (rot, rot_p) = (rms(&|d| d.rot * d.rot), rms(&|d| d.rot2));
    let (trans, trans_p) = (rms(&|d| d.trans * d.trans), rms(&|d| d.trans2));
    let (rot_s, trans_s) = (rms(&|d| d.rot2_sandwich), rms(&|d| d.trans2_sandwich));
    println!(
        "{name}, {} draws: rotation RMS {rot:.5}° (predicted σ²(JᵀJ)⁻¹ {rot_p:.5}°, sandwich {rot_s:.5}°; \
         observed / sandwich {:.2}), wreck RMS {:.3} mm (predicted {:.3} mm, sandwich {:.3} mm; observed / sandwich {:.2})",
        draws.len(),
        rot / rot_s,
        trans * 1e3,
        trans_p * 1e3,
        trans_s * 1e3,
        trans / trans_s
    );
}
