//! Registration against synthetic scenes with known truth: seeded scenes
//! (any yaw, offsets up to 20 m, UTM-sized coordinates), half the lines
//! missing with 5 cm range noise, a flat seabed, no overlap, 180° yaw, warm start.

use seafuse_core::registration::icp::Dof;
use seafuse_core::registration::{self, Params, PreparedModel, Registration, RegistrationError};
use seafuse_sim::testscene::{self, Scene, SceneParams, Site};

/// Issue targets: rotation ≤ 0.02°, translation ≤ 1 cm at the wreck.
const ROT_DEG: f64 = 0.02;
const TRANS_M: f64 = 0.01;

/// Smaller than the bench scene so twenty of them run in seconds.
///
/// The hard scenes (half the lines, 5 cm range noise) are sampled more
/// densely across track: their rotation error is set by the noise, not by a
/// bias (scaling the noise of one scene scales its error), and the yaw,
/// which only the wreck's flanks and the ripples constrain, has a standard
/// deviation of about 0.015° from 25k matched soundings. 192 beams a ping
/// (the MB2250 has 512, and pings 5 cm apart, not 25) bring it to ~0.006°.
fn test_scene(seed: u64, hard: bool) -> SceneParams {
    let mut p = SceneParams::small(seed);
    p.model_spacing = 0.09;
    p.beams = 80;
    p.ping_spacing = 0.25;
    if hard {
        p.drop_half_lines = true;
        p.range_noise = 0.05;
        p.beams = 192;
    }
    p
}

fn register(scene: &Scene) -> Result<Registration, RegistrationError> {
    let params = Params::default();
    let model = PreparedModel::new(&scene.model, &params).unwrap();
    registration::register(&model, &scene.soundings, &params)
}

fn check_seeds(seeds: std::ops::Range<u64>) {
    let mut failures = Vec::new();
    for seed in seeds {
        let hard = seed % 2 == 1;
        let p = test_scene(seed, hard);
        let scene = testscene::generate(&p);
        let reg = register(&scene).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let (rot, trans) = testscene::errors(&scene, &reg.transform);
        eprintln!(
            "seed {seed:2} hard {hard:5} yaw {:7.1} rotation error {rot:.4} deg, translation error {trans:.4} m, fitness {:.3}",
            p.yaw_deg, reg.metrics.fitness
        );
        if rot > ROT_DEG || trans > TRANS_M {
            failures.push(format!("seed {seed}: {rot:.4} deg, {trans:.4} m"));
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}

#[test]
fn seeded_scenes_0_to_4() {
    check_seeds(0..5);
}

#[test]
fn seeded_scenes_5_to_9() {
    check_seeds(5..10);
}

#[test]
fn seeded_scenes_10_to_14() {
    check_seeds(10..15);
}

#[test]
fn seeded_scenes_15_to_19() {
    check_seeds(15..20);
}

#[test]
fn yaw_180_flip() {
    let mut p = test_scene(42, false);
    p.yaw_deg = 180.0;
    p.offset = [15.0, -12.0, 1.5];
    let scene = testscene::generate(&p);
    let reg = register(&scene).unwrap();
    let (rot, trans) = testscene::errors(&scene, &reg.transform);
    assert!(rot <= ROT_DEG && trans <= TRANS_M, "{rot} deg {trans} m");
}

#[test]
fn same_input_same_bits() {
    let scene = testscene::generate(&test_scene(7, true));
    let a = register(&scene).unwrap();
    let b = register(&scene).unwrap();
    assert_eq!(a.transform, b.transform);
    assert_eq!(a.metrics, b.metrics);
}

#[test]
fn flat_seabed_is_reported_degenerate() {
    let mut p = test_scene(3, false);
    p.site = Site::Flat;
    let scene = testscene::generate(&p);
    let reg = register(&scene).unwrap();
    for d in [Dof::X, Dof::Y, Dof::Yaw] {
        assert!(reg.degenerate.contains(&d), "{d:?} not reported: {:?}", reg.degenerate);
    }
    // What the geometry does constrain is still right: depth, roll and pitch.
    let z = registration::transform_point(&reg.transform, scene.wreck_in_soundings)[2];
    let zt = registration::transform_point(&scene.truth, scene.wreck_in_soundings)[2];
    assert!((z - zt).abs() < 0.01, "{z} vs {zt}");
    for d in [Dof::Z, Dof::Roll, Dof::Pitch] {
        assert!(!reg.degenerate.contains(&d));
    }
}

#[test]
fn wreck_site_is_not_degenerate() {
    let scene = testscene::generate(&test_scene(4, false));
    let reg = register(&scene).unwrap();
    assert!(reg.degenerate.is_empty(), "{:?}", reg.degenerate);
}

#[test]
fn soundings_from_elsewhere_give_no_transform() {
    let mut p = test_scene(5, false);
    p.site = Site::Elsewhere;
    let scene = testscene::generate(&p);
    match register(&scene) {
        Err(RegistrationError::NoOverlap { .. }) | Err(RegistrationError::NoCandidate) => {}
        other => panic!("expected no transform, got {:?}", other.map(|r| r.metrics)),
    }
}

#[test]
fn warm_start_refines_a_perturbed_answer_and_fails_off_the_model() {
    let scene = testscene::generate(&test_scene(9, false));
    let params = Params::default();
    let model = PreparedModel::new(&scene.model, &params).unwrap();
    // The truth nudged by 0.3° of yaw and 15 cm: the drift an on-board loop sees.
    let mut start = scene.truth;
    let (s, c) = 0.3f64.to_radians().sin_cos();
    let r = start;
    for j in 0..4 {
        start[0][j] = c * r[0][j] - s * r[1][j];
        start[1][j] = s * r[0][j] + c * r[1][j];
    }
    start[0][3] += 0.15;
    start[1][3] -= 0.1;
    let reg = registration::refine(&model, &scene.soundings, &start, &params).unwrap();
    let (rot, trans) = testscene::errors(&scene, &reg.transform);
    assert!(rot <= ROT_DEG && trans <= TRANS_M, "{rot} deg {trans} m");

    // The same soundings placed 500 m away: nothing under them.
    let mut away = scene.truth;
    away[0][3] += 500.0;
    match registration::refine(&model, &scene.soundings, &away, &params) {
        Err(RegistrationError::NoOverlap { overlapping, .. }) => assert_eq!(overlapping, 0),
        other => panic!("expected NoOverlap, got {:?}", other.map(|r| r.metrics)),
    }
}

#[test]
fn too_few_points_is_an_error() {
    let scene = testscene::generate(&test_scene(1, false));
    let params = Params::default();
    let tiny = seafuse_core::cloud::PointCloud::from_positions(vec![[0.0; 3]; 3]);
    assert!(matches!(PreparedModel::new(&tiny, &params), Err(RegistrationError::EmptyModel(3))));
    let model = PreparedModel::new(&scene.model, &params).unwrap();
    assert!(matches!(
        registration::register(&model, &tiny, &params),
        Err(RegistrationError::EmptySoundings(3))
    ));
}

#[test]
fn warm_start_same_input_same_bits() {
    let scene = testscene::generate(&test_scene(11, true));
    let params = Params::default();
    let model = PreparedModel::new(&scene.model, &params).unwrap();
    let mut start = scene.truth;
    start[0][3] += 0.08;
    start[2][3] -= 0.05;
    let a = registration::refine(&model, &scene.soundings, &start, &params).unwrap();
    let b = registration::refine(&model, &scene.soundings, &start, &params).unwrap();
    assert_eq!(a.transform, b.transform);
    assert_eq!(a.metrics, b.metrics);
    let (rot, trans) = testscene::errors(&scene, &a.transform);
    assert!(rot <= ROT_DEG && trans <= TRANS_M, "{rot} deg {trans} m");
}
