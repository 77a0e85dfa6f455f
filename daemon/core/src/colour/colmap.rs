//! COLMAP's text model: `cameras.txt` (`CAMERA_ID MODEL WIDTH HEIGHT
//! PARAMS…`) and `images.txt` (per image two lines: `IMAGE_ID QW QX QY QZ
//! TX TY TZ CAMERA_ID NAME`, then its 2-D points, not needed here). The
//! quaternion and translation take a world point into the camera frame,
//! `X_cam = R X + t`, so the centre is `−Rᵀ t`. The world is the frame of
//! the model COLMAP (or the dense step after it) wrote.

use super::camera::{Camera, Distortion, Intrinsics, Pose};
use super::{CameraError, CameraSet, MAX_CAMERAS};
use std::collections::HashMap;
use std::path::Path;

/// The camera models read, with their parameter counts.
const MODELS: [(&str, usize); 6] = [
    ("SIMPLE_PINHOLE", 3),
    ("PINHOLE", 4),
    ("SIMPLE_RADIAL", 4),
    ("RADIAL", 5),
    ("OPENCV", 8),
    ("FULL_OPENCV", 12),
];

/// Lines that carry data: not blank, not a `#` comment, with their 1-based numbers.
fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

fn number(path: &Path, line: usize, field: &str, word: Option<&str>) -> Result<f64, CameraError> {
    let at = format!("line {line}, {field}");
    let w = word.ok_or_else(|| CameraError::new(path, &at, "missing"))?;
    w.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| CameraError::new(path, &at, format!("{w:?} is not a finite number")))
}

fn whole(path: &Path, line: usize, field: &str, word: Option<&str>) -> Result<u32, CameraError> {
    let at = format!("line {line}, {field}");
    let w = word.ok_or_else(|| CameraError::new(path, &at, "missing"))?;
    w.parse::<u32>()
        .map_err(|_| CameraError::new(path, &at, format!("{w:?} is not a whole number")))
}

/// Reads `cameras.txt`: intrinsics by camera id.
pub fn parse_cameras(path: &Path, text: &str) -> Result<HashMap<u32, Intrinsics>, CameraError> {
    let mut out = HashMap::new();
    for (line, l) in data_lines(text) {
        if out.len() >= MAX_CAMERAS {
            return Err(CameraError::new(
                path,
                format!("line {line}"),
                format!("more than {MAX_CAMERAS} cameras"),
            ));
        }
        let mut w = l.split_whitespace();
        let id = whole(path, line, "CAMERA_ID", w.next())?;
        let model = w.next().unwrap_or("");
        let Some(&(_, count)) = MODELS.iter().find(|(m, _)| *m == model) else {
            let known: Vec<&str> = MODELS.iter().map(|(m, _)| *m).collect();
            return Err(CameraError::new(
                path,
                format!("line {line}, MODEL"),
                format!("camera model {model:?} is not read (read: {})", known.join(", ")),
            ));
        };
        let width = whole(path, line, "WIDTH", w.next())?;
        let height = whole(path, line, "HEIGHT", w.next())?;
        let mut p = Vec::with_capacity(count);
        for k in 0..count {
            p.push(number(path, line, &format!("{model} parameter {}", k + 1), w.next())?);
        }
        if let Some(extra) = w.next() {
            return Err(CameraError::new(
                path,
                format!("line {line}, PARAMS"),
                format!("{model} takes {count} parameters; {extra:?} is one too many"),
            ));
        }
        let intrinsics = intrinsics(model, width, height, &p);
        if let Some(why) = intrinsics.problem() {
            return Err(CameraError::new(path, format!("line {line}"), why));
        }
        if out.insert(id, intrinsics).is_some() {
            return Err(CameraError::new(
                path,
                format!("line {line}, CAMERA_ID"),
                format!("camera {id} is defined twice"),
            ));
        }
    }
    Ok(out)
}

/// COLMAP's parameter order per model (`colmap/src/colmap/sensor/models.h`).
fn intrinsics(model: &str, width: u32, height: u32, p: &[f64]) -> Intrinsics {
    let at = |i: usize| p.get(i).copied().unwrap_or(0.0);
    let (fx, fy, cx, cy, rest) = match model {
        "SIMPLE_PINHOLE" | "SIMPLE_RADIAL" | "RADIAL" => (at(0), at(0), at(1), at(2), 3),
        _ => (at(0), at(1), at(2), at(3), 4),
    };
    let k = |i: usize| at(rest + i);
    let distortion = match model {
        "SIMPLE_RADIAL" => Distortion { radial: [k(0), 0.0, 0.0, 0.0], ..Default::default() },
        "RADIAL" => Distortion { radial: [k(0), k(1), 0.0, 0.0], ..Default::default() },
        "OPENCV" => Distortion {
            radial: [k(0), k(1), 0.0, 0.0],
            tangential: [k(2), k(3)],
            ..Default::default()
        },
        "FULL_OPENCV" => Distortion {
            radial: [k(0), k(1), k(4), 0.0],
            tangential: [k(2), k(3)],
            rational: [k(5), k(6), k(7)],
        },
        _ => Distortion::default(),
    };
    Intrinsics { width, height, fx, fy, skew: 0.0, cx, cy, distortion }
}

/// Reads `images.txt` against the cameras of `cameras.txt`.
pub fn parse_images(
    path: &Path,
    text: &str,
    intrinsics: &HashMap<u32, Intrinsics>,
) -> Result<CameraSet, CameraError> {
    let mut set = CameraSet::default();
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    while let Some((line, l)) = lines.next() {
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        if set.cameras.len() >= MAX_CAMERAS {
            return Err(CameraError::new(
                path,
                format!("line {line}"),
                format!("more than {MAX_CAMERAS} images"),
            ));
        }
        let (head, name) = split_fields(l, 9);
        let mut w = head.into_iter();
        let _id = whole(path, line, "IMAGE_ID", w.next())?;
        let mut q = [0.0; 4];
        for (k, name) in ["QW", "QX", "QY", "QZ"].iter().enumerate() {
            q[k] = number(path, line, name, w.next())?;
        }
        let mut t = [0.0; 3];
        for (k, name) in ["TX", "TY", "TZ"].iter().enumerate() {
            t[k] = number(path, line, name, w.next())?;
        }
        let camera_id = whole(path, line, "CAMERA_ID", w.next())?;
        if name.is_empty() {
            return Err(CameraError::new(path, format!("line {line}, NAME"), "missing"));
        }
        let cam = intrinsics.get(&camera_id).copied().ok_or_else(|| {
            CameraError::new(
                path,
                format!("line {line}, CAMERA_ID"),
                format!("no camera {camera_id} in cameras.txt"),
            )
        })?;
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > 1e-3 {
            return Err(CameraError::new(
                path,
                format!("line {line}, QW QX QY QZ"),
                format!("the rotation quaternion has norm {norm:.6}, not 1"),
            ));
        }
        let rotation = quaternion_matrix(q.map(|v| v / norm));
        let centre = [0, 1, 2].map(|j| -(0..3).map(|i| rotation[i][j] * t[i]).sum::<f64>());
        set.cameras.push(Camera {
            label: name.to_string(),
            intrinsics: cam,
            pose: Pose { rotation, centre },
        });
        // The image's 2-D points follow on the next line (blank when none).
        lines.next();
    }
    if set.cameras.is_empty() {
        return Err(CameraError::new(path, "images", "no image in the file"));
    }
    Ok(set)
}

/// The first `n` whitespace-separated words, and the rest of the line
/// (an image NAME may hold spaces).
fn split_fields(line: &str, n: usize) -> (Vec<&str>, &str) {
    let mut words = Vec::with_capacity(n);
    let mut rest = line.trim_start();
    while words.len() < n && !rest.is_empty() {
        let end = rest.find(char::is_whitespace).unwrap_or(rest.len());
        let (word, tail) = rest.split_at(end);
        words.push(word);
        rest = tail.trim_start();
    }
    (words, rest.trim_end())
}

/// The rotation of a unit quaternion (w, x, y, z), Hamilton convention as COLMAP's.
pub fn quaternion_matrix([w, x, y, z]: [f64; 4]) -> [[f64; 3]; 3] {
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// Both files of a text model.
pub fn parse_colmap(
    cameras_path: &Path,
    cameras_text: &str,
    images_path: &Path,
    images_text: &str,
) -> Result<CameraSet, CameraError> {
    let intrinsics = parse_cameras(cameras_path, cameras_text)?;
    parse_images(images_path, images_text, &intrinsics)
}
