//! `seafuse colour` end to end on the synthetic wreck: photographs and
//! cameras written as files (Metashape XML, a COLMAP directory, PNGs), the
//! model in its local frame with its placement, the soundings on the grid;
//! the coloured cloud read back and compared with the texture.

use seafuse_core::cloud::{self, PointCloud};
use seafuse_core::colour::encode_png;
use seafuse_sim::photos::{PhotoScene, render_scene};
use std::path::Path;
use std::process::{Command, ExitStatus};

fn seafuse(args: &[&str]) -> (ExitStatus, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_seafuse")).args(args).output().unwrap();
    (
        out.status,
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// Writes the scene's files under `dir`.
fn write_scene(dir: &Path) -> PhotoScene {
    let scene = PhotoScene::new(11, 2, 0.15);
    std::fs::create_dir_all(dir.join("photos")).unwrap();
    std::fs::create_dir_all(dir.join("colmap")).unwrap();
    for (i, c) in scene.cameras.iter().enumerate() {
        let png = encode_png(&render_scene(&scene, i).unwrap()).unwrap();
        std::fs::write(dir.join("photos").join(format!("{}.png", c.label)), png).unwrap();
    }
    std::fs::write(dir.join("cameras.xml"), scene.metashape_xml()).unwrap();
    std::fs::write(dir.join("colmap/cameras.txt"), scene.colmap_cameras()).unwrap();
    std::fs::write(dir.join("colmap/images.txt"), scene.colmap_images()).unwrap();
    let mut model = PointCloud::from_positions(scene.model.clone());
    model.colours = Some(scene.model_colours.clone());
    cloud::write_cloud(&dir.join("model.ply"), &model, None).unwrap();
    cloud::write_cloud(
        &dir.join("soundings.ply"),
        &PointCloud::from_positions(scene.soundings.clone()),
        None,
    )
    .unwrap();
    let m: String = scene.to_utm.iter().flatten().map(|v| format!("{v:.15} ")).collect();
    std::fs::write(dir.join("model_to_utm.txt"), m).unwrap();
    scene
}

fn rmse(scene: &PhotoScene, out: &PointCloud) -> (f64, usize) {
    let colours = out.colours.as_ref().unwrap();
    let views = out.attribute("views").unwrap();
    let (mut sum, mut n) = (0.0, 0);
    for ((c, v), p) in colours.iter().zip(&views.values).zip(&scene.soundings_true) {
        if *v > 0.0 {
            let t = scene.texture(*p);
            sum += (0..3).map(|k| (f64::from(c[k]) - t[k]).powi(2)).sum::<f64>() / 3.0;
            n += 1;
        }
    }
    ((sum / n.max(1) as f64).sqrt(), n)
}

#[test]
fn colours_soundings_from_metashape_and_colmap_cameras() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let scene = write_scene(d);
    let s = |p: &str| d.join(p).display().to_string();
    for (cameras, out) in [("cameras.xml", "xml.ply"), ("colmap", "colmap.las")] {
        let (status, stdout, stderr) = seafuse(&[
            "colour",
            "--cameras",
            &s(cameras),
            "--images",
            &s("photos"),
            "--model",
            &s("model.ply"),
            "--model-to-utm",
            &s("model_to_utm.txt"),
            "--soundings",
            &s("soundings.ply"),
            "--out",
            &s(out),
            "--json",
        ]);
        assert!(status.success(), "{stderr}");
        let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
        let coloured = v["coverage"]["coloured"].as_u64().unwrap() as usize;
        let cloud = cloud::read_cloud(&d.join(out)).unwrap();
        assert_eq!(cloud.len(), scene.soundings.len());
        let (err, n) = rmse(&scene, &cloud);
        eprintln!("{cameras}: RMSE {err:.2} over {n} soundings; {stdout}");
        assert_eq!(n, coloured);
        assert!(v["fraction_coloured"].as_f64().unwrap() > 0.6, "{stdout}");
        assert!(err < 10.0, "RMSE {err}");
        assert_eq!(v["coverage"]["images_used"].as_u64().unwrap() as usize, scene.cameras.len());
    }
}

#[test]
fn bad_inputs_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    write_scene(d);
    let s = |p: &str| d.join(p).display().to_string();
    let run = |cameras: &str, images: &str| {
        seafuse(&[
            "colour",
            "--cameras",
            &s(cameras),
            "--images",
            &s(images),
            "--model",
            &s("model.ply"),
            "--model-to-utm",
            &s("model_to_utm.txt"),
            "--soundings",
            &s("soundings.ply"),
            "--out",
            &s("o.ply"),
        ])
    };
    std::fs::write(d.join("bad.xml"), "<document><chunk><sensors/></chunk></document>").unwrap();
    let (status, _, stderr) = run("bad.xml", "photos");
    assert!(!status.success());
    assert!(stderr.contains("bad.xml") && stderr.contains("<cameras>"), "{stderr}");
    let (status, _, stderr) = run("nowhere", "photos");
    assert!(!status.success() && stderr.contains("nowhere"), "{stderr}");
    let (status, _, stderr) = run("cameras.xml", "no-photos");
    assert!(!status.success() && stderr.contains("no-photos"), "{stderr}");
    // A damaged photograph is named.
    std::fs::write(d.join("photos/IMG_0003.png"), b"\x89PNG\r\n\x1a\n broken").unwrap();
    let (status, _, stderr) = run("cameras.xml", "photos");
    assert!(!status.success() && stderr.contains("IMG_0003.png"), "{stderr}");
}

/// A picture of the coloured soundings from above and obliquely, for a
/// person to look at: `SEAFUSE_COLOUR_PICTURE=out.png cargo test ... --
/// --ignored picture`. Side by side: the texture at the soundings' true
/// positions, and the colours `seafuse colour` gave them (black: none).
#[test]
#[ignore]
fn picture() {
    use seafuse_core::colour::{Camera, Pose, RgbImage};
    use seafuse_sim::photos::{render_cloud, scene_lens};
    let Ok(target) = std::env::var("SEAFUSE_COLOUR_PICTURE") else { return };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let scene = write_scene(d);
    let s = |p: &str| d.join(p).display().to_string();
    let (status, _, stderr) = seafuse(&[
        "colour",
        "--cameras",
        &s("cameras.xml"),
        "--images",
        &s("photos"),
        "--model",
        &s("model.ply"),
        "--model-to-utm",
        &s("model_to_utm.txt"),
        "--soundings",
        &s("soundings.ply"),
        "--out",
        &s("c.ply"),
    ]);
    assert!(status.success(), "{stderr}");
    let out = cloud::read_cloud(&d.join("c.ply")).unwrap();
    let truth: Vec<[u8; 3]> = scene
        .soundings_true
        .iter()
        .map(|p| scene.texture(*p).map(|v| v.round().clamp(0.0, 255.0) as u8))
        .collect();
    let mut lens = scene_lens();
    lens.width = 480;
    lens.height = 360;
    lens.fx = 330.0;
    lens.fy = 330.0;
    lens.cx = 240.0;
    lens.cy = 180.0;
    lens.distortion = Default::default();
    let eye = [scene.centre[0] - 5.0, scene.centre[1] - 6.5, scene.seabed_z + 6.0];
    let at = [scene.centre[0], scene.centre[1], scene.seabed_z + 0.5];
    let z = {
        let v = [at[0] - eye[0], at[1] - eye[1], at[2] - eye[2]];
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        v.map(|x| x / n)
    };
    let x = {
        let v = [z[1], -z[0], 0.0];
        let n = (v[0] * v[0] + v[1] * v[1]).sqrt();
        v.map(|c| c / n)
    };
    let y = [z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]];
    let view = Camera {
        label: "view".into(),
        intrinsics: lens,
        pose: Pose { rotation: [x, y, z], centre: eye },
    };
    let a = render_cloud(&view, &scene.soundings, &truth, 0.15, false).unwrap();
    let b =
        render_cloud(&view, &out.positions, out.colours.as_ref().unwrap(), 0.15, false).unwrap();
    let mut pixels = Vec::new();
    for row in 0..360usize {
        pixels.extend_from_slice(&a.pixels[row * 480 * 3..(row + 1) * 480 * 3]);
        pixels.extend_from_slice(&b.pixels[row * 480 * 3..(row + 1) * 480 * 3]);
    }
    let both = RgbImage::new(960, 360, pixels).unwrap();
    std::fs::write(target, encode_png(&both).unwrap()).unwrap();
}
