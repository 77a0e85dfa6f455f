//! The 6-DOF global search and scale estimation on synthetic scenes with
//! known truth: a model in an arbitrary local frame (tilted by roll and
//! pitch, any yaw, offset), a model of uncertain scale, and determinism.

use nalgebra::{Matrix3, Rotation3, Vector3};
use seafuse_core::registration::{
    self, CoarseMethod, Params, PreparedModel, Proposer, Registration,
};
use seafuse_sim::testscene::{self, Scene, SceneParams, Site};

fn test_scene(seed: u64) -> SceneParams {
    let mut p = SceneParams::small(seed);
    p.model_spacing = 0.09;
    p.beams = 80;
    p.ping_spacing = 0.25;
    p
}

/// Moves the model into another frame: `x' = s · R · x + t`; the truth follows.
fn move_model(scene: &mut Scene, r: Matrix3<f64>, t: Vector3<f64>, s: f64) {
    for p in &mut scene.model.positions {
        let q = r * Vector3::from(*p) * s + t;
        *p = q.into();
    }
    let m = Matrix3::from_fn(|i, j| scene.truth[i][j]);
    let mt = Vector3::new(scene.truth[0][3], scene.truth[1][3], scene.truth[2][3]);
    let (m2, t2) = (r * m * s, r * mt * s + t);
    for i in 0..3 {
        for j in 0..3 {
            scene.truth[i][j] = m2[(i, j)];
        }
        scene.truth[i][3] = t2[i];
    }
}

fn run(scene: &Scene, params: &Params) -> Registration {
    let model = PreparedModel::new(&scene.model, params).unwrap();
    let reg = registration::register(&model, &scene.soundings, params).unwrap();
    eprintln!(
        "method {:?} tilt {:.1} seconds {:?} candidates {:?}",
        reg.coarse_method, reg.model_tilt_deg, reg.seconds, reg.candidates
    );
    reg
}

fn tilted(seed: u64, roll: f64, pitch: f64, yaw: f64) -> Scene {
    let mut scene = testscene::generate(&test_scene(seed));
    let r = *Rotation3::from_euler_angles(roll.to_radians(), pitch.to_radians(), yaw.to_radians())
        .matrix();
    move_model(&mut scene, r, Vector3::new(12.0, -30.0, 4.5), 1.0);
    scene
}

#[test]
fn tilted_model_in_any_frame_registers() {
    for (seed, roll, pitch, yaw) in [(11, 35.0, -20.0, 140.0), (12, -70.0, 55.0, -30.0)] {
        let scene = tilted(seed, roll, pitch, yaw);
        let reg = run(&scene, &Params::default());
        let (rot, trans) = testscene::errors(&scene, &reg.transform);
        eprintln!("seed {seed}: rotation error {rot:.4} deg, translation error {trans:.4} m");
        assert_eq!(reg.coarse_method, CoarseMethod::Global);
        assert!(reg.model_tilt_deg > 5.0);
        assert!(rot <= 0.02 && trans <= 0.01, "seed {seed}: {rot} deg {trans} m");
    }
}

#[test]
fn global_search_forced_on_a_z_up_model_and_repeatable() {
    let scene = testscene::generate(&test_scene(3));
    let params = Params { coarse: CoarseMethod::Global, ..Params::default() };
    let a = run(&scene, &params);
    let (rot, trans) = testscene::errors(&scene, &a.transform);
    assert_eq!(a.coarse_method, CoarseMethod::Global);
    assert!(rot <= 0.02 && trans <= 0.01, "{rot} deg {trans} m");
    let b = run(&scene, &params);
    assert_eq!(a.transform, b.transform);
    assert_eq!(a.metrics, b.metrics);
}

fn scale_of(m: &[[f64; 4]; 4]) -> f64 {
    Matrix3::from_fn(|i, j| m[i][j]).determinant().cbrt()
}

/// Registers each (seed, scale, tilted, rotation bound in degrees) case
/// with a free scale: the scale recovered to under 0.1 %, the translation
/// within 1 cm at the wreck.
fn check_scale_recovered(cases: &[(u64, f64, bool, f64)]) {
    let params = Params { estimate_scale: true, ..Params::default() };
    for &(seed, s, tilt, max_rot) in cases {
        let mut scene = testscene::generate(&test_scene(seed));
        let r = if tilt {
            *Rotation3::from_euler_angles(0.5, 0.3, -1.0).matrix()
        } else {
            Matrix3::identity()
        };
        move_model(&mut scene, r, Vector3::new(-3.0, 2.0, 0.5), s);
        let reg = run(&scene, &params);
        let (rot, trans) = testscene::errors(&scene, &reg.transform);
        let rel = (reg.scale / s - 1.0).abs();
        eprintln!(
            "seed {seed} scale {s}: estimated {:.6} ({:.4} %), rotation error {rot:.4} deg, translation error {trans:.4} m",
            reg.scale,
            rel * 100.0
        );
        assert!((scale_of(&reg.transform) - reg.scale).abs() < 1e-9);
        assert!(rel < 1e-3, "seed {seed}: scale {} for {s}", reg.scale);
        assert!(trans <= 0.01 && rot <= max_rot, "seed {seed}: {rot} deg {trans} m");
    }
}

#[test]
fn model_of_uncertain_scale_is_recovered() {
    check_scale_recovered(&[
        (21, 0.97, false, 0.02),
        (22, 1.05, false, 0.02),
        (23, 1.05, true, 0.02),
    ]);
}

#[test]
fn z_up_models_stay_on_the_gravity_search() {
    // The 4-DOF answer is confident on these, so the global search is not paid for.
    for seed in [0, 1, 2] {
        let mut p = test_scene(seed);
        p.drop_half_lines = seed == 1;
        let scene = testscene::generate(&p);
        let reg = run(&scene, &Params::default());
        assert_eq!(reg.coarse_method, CoarseMethod::Gravity, "seed {seed}");
        assert!(reg.model_tilt_deg < 3.0, "seed {seed}: {}", reg.model_tilt_deg);
        assert_eq!(reg.seconds.coarse_global, 0.0);
    }
}

#[test]
fn upside_down_model_falls_back_to_the_global_search_on_its_own() {
    // A photogrammetry frame with z pointing down (into the camera's view):
    // the seabed is as inclined as the soundings', so Auto starts with the
    // 4-DOF search, which cannot fit it, and must turn to the global search
    // by itself.
    let scene = tilted(13, 180.0, 0.0, 60.0);
    let reg = run(&scene, &Params::default());
    let (rot, trans) = testscene::errors(&scene, &reg.transform);
    eprintln!("upside down: rotation error {rot:.4} deg, translation error {trans:.4} m");
    assert!(reg.model_tilt_deg < 5.0, "tilt {}", reg.model_tilt_deg);
    assert_eq!(reg.coarse_method, CoarseMethod::Auto, "both searches ran");
    assert!(reg.seconds.coarse_gravity > 0.0 && reg.seconds.coarse_global > 0.0);
    assert!(rot <= 0.02 && trans <= 0.01, "{rot} deg {trans} m");
}

#[test]
fn model_whose_up_comes_out_flipped_still_registers() {
    // Nothing stands proud of the seabed (the wreck's imprint in it), so
    // the model's up, taken from its shape, points into the seabed; the
    // global search must try the other sign.
    let mut p = test_scene(14);
    p.site = Site::Pit;
    let mut scene = testscene::generate(&p);
    let r = *Rotation3::from_euler_angles(0.6, -0.35, 2.4).matrix();
    move_model(&mut scene, r, Vector3::new(12.0, -30.0, 4.5), 1.0);
    let params = Params::default();
    let model = PreparedModel::new(&scene.model, &params).unwrap();
    let true_up = r * Vector3::z();
    assert!(Vector3::from(model.up).dot(&true_up) < -0.9, "up {:?} not flipped", model.up);
    // What the retry searches with: the same descriptors' points, normals turned over.
    let (a, b) = (model.features(), model.features_flipped());
    assert_eq!(a.points, b.points);
    assert!(a.normals.iter().zip(&b.normals).all(|(n, m)| n.map(|x| -x) == *m));
    let reg = registration::register(&model, &scene.soundings, &params).unwrap();
    let (rot, trans) = testscene::errors(&scene, &reg.transform);
    eprintln!("flipped up: rotation error {rot:.4} deg, translation error {trans:.4} m");
    assert_eq!(reg.coarse_method, CoarseMethod::Global);
    assert!(rot <= 0.02 && trans <= 0.01, "{rot} deg {trans} m");
}

/// A Pit scene whose model is rolled and pitched far enough that its up
/// can come out pointing down, turned to any yaw and offset; with the
/// rotation applied to the model.
fn flipped_pit(seed: u64) -> (Scene, Matrix3<f64>) {
    let mut p = test_scene(seed);
    p.site = Site::Pit;
    let mut scene = testscene::generate(&p);
    let mut rng = testscene::Rng::new(seed * 31);
    let (roll, pitch, yaw) = (rng.range(-1.5, 1.5), rng.range(-0.8, 0.8), rng.range(-3.1, 3.1));
    let r = *Rotation3::from_euler_angles(roll, pitch, yaw).matrix();
    move_model(&mut scene, r, Vector3::new(12.0, -30.0, 4.5), 1.0);
    (scene, r)
}

/// The retry with the model's up turned over, where it decides. Turning
/// every normal over negates two of FPFH's three angles (θ and φ; α is
/// unchanged), mirroring those histograms. On the seabed, where the angles
/// sit near zero, the mirror changes little, so at the default 60,000
/// RANSAC draws the first search still finds the matches in every flipped
/// Pit scene tried (16 seeds, as in the test above). With a budget of 2,000
/// draws the share of correct matches decides: here the first search's
/// mirrored descriptors propose nothing that verifies, and every candidate,
/// the answer included, comes from the retry. Without the retry this scene
/// has no transform at all.
#[test]
fn retry_with_up_turned_over_is_what_registers_a_flipped_model() {
    let (scene, r) = flipped_pit(22);
    let params = Params { global_iterations: 2_000, ..Params::default() };
    let model = PreparedModel::new(&scene.model, &params).unwrap();
    assert!(Vector3::from(model.up).dot(&(r * Vector3::z())) < -0.9, "up {:?}", model.up);
    let reg = registration::register(&model, &scene.soundings, &params).unwrap();
    let (rot, trans) = testscene::errors(&scene, &reg.transform);
    eprintln!(
        "retry decides: rotation error {rot:.4} deg, translation error {trans:.4} m, candidates {:?}",
        reg.candidates
    );
    assert_eq!(reg.coarse_method, CoarseMethod::Global);
    let global: Vec<_> = reg.candidates.iter().filter(|c| c.method == Proposer::Global).collect();
    assert!(!global.is_empty());
    assert!(global.iter().all(|c| c.flipped_up), "the first search proposed {global:?}");
    assert!(rot <= 0.02 && trans <= 0.01, "{rot} deg {trans} m");
}

/// Scale 10 % off either way. At 1.10 the rotation comes out at 0.0200°
/// (0.0006° at 0.90): the free scale is recovered 0.07 % low and takes
/// some of the rotation with it. Neither a rigid polish at the estimated
/// scale nor a narrower or wider polish kernel moves it (0.0199–0.0203°),
/// so that case alone keeps 0.03°.
#[test]
fn scale_off_by_ten_percent_is_recovered() {
    check_scale_recovered(&[(24, 0.90, false, 0.02), (25, 1.10, false, 0.03)]);
}

/// A short budget (2,000 RANSAC draws, the retry test's) finds the right
/// answer, fails clearly, or, at worst, finds the wreck's own 180° twin:
/// 16 flipped Pit scenes (upside-down, tilted, any yaw), where without the
/// chance rule 8 came out wrong, one 144° off from 4 pairs. The twin is
/// no chance event (it has real support, 6-7 inliers against the right
/// answers' 150-260) and no chance figure can refuse it; the verification
/// has to, and does not yet. Most of these scenes have plenty of evidence
/// at this budget, so the rule must not refuse them.
#[test]
fn a_short_global_budget_answers_right_or_not_at_all_but_for_the_wrecks_twin() {
    let (mut right, mut none, mut wrong) = (0, 0, Vec::new());
    for seed in 14..30 {
        let (scene, _) = flipped_pit(seed);
        let params = Params { global_iterations: 2_000, ..Params::default() };
        let model = PreparedModel::new(&scene.model, &params).unwrap();
        match registration::register(&model, &scene.soundings, &params) {
            Ok(reg) => {
                let (rot, trans) = testscene::errors(&scene, &reg.transform);
                eprintln!(
                    "seed {seed}: rotation error {rot:.4} deg, translation error {trans:.4} m"
                );
                if rot <= 0.02 && trans <= 0.01 {
                    right += 1;
                } else {
                    wrong.push((seed, rot, trans));
                }
            }
            Err(e) => {
                eprintln!("seed {seed}: {e}");
                none += 1;
            }
        }
    }
    eprintln!("2,000 draws: {right} right, {none} no transform, {} wrong", wrong.len());
    let chance: Vec<_> = wrong.iter().filter(|(_, rot, _)| *rot < 179.0).collect();
    assert!(chance.is_empty(), "answered wrong, not the twin: {chance:?}");
    assert!(wrong.len() <= 2, "the twin {} times: {wrong:?}", wrong.len());
    assert!(right >= 12, "{right} of 16 right: the rule refuses right answers");
}
