//! Photographs of the scene by ray-casting through the lens, and of any
//! coloured point cloud by splatting it (the demo's photogrammetry model).

use super::PhotoScene;
use seafuse_core::colour::{Camera, RgbImage};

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

/// A photograph of coloured points from `camera` (all on one frame in
/// metres): each point splatted as a square `spacing` metres across, the
/// nearest kept; open water behind.
pub fn render_cloud(
    camera: &Camera,
    points: &[[f64; 3]],
    colours: &[[u8; 3]],
    spacing: f64,
) -> Option<RgbImage> {
    let (w, h) = (camera.intrinsics.width as usize, camera.intrinsics.height as usize);
    let mut depth = vec![f32::INFINITY; w * h];
    let mut pixels = [20u8, 60, 80].repeat(w * h);
    let f = camera.intrinsics.fx.max(camera.intrinsics.fy);
    for (p, c) in points.iter().zip(colours) {
        let Some((u, v, z)) = camera.project(*p) else { continue };
        let r = (0.6 * spacing * f / z).ceil().clamp(0.0, 12.0) as i64;
        let (cu, cv) = (u as i64, v as i64);
        for y in (cv - r).max(0)..=(cv + r).min(h as i64 - 1) {
            for x in (cu - r).max(0)..=(cu + r).min(w as i64 - 1) {
                let i = y as usize * w + x as usize;
                if let Some(d) = depth.get_mut(i)
                    && (z as f32) < *d
                {
                    *d = z as f32;
                    if let Some(px) = pixels.get_mut(3 * i..3 * i + 3) {
                        px.copy_from_slice(c);
                    }
                }
            }
        }
    }
    RgbImage::new(w as u32, h as u32, pixels)
}
