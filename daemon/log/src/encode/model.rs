//! The photogrammetry model as `/model/points` logs it (see `model.rs`):
//! pure, so the service builds it on the model thread, off the ping path.

/// Points logged at most: a dense model is thinned by a whole stride, so
/// the message (16 B a point, base64 in JSON) stays about 22 MB: it is
/// one message a viewer is sent whole when it subscribes.
pub const MAX_MODEL_POINTS: usize = 1 << 20;

/// The model as it is logged: points in the `model` frame and where that
/// frame lies on the UTM grid.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelRecord {
    pub points: Vec<[f32; 3]>,
    /// Red, green, blue per point of `points`, when the model has colours.
    pub colours: Option<Vec<[u8; 3]>>,
    /// Points in the model file (more than `points` when thinned).
    pub model_points: usize,
    pub stride: usize,
    /// The `model` frame's origin on the grid: easting, northing, height.
    pub origin_utm: [f64; 3],
    /// Its rotation on the grid (x, y, z, w).
    pub rotation: [f64; 4],
}

impl ModelRecord {
    /// Bytes it holds (points and colours), for a log queue's bound.
    pub fn bytes(&self) -> usize {
        self.points.len() * std::mem::size_of::<[f32; 3]>()
            + self.colours.as_ref().map_or(0, |c| c.len() * 3)
    }

    /// From the model's points (model frame) and its placement
    /// (`model_to_utm`, row-major; `None`: the points are on the grid).
    /// `colours`, one per position, are kept if there are as many.
    pub fn new(
        positions: &[[f64; 3]],
        colours: Option<&[[u8; 3]]>,
        model_to_utm: Option<&[[f64; 4]; 4]>,
    ) -> Self {
        let identity = [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let m = model_to_utm.unwrap_or(&identity);
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in positions.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let c: [f64; 3] = std::array::from_fn(|k| {
            let v = (0.5 * (lo[k] + hi[k])).round();
            if v.is_finite() { v } else { 0.0 }
        });
        // Columns of the linear part: scale times a rotation (rigid placements).
        let scale = (m[0][0].powi(2) + m[1][0].powi(2) + m[2][0].powi(2)).sqrt();
        let scale = if scale.is_finite() && scale > 0.0 { scale } else { 1.0 };
        let r: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| m[i][j] / scale));
        let stride = positions.len().div_ceil(MAX_MODEL_POINTS).max(1);
        let points = positions
            .iter()
            .step_by(stride)
            .map(|p| std::array::from_fn(|k| (scale * (p[k] - c[k])) as f32))
            .collect();
        let colours = colours
            .filter(|c| c.len() == positions.len())
            .map(|c| c.iter().step_by(stride).copied().collect());
        let origin_utm =
            std::array::from_fn(|i| m[i][0] * c[0] + m[i][1] * c[1] + m[i][2] * c[2] + m[i][3]);
        ModelRecord {
            points,
            colours,
            model_points: positions.len(),
            stride,
            origin_utm,
            rotation: quaternion(&r),
        }
    }
}

/// The quaternion (x, y, z, w) of a rotation matrix (Shepperd's method).
fn quaternion(r: &[[f64; 3]; 3]) -> [f64; 4] {
    let t = r[0][0] + r[1][1] + r[2][2];
    let q = if t > 0.0 {
        let s = (t + 1.0).sqrt() * 2.0;
        [(r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s, 0.25 * s]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 2.0;
        [0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s, (r[2][1] - r[1][2]) / s]
    } else if r[1][1] > r[2][2] {
        let s = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 2.0;
        [(r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s, (r[0][2] - r[2][0]) / s]
    } else {
        let s = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 2.0;
        [(r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s, (r[1][0] - r[0][1]) / s]
    };
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if n.is_finite() && n > 0.0 { q.map(|v| v / n) } else { [0.0, 0.0, 0.0, 1.0] }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_placed_model_is_local_and_its_frame_carries_the_placement() {
        let pts = [[0.0, 0.0, 0.0], [10.0, 4.0, -2.0], [f64::NAN, 0.0, 0.0]];
        // 90° counter-clockwise, scale 2, at (500000, 4e6, -30).
        let m = [
            [0.0, -2.0, 0.0, 500_000.0],
            [2.0, 0.0, 0.0, 4_000_000.0],
            [0.0, 0.0, 2.0, -30.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let r = ModelRecord::new(&pts, Some(&[[1, 2, 3]; 3]), Some(&m));
        assert_eq!(r.colours.as_deref(), Some(&[[1, 2, 3]; 3][..]));
        assert_eq!((r.points.len(), r.model_points, r.stride), (3, 3, 1));
        assert_eq!(r.points[0], [-10.0, -4.0, 2.0]);
        assert_eq!(r.origin_utm, [500_000.0 - 4.0, 4_000_010.0, -32.0]);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let q = r.rotation;
        assert!((q[2] - s).abs() < 1e-12 && (q[3] - s).abs() < 1e-12, "{q:?}");
    }
}
