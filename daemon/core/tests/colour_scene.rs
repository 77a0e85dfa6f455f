//! The colouring on a synthetic wreck photographed through a distorting
//! lens: cameras imported from Metashape XML and COLMAP text in a model
//! frame scaled, rotated and offset from the grid, soundings coloured, and
//! the colours checked against the texture where the soundings truly are.

// Coordinates are compared axis by axis.
#![allow(clippy::needless_range_loop)]

use seafuse_core::colour::blend::blend;
use seafuse_core::colour::colmap::parse_colmap;
use seafuse_core::colour::metashape::parse_metashape;
use seafuse_core::colour::{
    Camera, ColourParams, ImageError, ImageSource, RgbImage, colour_soundings,
};
use seafuse_core::transform;
use seafuse_sim::photos::{PhotoScene, render_scene};
use std::path::Path;

/// The rendered photographs, handed out by camera label, counting how many
/// are held at once (the colouring must take one at a time).
struct Frames {
    labels: Vec<String>,
    images: Vec<RgbImage>,
    asked: usize,
}

impl ImageSource for Frames {
    fn image(&mut self, camera: &Camera) -> Result<Option<RgbImage>, ImageError> {
        self.asked += 1;
        let stem = camera.label.trim_end_matches(".png");
        Ok(self.labels.iter().position(|l| l == stem).and_then(|i| self.images.get(i).cloned()))
    }
}

fn scene_and_frames() -> (PhotoScene, Frames) {
    let scene = PhotoScene::new(7, 2, 0.12);
    let images = (0..scene.cameras.len()).map(|i| render_scene(&scene, i).unwrap()).collect();
    let labels = scene.cameras.iter().map(|c| c.label.clone()).collect();
    (scene, Frames { labels, images, asked: 0 })
}

fn rmse(scene: &PhotoScene, colours: &[Option<[u8; 3]>]) -> (f64, usize) {
    let (mut sum, mut n) = (0.0, 0usize);
    for (c, p) in colours.iter().zip(&scene.soundings_true) {
        if let Some(c) = c {
            let t = scene.texture(*p);
            sum += (0..3).map(|k| (f64::from(c[k]) - t[k]).powi(2)).sum::<f64>() / 3.0;
            n += 1;
        }
    }
    ((sum / n.max(1) as f64).sqrt(), n)
}

/// Both exports, read back and placed on the grid, are the true cameras.
#[test]
fn imported_cameras_are_the_true_ones_on_the_grid() {
    let scene = PhotoScene::new(7, 2, 0.5);
    let xml = parse_metashape(Path::new("cameras.xml"), &scene.metashape_xml()).unwrap();
    assert_eq!(xml.unaligned, vec!["IMG_unaligned".to_string()]);
    let colmap = parse_colmap(
        Path::new("cameras.txt"),
        &scene.colmap_cameras(),
        Path::new("images.txt"),
        &scene.colmap_images(),
    )
    .unwrap();
    let probe = [scene.centre[0] + 0.7, scene.centre[1] - 0.4, scene.seabed_z + 0.9];
    for set in [xml, colmap] {
        let on_grid = set.moved(&scene.to_utm).unwrap();
        assert_eq!(on_grid.cameras.len(), scene.cameras.len());
        for (got, want) in on_grid.cameras.iter().zip(&scene.cameras) {
            for k in 0..3 {
                assert!((got.pose.centre[k] - want.pose.centre[k]).abs() < 1e-6);
            }
            let (a, b) = (got.project(probe), want.project(probe));
            match (a, b) {
                (Some(a), Some(b)) => {
                    assert!((a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6, "{a:?} {b:?}")
                }
                (None, None) => {}
                _ => panic!("{}: projection differs: {a:?} vs {b:?}", got.label),
            }
        }
    }
}

#[test]
fn wreck_is_coloured_from_the_photographs_it_is_seen_in() {
    let (scene, mut frames) = scene_and_frames();
    let set = parse_metashape(Path::new("cameras.xml"), &scene.metashape_xml()).unwrap();
    let cameras = set.moved(&scene.to_utm).unwrap().cameras;
    let model: Vec<[f64; 3]> =
        scene.model.iter().map(|p| transform::apply(&scene.to_utm, *p)).collect();
    let params = ColourParams::default();
    let out = colour_soundings(&cameras, &mut frames, &model, &scene.soundings, &params).unwrap();
    let (err, coloured) = rmse(&scene, &out.colours);
    let cov = out.coverage;
    let no_gain: Vec<Option<[u8; 3]>> =
        (0..scene.soundings.len()).map(|i| blend(out.store.views(i), &[])).collect();
    let (err_no_gain, _) = rmse(&scene, &no_gain);
    eprintln!(
        "colour RMSE {err:.2} (without gains {err_no_gain:.2}) over {coloured} of {} soundings; coverage {:.3}, hidden {}, unseen {}",
        scene.soundings.len(),
        cov.fraction_coloured(),
        cov.hidden,
        cov.unseen
    );
    assert_eq!(cov.coloured, coloured);
    assert_eq!(cov.coloured + cov.hidden + cov.unseen, scene.soundings.len());
    assert!(cov.fraction_coloured() > 0.6, "{cov:?}");
    assert!(err < 10.0, "colour RMSE {err}");
    assert!(err < 0.8 * err_no_gain, "gains did not even out exposure: {err} vs {err_no_gain}");
    // Each image asked for at most once.
    assert!(frames.asked <= cameras.len());
    // Views counted.
    for (i, v) in out.views.iter().enumerate() {
        let want = if out.colours[i].is_some() { out.store.views(i).len() } else { 0 };
        assert_eq!(usize::from(*v), want);
    }

    // No sounding takes colour from a camera that cannot see where it is,
    // and the scene does hide soundings from cameras that frame them.
    // "Cannot see" is hidden by more than 5 cm: the photogrammetry points
    // are 4 cm apart and the soundings ±1.5 cm off the surface, so a
    // sounding closer than that behind an edge may be on either face of it.
    let (mut violations, mut edge, mut hidden_pairs) = (Vec::new(), 0usize, 0usize);
    for (i, p) in scene.soundings_true.iter().enumerate() {
        for c in out.cameras_of(i) {
            match scene.hidden_by(c as usize, *p) {
                Some(h) if h > 0.05 => violations.push((i, c, h)),
                Some(h) if h > 0.0 => edge += 1,
                Some(_) => {}
                None => violations.push((i, c, f64::NAN)),
            }
        }
        for (ci, cam) in scene.cameras.iter().enumerate() {
            let near = (0..3).map(|k| (cam.pose.centre[k] - p[k]).powi(2)).sum::<f64>().sqrt()
                < params.max_range_m;
            if near && cam.project(*p).is_some() && !scene.sees(ci, *p) {
                hidden_pairs += 1;
            }
        }
    }
    eprintln!(
        "{hidden_pairs} sounding-camera pairs framed but hidden; {} views hidden by > 5 cm, {edge} by 0.5-5 cm",
        violations.len()
    );
    assert!(hidden_pairs > 1000, "the scene hides too little to test occlusion: {hidden_pairs}");
    assert!(
        violations.is_empty(),
        "coloured by cameras that cannot see them: {:?}",
        &violations[..violations.len().min(10)]
    );
}

/// The COLMAP import colours the same as the Metashape one.
#[test]
fn colmap_cameras_colour_as_metashapes() {
    let (scene, mut frames) = scene_and_frames();
    let colmap = parse_colmap(
        Path::new("cameras.txt"),
        &scene.colmap_cameras(),
        Path::new("images.txt"),
        &scene.colmap_images(),
    )
    .unwrap();
    let cameras = colmap.moved(&scene.to_utm).unwrap().cameras;
    let model: Vec<[f64; 3]> =
        scene.model.iter().map(|p| transform::apply(&scene.to_utm, *p)).collect();
    let out =
        colour_soundings(&cameras, &mut frames, &model, &scene.soundings, &ColourParams::default())
            .unwrap();
    let (err, _) = rmse(&scene, &out.colours);
    assert!(out.coverage.fraction_coloured() > 0.6 && err < 10.0, "{:?} rmse {err}", out.coverage);
}

/// Without the photogrammetry surface nothing occludes: soundings behind
/// the hull then do take colour from cameras that cannot see them, which
/// is what the depth buffer is there to stop (the check above can fail).
#[test]
fn without_the_surface_hidden_soundings_are_miscoloured() {
    let (scene, mut frames) = scene_and_frames();
    let set = parse_metashape(Path::new("cameras.xml"), &scene.metashape_xml()).unwrap();
    let cameras = set.moved(&scene.to_utm).unwrap().cameras;
    let out =
        colour_soundings(&cameras, &mut frames, &[], &scene.soundings, &ColourParams::default())
            .unwrap();
    let violations = (0..scene.soundings.len())
        .filter(|&i| out.cameras_of(i).any(|c| !scene.sees(c as usize, scene.soundings_true[i])))
        .count();
    assert!(violations > 100, "{violations}");
}
