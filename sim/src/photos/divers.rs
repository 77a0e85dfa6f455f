//! The divers' photographs of a wreck, rendered from its coloured
//! photogrammetry model at known poses: the colouring the survey this
//! project automates got to work ("images rendered from the PG cloud"),
//! here with the poses exported as Metashape would, in the model's own
//! frame, so that `seafuse colour` has to place them by registration.
//!
//! The divers swim a lawnmower over the wreck at a fixed stand-off above
//! its highest point. At each stop they take one photograph straight down
//! and one oblique, its direction turning a quarter each stop, so that the
//! fuselage's sides are seen from all four sides.

use super::Mat4;
use crate::SimError;
use seafuse_core::colour::{
    Camera, Distortion, Intrinsics, Pose, RgbImage, encode_png, render_points,
};
use std::path::{Path, PathBuf};

/// How the divers photograph: the lens, the stand-off above the wreck's
/// top and the spacing of their stops (model-frame units), and the tilt of
/// the oblique views.
#[derive(Debug, Clone)]
pub struct DiverPlan {
    pub lens: Intrinsics,
    pub standoff: f64,
    pub spacing: f64,
    pub oblique_deg: f64,
}

impl DiverPlan {
    /// A 1024 × 768 camera with a 70° field across and mild barrel
    /// distortion, 3 m above the wreck, stops 2.5 m apart, obliques at 35°;
    /// `scale` is the model's units per metre.
    pub fn for_scale(scale: f64) -> Self {
        DiverPlan {
            lens: Intrinsics {
                width: 1024,
                height: 768,
                fx: 730.0,
                fy: 730.0,
                skew: 0.0,
                cx: 515.2,
                cy: 380.9,
                distortion: Distortion {
                    radial: [-0.08, 0.02, 0.0, 0.0],
                    rational: [0.0; 3],
                    tangential: [0.0006, -0.0004],
                },
            },
            standoff: 3.0 * scale,
            spacing: 2.5 * scale,
            oblique_deg: 35.0,
        }
    }
}

/// The most stops a plan may make (two photographs each): far more than
/// any dive, few enough that a spacing of nearly zero or a model point at
/// infinity cannot ask for endless cameras.
pub const MAX_STOPS: f64 = 100_000.0;

/// The cameras of `plan` over `model` (its points, model frame), labelled
/// `DIVE_0001`, `DIVE_0002`, … in the order taken. None for an empty
/// model, or one whose extent over the spacing passes [`MAX_STOPS`].
pub fn diver_cameras(model: &[[f64; 3]], plan: &DiverPlan) -> Vec<Camera> {
    let Some(first) = model.first() else { return Vec::new() };
    let (mut lo, mut hi) = (*first, *first);
    for p in model {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let step = plan.spacing.max(f64::EPSILON);
    let (nx, ny) = (((hi[0] - lo[0]) / step).ceil(), ((hi[1] - lo[1]) / step).ceil());
    let stops = (nx + 1.0) * (ny + 1.0);
    if !(stops.is_finite() && stops <= MAX_STOPS && hi[2].is_finite()) {
        return Vec::new();
    }
    let (nx, ny, z) = (nx as usize, ny as usize, hi[2] + plan.standoff);
    let reach = plan.standoff * plan.oblique_deg.to_radians().tan();
    let mut cameras = Vec::new();
    for j in 0..=ny {
        // Back and forth, as a diver swims lines.
        let row: Vec<usize> =
            if j % 2 == 0 { (0..=nx).collect() } else { (0..=nx).rev().collect() };
        for i in row {
            let (x, y) = (lo[0] + i as f64 * step, lo[1] + j as f64 * step);
            let turn = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]][cameras.len() / 2 % 4];
            // The oblique camera stands back from the stop and looks at it.
            let oblique = [x - turn[0] * reach, y - turn[1] * reach, z];
            for (centre, target) in
                [([x, y, z], [x, y, lo[2]]), (oblique, [x, y, z - plan.standoff])]
            {
                cameras.push(Camera {
                    label: format!("DIVE_{:04}", cameras.len() + 1),
                    intrinsics: plan.lens,
                    pose: Pose::looking_at(centre, target),
                });
            }
        }
    }
    cameras
}

/// `camera`'s photograph of the coloured model, each point splatted at
/// the model's point spacing; `None` for a degenerate lens. Where no model
/// point falls the photograph is masked: a real one would show the seabed
/// beyond the model, which the model cannot show, and open water is not
/// the seabed's colour.
pub fn photograph(
    camera: &Camera,
    model: &[[f64; 3]],
    colours: &[[u8; 3]],
    spacing: f64,
) -> Option<RgbImage> {
    render_points(camera, model, colours, spacing, true)
}

/// The divers' photographs written as a survey hands them over:
/// `dir/photos/DIVE_nnnn.png` (RGBA, the mask in the alpha channel) and `dir/cameras.xml` (Metashape, in the model
/// frame). Rendered and written one at a time. Returns the cameras.
pub fn write_photographs(
    dir: &Path,
    model: &[[f64; 3]],
    colours: &[[u8; 3]],
    plan: &DiverPlan,
    spacing: f64,
) -> Result<Vec<Camera>, SimError> {
    let write = |path: PathBuf, bytes: &[u8]| {
        std::fs::write(&path, bytes).map_err(|source| SimError::Write { path, source })
    };
    let photos = dir.join("photos");
    std::fs::create_dir_all(&photos)
        .map_err(|source| SimError::Write { path: photos.clone(), source })?;
    let cameras = diver_cameras(model, plan);
    if cameras.is_empty() {
        return Err(SimError::Write {
            path: dir.join("cameras.xml"),
            source: std::io::Error::other(format!(
                "no photographs: an empty or unbounded model, or stops {} apart make more than {MAX_STOPS}",
                plan.spacing
            )),
        });
    }
    for c in &cameras {
        let path = photos.join(format!("{}.png", c.label));
        let image = photograph(c, model, colours, spacing).ok_or_else(|| SimError::Write {
            path: path.clone(),
            source: std::io::Error::other("the lens has no pixels"),
        })?;
        let png = encode_png(&image).map_err(|e| SimError::Write {
            path: path.clone(),
            source: std::io::Error::other(e),
        })?;
        write(path, &png)?;
    }
    write(dir.join("cameras.xml"), super::metashape_xml(&cameras, &MODEL_CHUNK).as_bytes())?;
    Ok(cameras)
}

/// The identity: the divers' cameras are exported in the model frame
/// itself, as a chunk with no transform of its own.
pub const MODEL_CHUNK: Mat4 =
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plan_covers_the_model_with_nadir_and_turning_obliques() {
        let model: Vec<[f64; 3]> = (0..100)
            .flat_map(|i| (0..50).map(move |j| [f64::from(i) * 0.1, f64::from(j) * 0.1, 0.0]))
            .collect();
        let plan = DiverPlan::for_scale(1.0);
        let cams = diver_cameras(&model, &plan);
        // 5 stops along x (0..=4 × 2.5 m over 9.9 m), 3 along y (over 4.9 m), two photographs each.
        assert_eq!(cams.len(), 5 * 3 * 2);
        let nadir = &cams[0];
        assert_eq!(nadir.pose.rotation[2], [0.0, 0.0, -1.0]);
        // Every oblique looks down at 35° off vertical; the sides turn a quarter per stop.
        let dirs: Vec<[f64; 3]> =
            cams.iter().skip(1).step_by(2).map(|c| c.pose.rotation[2]).collect();
        for d in &dirs {
            assert!((d[2] + 35f64.to_radians().cos()).abs() < 1e-9, "{d:?}");
        }
        assert!(dirs[0][0] > 0.5 && dirs[1][1] > 0.5 && dirs[2][0] < -0.5 && dirs[3][1] < -0.5);
        // Each nadir photograph sees the model point under it, near the image centre.
        for c in cams.iter().step_by(2) {
            let under = [c.pose.centre[0].min(9.9), c.pose.centre[1].min(4.9), 0.0];
            let (u, v, z) = c.project(under).unwrap();
            assert!((z - 3.0).abs() < 1e-9);
            assert!((u - 512.0).abs() < 300.0 && (v - 384.0).abs() < 300.0, "{u} {v}");
        }
        assert!(diver_cameras(&[], &plan).is_empty());
        let tiny = DiverPlan { spacing: 0.0, ..plan.clone() };
        assert!(diver_cameras(&model, &tiny).is_empty());
        let far = [[0.0, 0.0, 0.0], [f64::INFINITY, 0.0, 0.0]];
        assert!(diver_cameras(&far, &plan).is_empty());
    }
}
