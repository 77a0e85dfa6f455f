//! A camera as the colouring sees it: intrinsics with the full Brown lens
//! model (radial k1–k4 and an OpenCV rational denominator, tangential p1 p2,
//! affinity and skew), and a pose on the survey's grid.
//!
//! Conventions, shared by Metashape and COLMAP: the camera looks along +z,
//! x to the right of the image, y down; pixel coordinates start at the
//! top-left corner of the top-left pixel, so that pixel (i, j) has its
//! centre at (i + 0.5, j + 0.5). Tangential terms are kept in OpenCV's
//! order (Metashape's P1 and P2 are swapped on import).

/// Lens distortion on normalised image coordinates (x = X/Z, y = Y/Z).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Radial numerator: k1 r² + k2 r⁴ + k3 r⁶ + k4 r⁸.
    pub radial: [f64; 4],
    /// Rational denominator (OpenCV k4–k6): 1 + d1 r² + d2 r⁴ + d3 r⁶.
    pub rational: [f64; 3],
    /// OpenCV p1, p2.
    pub tangential: [f64; 2],
}

impl Distortion {
    /// Distorted normalised coordinates of an ideal (pinhole) direction.
    pub fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let [k1, k2, k3, k4] = self.radial;
        let [d1, d2, d3] = self.rational;
        let [p1, p2] = self.tangential;
        let num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * (k3 + r2 * k4)));
        let den = 1.0 + r2 * (d1 + r2 * (d2 + r2 * d3));
        let radial = num / den;
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        (xd, yd)
    }

    /// The ideal coordinates that distort to `(xd, yd)`, by Newton's method
    /// on the 2×2 Jacobian (numerical); `None` when it does not converge,
    /// as happens outside the region where the lens model is one-to-one.
    pub fn remove(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let (fx, fy) = self.apply(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-12 && ey.abs() < 1e-12 {
                return Some((x, y));
            }
            let h = 1e-7;
            let (ax, ay) = self.apply(x + h, y);
            let (bx, by) = self.apply(x, y + h);
            let (j11, j21, j12, j22) = ((ax - fx) / h, (ay - fy) / h, (bx - fx) / h, (by - fy) / h);
            let det = j11 * j22 - j12 * j21;
            if !det.is_finite() || det.abs() < 1e-12 {
                return None;
            }
            x -= (j22 * ex - j12 * ey) / det;
            y -= (-j21 * ex + j11 * ey) / det;
            if !x.is_finite() || !y.is_finite() {
                return None;
            }
        }
        let (fx, fy) = self.apply(x, y);
        ((fx - xd).abs() < 1e-9 && (fy - yd).abs() < 1e-9).then_some((x, y))
    }
}

/// What the lens and sensor do to a direction in the camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Image size in pixels, as calibrated.
    pub width: u32,
    pub height: u32,
    /// Focal lengths in pixels (Metashape: fx = f + b1, fy = f).
    pub fx: f64,
    pub fy: f64,
    /// Skew in pixels (Metashape b2): u gains `skew · y`.
    pub skew: f64,
    /// Principal point in pixels from the top-left corner of the image.
    pub cx: f64,
    pub cy: f64,
    pub distortion: Distortion,
}

impl Intrinsics {
    /// Pixel coordinates of a point in the camera frame, `None` behind the
    /// camera or outside the image.
    pub fn project(&self, p: [f64; 3]) -> Option<(f64, f64)> {
        if p[2] <= 1e-9 {
            return None;
        }
        let (x, y) = (p[0] / p[2], p[1] / p[2]);
        // Far outside the field of view the polynomial folds back into the
        // image; a lens this wide is not a survey camera's.
        if x * x + y * y > self.max_field2() {
            return None;
        }
        let (xd, yd) = self.distortion.apply(x, y);
        let u = self.cx + self.fx * xd + self.skew * yd;
        let v = self.cy + self.fy * yd;
        let inside =
            u >= 0.0 && v >= 0.0 && u < f64::from(self.width) && v < f64::from(self.height);
        inside.then_some((u, v))
    }

    /// The direction (camera frame, z = 1) seen at pixel coordinates `(u, v)`.
    pub fn ray(&self, u: f64, v: f64) -> Option<[f64; 3]> {
        let yd = (v - self.cy) / self.fy;
        let xd = (u - self.cx - self.skew * yd) / self.fx;
        let (x, y) = self.distortion.remove(xd, yd)?;
        Some([x, y, 1.0])
    }

    /// The squared tangent of the widest ideal direction still taken: the
    /// image corners' field through a pinhole, with room for a barrel lens
    /// (1.5 times the tangent). Computed per projection, so kept to
    /// arithmetic: undistorting the corners costs a Newton solve each.
    fn max_field2(&self) -> f64 {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let tan2 = |u: f64, v: f64| {
            let x = (u - self.cx) / self.fx;
            let y = (v - self.cy) / self.fy;
            x * x + y * y
        };
        tan2(0.0, 0.0).max(tan2(w, 0.0)).max(tan2(0.0, h)).max(tan2(w, h)) * 2.25
    }

    /// Checks that the numbers describe a camera; the reason otherwise.
    pub fn problem(&self) -> Option<String> {
        let finite = [self.fx, self.fy, self.skew, self.cx, self.cy]
            .into_iter()
            .chain(self.distortion.radial)
            .chain(self.distortion.rational)
            .chain(self.distortion.tangential)
            .all(f64::is_finite);
        if !finite {
            Some("a calibration value is not a finite number".into())
        } else if self.width == 0 || self.height == 0 {
            Some(format!("image size {}×{} is empty", self.width, self.height))
        } else if self.fx <= 0.0 || self.fy <= 0.0 {
            Some(format!("focal length fx {} fy {} is not positive", self.fx, self.fy))
        } else {
            None
        }
    }
}

/// Where a camera was: world → camera rotation and the centre, both on
/// the frame the colouring works in (the model's, or the UTM grid).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rows are the camera's x, y, z axes in world coordinates.
    pub rotation: [[f64; 3]; 3],
    pub centre: [f64; 3],
}

impl Pose {
    /// A camera at `centre` looking at `target`, its image x axis level
    /// (the y axis when it looks straight down): how a viewer or a diver
    /// holds a camera.
    pub fn looking_at(centre: [f64; 3], target: [f64; 3]) -> Pose {
        let norm = |v: [f64; 3]| {
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if n > 0.0 { v.map(|x| x / n) } else { [0.0, 0.0, 1.0] }
        };
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
        };
        let z = norm([0, 1, 2].map(|k| target[k] - centre[k]));
        let up = if z[2].abs() > 0.99 { [0.0, 1.0, 0.0] } else { [0.0, 0.0, 1.0] };
        let x = norm(cross(z, up));
        let y = cross(z, x);
        Pose { rotation: [x, y, z], centre }
    }

    /// A world point in the camera frame.
    pub fn to_camera(&self, p: [f64; 3]) -> [f64; 3] {
        let d = [p[0] - self.centre[0], p[1] - self.centre[1], p[2] - self.centre[2]];
        let r = &self.rotation;
        [0, 1, 2].map(|i| r[i][0] * d[0] + r[i][1] * d[1] + r[i][2] * d[2])
    }

    /// The camera-frame direction `d` in world coordinates.
    pub fn to_world_direction(&self, d: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        [0, 1, 2].map(|j| r[0][j] * d[0] + r[1][j] * d[1] + r[2][j] * d[2])
    }

    /// The pose after the placement `m` (4×4, its rotation part `S · R`
    /// with `S` a map projection's scale, see [`grid_rotation`]) moved the
    /// world: the centre moves with it, the rotation loses `R`. `None`
    /// when `m` is no such placement (a shear, a reflection, or no scale
    /// at all): such a frame has no camera poses in it.
    pub fn moved(&self, m: &[[f64; 4]; 4]) -> Option<Pose> {
        let (_, r) = grid_rotation(m)?;
        let c = crate::transform::apply(m, self.centre);
        // R_new = R_old · Rᵀ: a world vector v' = R v has camera coordinates R_old v.
        let old = &self.rotation;
        let rotation =
            [0, 1, 2].map(|i| [0, 1, 2].map(|j| (0..3).map(|k| old[i][k] * r[j][k]).sum::<f64>()));
        Some(Pose { rotation, centre: c })
    }
}

/// The scale and rotation of a similarity's 3×3 part, `None` when the part
/// is not `s · R` with `R` a proper rotation (to 1e-4 relative).
pub fn similarity_rotation(m: &[[f64; 4]; 4]) -> Option<(f64, [[f64; 3]; 3])> {
    let a = [0, 1, 2].map(|i| [m[i][0], m[i][1], m[i][2]]);
    let det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    if !det.is_finite() || det <= 0.0 {
        return None;
    }
    let s = det.cbrt();
    let r = a.map(|row| row.map(|v| v / s));
    rotation_problem(&r).is_none().then_some((s, r))
}

/// The scale and rotation of a model's placement on a map grid: `S · R`
/// with `R` a proper rotation and `S` a scale per grid axis. A placement on
/// UTM carries the projection's point scale factor (0.9996 on the central
/// meridian) on the horizontal axes only, so it is not a similarity, yet
/// its rows are `R`'s scaled; each row is normalised by its own length.
/// The axes' scales may differ by [`GRID_SCALE_SPREAD`] at most: more than
/// UTM's within its zone (0.9996 to about 1.001 against an unscaled
/// vertical) and less than a mistake. Returns the mean scale and `R`. The
/// camera model stays a pinhole on the grid: UTM's 0.04 % moves a point
/// 3 m from the camera by about a millimetre.
pub fn grid_rotation(m: &[[f64; 4]; 4]) -> Option<(f64, [[f64; 3]; 3])> {
    let rows = [0, 1, 2].map(|i| [m[i][0], m[i][1], m[i][2]]);
    let norms = rows.map(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt());
    let (lo, hi) = (
        norms.iter().copied().fold(f64::INFINITY, f64::min),
        norms.iter().copied().fold(0.0, f64::max),
    );
    if !(lo.is_finite() && lo > 0.0 && hi <= lo * (1.0 + GRID_SCALE_SPREAD)) {
        return None;
    }
    let r = [0, 1, 2].map(|i| rows[i].map(|v| v / norms[i]));
    rotation_problem(&r).is_none().then_some(((norms[0] + norms[1] + norms[2]) / 3.0, r))
}

/// How far apart a placement's per-axis scales may be (relative).
pub const GRID_SCALE_SPREAD: f64 = 0.003;

/// Why a 3×3 matrix is not a rotation, if it is not (orthonormal rows to
/// 1e-4, determinant +1): a solver's export that fails this is the kind of
/// "inconsistent rotation" that kept the survey's photographs off the MBES.
pub fn rotation_problem(r: &[[f64; 3]; 3]) -> Option<String> {
    for i in 0..3 {
        for j in 0..3 {
            let dot: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
            let want = if i == j { 1.0 } else { 0.0 };
            if !dot.is_finite() || (dot - want).abs() > 1e-4 {
                return Some(format!("rows {i} and {j} have dot product {dot:.6}, not {want}"));
            }
        }
    }
    let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    (det < 0.0).then(|| "it is a reflection (determinant −1)".to_string())
}

/// One photograph's camera: its label (the image it was solved from), its
/// intrinsics and its pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub label: String,
    pub intrinsics: Intrinsics,
    pub pose: Pose,
}

impl Camera {
    /// A world point's pixel coordinates and its depth along the optical axis.
    pub fn project(&self, p: [f64; 3]) -> Option<(f64, f64, f64)> {
        let c = self.pose.to_camera(p);
        let (u, v) = self.intrinsics.project(c)?;
        Some((u, v, c[2]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A placement as `seafuse demo` writes it: a small rotation about the
    /// vertical, the UTM point scale factor on the horizontal axes only.
    fn on_utm(k: f64, yaw: f64) -> [[f64; 4]; 4] {
        let (s, c) = yaw.sin_cos();
        [
            [k * c, -k * s, 0.0, 461_610.5],
            [k * s, k * c, 0.0, 3_964_177.6],
            [0.0, 0.0, 1.0, -57.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    #[test]
    fn a_placement_with_the_grid_scale_factor_moves_cameras() {
        let m = on_utm(0.9996, -0.00434);
        // Not a similarity: the vertical is not scaled.
        assert!(similarity_rotation(&m).is_none());
        let (s, r) = grid_rotation(&m).unwrap();
        assert!((s - (2.0 * 0.9996 + 1.0) / 3.0).abs() < 1e-12);
        assert!(rotation_problem(&r).is_none());
        let pose = Pose::looking_at([1.0, 2.0, 5.0], [1.0, 2.0, 0.0]);
        let moved = pose.moved(&m).unwrap();
        assert_eq!(moved.centre, crate::transform::apply(&m, pose.centre));
        // Still looking straight down.
        assert!((moved.rotation[2][2] + 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_placement_that_stretches_one_axis_or_mirrors_is_refused() {
        assert!(grid_rotation(&on_utm(0.995, 0.3)).is_none());
        assert!(grid_rotation(&on_utm(1.001, 0.3)).is_some());
        let mut mirrored = on_utm(1.0, 0.3);
        mirrored[2][2] = -1.0;
        assert!(grid_rotation(&mirrored).is_none());
        let mut sheared = on_utm(1.0, 0.0);
        sheared[0][1] = 0.005;
        assert!(grid_rotation(&sheared).is_none());
        assert!(grid_rotation(&[[0.0; 4]; 4]).is_none());
    }
}
