//! Writes a synthetic registration scene for side-by-side comparisons
//! (`daemon/core/benches/register_vs_open3d.py`): `model.ply` (local frame),
//! `soundings.xyz` and `soundings.ply` (the same soundings, UTM-like frame,
//! z negative down; the PLY in doubles) and `truth.json`
//! (4×4 soundings → model, and the wreck position in the sounding frame).
//!
//! cargo run --release -p seafuse-core --example register_scene -- OUT_DIR [SEED] [small|large] [yaw_deg|-] [range_noise_m|-] [NOISE_SEED]
//!
//! A range noise of 0 leaves only what the method itself gets wrong (its
//! bias), which the noise otherwise hides under the estimate's spread.
//! A noise seed keeps the scene (wreck, survey, truth) and takes another
//! range-noise draw, so an error can be measured over draws; without one the
//! draw is the scene seed's own (the scenes of earlier sessions).

use seafuse_core::cloud;
use seafuse_sim::testscene::{self, SceneParams};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir =
        PathBuf::from(args.next().ok_or(
            "usage: register_scene OUT_DIR [SEED] [small|large] [yaw_deg|-] [range_noise_m|-] [NOISE_SEED]",
        )?);
    let seed: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(1);
    let size = args.next().unwrap_or_else(|| "large".into());
    let mut p = if size == "small" { SceneParams::small(seed) } else { SceneParams::large(seed) };
    if let Some(yaw) = args.next().filter(|a| a != "-") {
        p.yaw_deg = yaw.parse()?;
    }
    if let Some(noise) = args.next().filter(|a| a != "-") {
        p.range_noise = noise.parse()?;
    }
    p.noise_seed = args.next().map(|s| s.parse()).transpose()?;
    std::fs::create_dir_all(&dir)?;
    let scene = testscene::generate(&p);
    cloud::write_ply(&dir.join("model.ply"), &scene.model, None)?;
    cloud::write_xyz(&dir.join("soundings.xyz"), &scene.soundings, Some(32633))?;
    let bare = cloud::PointCloud::from_positions(scene.soundings.positions.clone());
    cloud::write_ply(&dir.join("soundings.ply"), &bare, None)?;
    let truth = serde_json::json!({
        "seed": seed,
        "yaw_deg": p.yaw_deg,
        "range_noise": p.range_noise,
        "noise_seed": p.noise_seed,
        "offset": p.offset,
        "transform": scene.truth,
        "wreck_in_soundings": scene.wreck_in_soundings,
        "model_points": scene.model.len(),
        "soundings": scene.soundings.len(),
    });
    std::fs::write(dir.join("truth.json"), serde_json::to_string_pretty(&truth)?)?;
    println!(
        "{} model points, {} soundings, yaw {:.1} deg",
        scene.model.len(),
        scene.soundings.len(),
        p.yaw_deg
    );
    Ok(())
}
