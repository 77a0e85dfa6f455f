//! The scene's cameras as a solver exports them: Agisoft Metashape XML (in
//! the chunk frame, with the chunk transform) and COLMAP text (in the
//! model frame).

use super::{Mat4, PhotoScene};
use seafuse_core::colour::Camera;
use seafuse_core::transform;
use std::fmt::Write;

/// A rotation matrix as a unit quaternion (w, x, y, z), w ≥ 0.
fn quaternion(r: &[[f64; 3]; 3]) -> [f64; 4] {
    let t = r[0][0] + r[1][1] + r[2][2];
    let q = if t > 0.0 {
        let s = 0.5 / (t + 1.0).sqrt();
        [0.25 / s, (r[2][1] - r[1][2]) * s, (r[0][2] - r[2][0]) * s, (r[1][0] - r[0][1]) * s]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = 2.0 * (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt();
        [(r[2][1] - r[1][2]) / s, 0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s]
    } else if r[1][1] > r[2][2] {
        let s = 2.0 * (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt();
        [(r[0][2] - r[2][0]) / s, (r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s]
    } else {
        let s = 2.0 * (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt();
        [(r[1][0] - r[0][1]) / s, (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s]
    };
    let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
    q.map(|v| v * sign)
}

fn multiply(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    [0, 1, 2, 3].map(|i| [0, 1, 2, 3].map(|j| (0..4).map(|k| a[i][k] * b[k][j]).sum()))
}

fn scale_of(m: &[[f64; 4]; 4]) -> f64 {
    seafuse_core::colour::camera::similarity_rotation(m).map_or(1.0, |(s, _)| s)
}

fn models(scene: &PhotoScene) -> Vec<Camera> {
    (0..scene.cameras.len()).filter_map(|i| scene.camera_in_model(i)).collect()
}

impl PhotoScene {
    /// The cameras as Metashape's camera XML.
    pub fn metashape_xml(&self) -> String {
        metashape_xml(&models(self), &self.chunk)
    }
}

/// Cameras in a model frame as Metashape's camera XML, whose chunk frame is
/// `chunk` (chunk → model, a similarity); one sensor, the first camera's,
/// and one camera with no transform, as Metashape lists a photograph it
/// could not align.
pub fn metashape_xml(cameras: &[Camera], chunk: &Mat4) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<document version=\"1.5.0\">\n  <chunk label=\"Wreck\" enabled=\"true\">\n    <sensors next_id=\"1\">\n",
    );
    if let Some(c) = cameras.first() {
        let i = &c.intrinsics;
        let d = &i.distortion;
        let _ = write!(
            s,
            "      <sensor id=\"0\" label=\"diver camera\" type=\"frame\">\n        <resolution width=\"{}\" height=\"{}\"/>\n        <calibration type=\"frame\" class=\"adjusted\">\n          <resolution width=\"{}\" height=\"{}\"/>\n          <f>{}</f>\n          <cx>{}</cx>\n          <cy>{}</cy>\n          <b1>{}</b1>\n          <b2>{}</b2>\n          <k1>{}</k1>\n          <k2>{}</k2>\n          <k3>{}</k3>\n          <k4>{}</k4>\n          <p1>{}</p1>\n          <p2>{}</p2>\n        </calibration>\n      </sensor>\n",
            i.width,
            i.height,
            i.width,
            i.height,
            i.fy,
            i.cx - f64::from(i.width) * 0.5,
            i.cy - f64::from(i.height) * 0.5,
            i.fx - i.fy,
            i.skew,
            d.radial[0],
            d.radial[1],
            d.radial[2],
            d.radial[3],
            d.tangential[1],
            d.tangential[0],
        );
    }
    s.push_str("    </sensors>\n    <cameras next_id=\"0\" next_group_id=\"0\">\n");
    let to_chunk = transform::inverse(chunk).unwrap_or(transform::IDENTITY);
    for (id, c) in cameras.iter().enumerate() {
        // Camera → model, then into the chunk frame with its scale taken out
        // (Metashape's camera transforms are rigid; the chunk holds the scale).
        let r = &c.pose.rotation;
        let m = [0, 1, 2, 3].map(|i| {
            if i == 3 {
                [0.0, 0.0, 0.0, 1.0]
            } else {
                [r[0][i], r[1][i], r[2][i], c.pose.centre[i]]
            }
        });
        let in_chunk = multiply(&to_chunk, &m);
        let scale = scale_of(chunk);
        let flat: Vec<String> = (0..16)
            .map(|k| {
                let (i, j) = (k / 4, k % 4);
                let v = if i < 3 && j < 3 { in_chunk[i][j] * scale } else { in_chunk[i][j] };
                format!("{v:.15}")
            })
            .collect();
        let _ = write!(
            s,
            "      <camera id=\"{id}\" sensor_id=\"0\" label=\"{}\">\n        <transform>{}</transform>\n      </camera>\n",
            c.label,
            flat.join(" ")
        );
    }
    s.push_str(
        "      <camera id=\"9999\" sensor_id=\"0\" label=\"IMG_unaligned\"/>\n    </cameras>\n",
    );
    let (_, rot) = seafuse_core::colour::camera::similarity_rotation(chunk)
        .unwrap_or((1.0, [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]));
    let rot: Vec<String> = rot.iter().flatten().map(|v| format!("{v:.15}")).collect();
    let _ = write!(
        s,
        "    <transform>\n      <rotation locked=\"false\">{}</rotation>\n      <translation locked=\"false\">{:.15} {:.15} {:.15}</translation>\n      <scale locked=\"false\">{:.15}</scale>\n    </transform>\n  </chunk>\n</document>\n",
        rot.join(" "),
        chunk[0][3],
        chunk[1][3],
        chunk[2][3],
        scale_of(chunk)
    );
    s
}

impl PhotoScene {
    /// COLMAP's `cameras.txt` (one OPENCV camera).
    pub fn colmap_cameras(&self) -> String {
        let mut s = String::from(
            "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n# Number of cameras: 1\n",
        );
        if let Some(c) = self.cameras.first() {
            let i = &c.intrinsics;
            let d = &i.distortion;
            let _ = writeln!(
                s,
                "1 OPENCV {} {} {} {} {} {} {} {} {} {}",
                i.width,
                i.height,
                i.fx,
                i.fy,
                i.cx,
                i.cy,
                d.radial[0],
                d.radial[1],
                d.tangential[0],
                d.tangential[1]
            );
        }
        s
    }

    /// COLMAP's `images.txt`.
    pub fn colmap_images(&self) -> String {
        let mut s = String::from(
            "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n",
        );
        for (id, c) in models(self).iter().enumerate() {
            let r = &c.pose.rotation;
            let q = quaternion(r);
            let t = [0, 1, 2].map(|i| -(0..3).map(|j| r[i][j] * c.pose.centre[j]).sum::<f64>());
            let _ = writeln!(
                s,
                "{} {:.15} {:.15} {:.15} {:.15} {:.15} {:.15} {:.15} 1 {}.png\n",
                id + 1,
                q[0],
                q[1],
                q[2],
                q[3],
                t[0],
                t[1],
                t[2],
                c.label
            );
        }
        s
    }
}
