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
