//! Photographs of the scene by ray-casting through the lens.

use super::PhotoScene;
use seafuse_core::colour::RgbImage;

/// Camera `ci`'s photograph of the scene: each pixel the mean of 2×2 rays
/// through the lens model, times the photograph's gains; open water where
/// a ray meets nothing.
pub fn render_scene(scene: &PhotoScene, ci: usize) -> Option<RgbImage> {
    let cam = scene.cameras.get(ci)?;
    let gain = scene.gains.get(ci).copied().unwrap_or([1.0; 3]);
    let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
    let mut pixels = Vec::with_capacity(3 * (w * h) as usize);
    for j in 0..h {
        for i in 0..w {
            let mut sum = [0.0; 3];
            for (du, dv) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                let colour = cam
                    .intrinsics
                    .ray(f64::from(i) + du, f64::from(j) + dv)
                    .and_then(|r| {
                        let n = (r[0] * r[0] + r[1] * r[1] + 1.0).sqrt();
                        let d = cam.pose.to_world_direction(r.map(|x| x / n));
                        let c = cam.pose.centre;
                        let t = scene.cast(c, d)?;
                        Some(scene.texture([0, 1, 2].map(|k| c[k] + t * d[k])))
                    })
                    .unwrap_or([20.0, 60.0, 80.0]);
                for k in 0..3 {
                    sum[k] += colour[k] * 0.25;
                }
            }
            pixels.extend((0..3).map(|k| (sum[k] * gain[k]).round().clamp(0.0, 255.0) as u8));
        }
    }
    RgbImage::new(w, h, pixels)
}
