//! Registration against synthetic scenes with known truth.

use seafuse::registration::testscene::{self, SceneParams, Site};
use seafuse::registration::{self, Params, PreparedModel, RegistrationError};

fn run(p: &SceneParams) -> (f64, f64, registration::Registration) {
    let scene = testscene::generate(p);
    let params = Params::default();
    let model = PreparedModel::new(&scene.model, &params).unwrap();
    let reg = registration::register(&model, &scene.soundings, &params).unwrap();
    let (rot, trans) = testscene::errors(&scene, &reg.transform);
    (rot, trans, reg)
}

#[test]
fn known_transform_small() {
    let p = SceneParams::small(1);
    let scene = testscene::generate(&p);
    eprintln!("model {} soundings {}", scene.model.len(), scene.soundings.len());
    let (rot, trans, reg) = run(&p);
    eprintln!("yaw {:.1} rot {rot:.4} deg trans {trans:.4} m  {:?}", p.yaw_deg, reg.seconds);
    eprintln!("{}", serde_json::to_string(&reg).unwrap());
    assert!(rot <= 0.02, "rotation error {rot}");
    assert!(trans <= 0.01, "translation error {trans}");
}
