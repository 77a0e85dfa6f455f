//! Pictures of coloured points from a camera, by splatting: what a person
//! looks at (the report's view of the coloured soundings) and the
//! photographs a simulation takes of a coloured model. A splat renderer
//! rather than a graphics library: it needs no GPU or window on a headless
//! payload computer or CI machine, and it is bit-for-bit deterministic.

use super::{Camera, RgbImage};

/// A photograph of coloured points from `camera` (all on one frame in
/// metres): each point splatted as a square `spacing` metres across, the
/// nearest kept; open water behind, masked (see [`RgbImage::masked`]) when
/// `mask_water`.
pub fn render_points(
    camera: &Camera,
    points: &[[f64; 3]],
    colours: &[[u8; 3]],
    spacing: f64,
    mask_water: bool,
) -> Option<RgbImage> {
    // The lens may come from a camera file: no larger a picture than a
    // photograph may be.
    let pixels = u64::from(camera.intrinsics.width) * u64::from(camera.intrinsics.height);
    if pixels > super::image::MAX_IMAGE_PIXELS {
        return None;
    }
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
    let image = RgbImage::new(w as u32, h as u32, pixels)?;
    if !mask_water {
        return Some(image);
    }
    let water = depth.iter().map(|d| d.is_infinite()).collect();
    image.with_mask(water)
}
