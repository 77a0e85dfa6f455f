//! Agisoft Metashape's camera export (File › Export › Cameras, Agisoft
//! XML): sensors with their calibration, cameras with their 4×4 transform
//! (camera → chunk), components with theirs (Metashape 1.6 on), and the
//! chunk's transform (rotation, translation, scale) onto the frame the
//! model was exported in. A camera's pose in the model frame is
//! `chunk · component · camera`.
//!
//! Metashape's frame model (its manual, appendix C): `x = X/Z`, `y = Y/Z`,
//! radial `1 + k1 r² + … + k4 r⁸`, tangential with P1 and P2 in the order
//! opposite to OpenCV's, `u = w/2 + cx + x'(f + b1) + y' b2`,
//! `v = h/2 + cy + y' f`.

use super::camera::{Camera, Distortion, Intrinsics, Pose, similarity_rotation};
use super::{CameraError, CameraSet, MAX_CAMERAS};
use roxmltree::{Document, Node, ParsingOptions};
use std::collections::HashMap;
use std::path::Path;

type Mat4 = [[f64; 4]; 4];

/// The most XML nodes a camera file may have: ~40 per camera, for
/// [`MAX_CAMERAS`], with room for sensors and metadata.
const MAX_NODES: u32 = 8_000_000;

/// Reads a Metashape camera XML document. `path` names the file in errors.
pub fn parse_metashape(path: &Path, text: &str) -> Result<CameraSet, CameraError> {
    let err = |at: &str, reason: String| CameraError::new(path, at, reason);
    let options = ParsingOptions { allow_dtd: false, nodes_limit: MAX_NODES };
    let doc = Document::parse_with_options(text, options)
        .map_err(|e| err("XML", format!("not a well-formed XML document: {e}")))?;
    let root = doc.root_element();
    if root.tag_name().name() != "document" {
        return Err(err(
            "root element",
            format!("<{}> is not a Metashape <document>", root.tag_name().name()),
        ));
    }
    let chunk = child(root, "chunk")
        .ok_or_else(|| err("<document>", "no <chunk> element: not a camera export".into()))?;
    let chunk_transform = match child(chunk, "transform") {
        Some(t) => similarity(path, "<chunk><transform>", t)?,
        None => crate::transform::IDENTITY,
    };
    let sensors = sensors(path, chunk)?;
    let components = components(path, chunk)?;
    let cameras_node =
        child(chunk, "cameras").ok_or_else(|| err("<chunk>", "no <cameras> element".into()))?;
    let mut set = CameraSet::default();
    // Cameras sit in <cameras> directly or in its <group>s.
    let nodes = cameras_node.descendants().filter(|n| n.has_tag_name("camera"));
    for node in nodes {
        if set.cameras.len() + set.unaligned.len() >= MAX_CAMERAS {
            return Err(err("<cameras>", format!("more than {MAX_CAMERAS} cameras")));
        }
        let label = node.attribute("label").unwrap_or("").to_string();
        let at = format!("camera {label:?}");
        if label.is_empty() {
            return Err(err(&at, "no label (the image it was solved from)".into()));
        }
        let Some(transform) = child(node, "transform") else {
            set.unaligned.push(label);
            continue;
        };
        let camera_m = matrix16(path, &format!("{at} <transform>"), transform)?;
        let sensor_id =
            node.attribute("sensor_id").ok_or_else(|| err(&at, "no sensor_id attribute".into()))?;
        let intrinsics = sensors.get(sensor_id).copied().ok_or_else(|| {
            err(&format!("{at} sensor_id"), format!("no sensor with id {sensor_id:?}"))
        })?;
        let component = match node.attribute("component_id") {
            Some(id) => components.get(id).copied().ok_or_else(|| {
                err(&format!("{at} component_id"), format!("no component with id {id:?}"))
            })?,
            None => crate::transform::IDENTITY,
        };
        let world = mul(&chunk_transform, &mul(&component, &camera_m));
        let (_, r) = similarity_rotation(&world).ok_or_else(|| {
            err(
                &format!("{at} <transform>"),
                "the camera's rotation is not a rotation once the chunk and component transforms are applied".into(),
            )
        })?;
        // `r` takes camera axes to world axes; the pose wants the reverse.
        let rotation = [0, 1, 2].map(|i| [0, 1, 2].map(|j| r[j][i]));
        let centre = [world[0][3], world[1][3], world[2][3]];
        set.cameras.push(Camera { label, intrinsics, pose: Pose { rotation, centre } });
    }
    if set.cameras.is_empty() {
        return Err(err("<cameras>", "no aligned camera (none has a <transform>)".into()));
    }
    Ok(set)
}

fn child<'a, 'i>(node: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
    node.children().find(|n| n.has_tag_name(name))
}

fn numbers(path: &Path, at: &str, node: Node) -> Result<Vec<f64>, CameraError> {
    let text = node.text().unwrap_or("");
    text.split_whitespace()
        .take(17)
        .map(|w| {
            w.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| CameraError::new(path, at, format!("{w:?} is not a finite number")))
        })
        .collect()
}

fn exact<const N: usize>(path: &Path, at: &str, node: Node) -> Result<[f64; N], CameraError> {
    let v = numbers(path, at, node)?;
    let found = node.text().unwrap_or("").split_whitespace().count();
    v.try_into()
        .map_err(|_| CameraError::new(path, at, format!("expected {N} numbers, found {found}")))
}

fn matrix16(path: &Path, at: &str, node: Node) -> Result<Mat4, CameraError> {
    let flat: [f64; 16] = exact(path, at, node)?;
    let m = crate::transform::from_flat(&flat);
    if m[3] != [0.0, 0.0, 0.0, 1.0] {
        return Err(CameraError::new(path, at, "the last row is not 0 0 0 1".to_string()));
    }
    Ok(m)
}

/// A `<transform>` of `<rotation>` (9), `<translation>` (3), `<scale>` (1),
/// each optional, as one 4×4 matrix.
fn similarity(path: &Path, at: &str, node: Node) -> Result<Mat4, CameraError> {
    let mut r = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let (mut t, mut s) = ([0.0; 3], 1.0);
    if let Some(n) = child(node, "rotation") {
        let v: [f64; 9] = exact(path, &format!("{at} <rotation>"), n)?;
        r = [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]];
        if let Some(why) = super::camera::rotation_problem(&r) {
            return Err(CameraError::new(path, format!("{at} <rotation>"), why));
        }
    }
    if let Some(n) = child(node, "translation") {
        t = exact(path, &format!("{at} <translation>"), n)?;
    }
    if let Some(n) = child(node, "scale") {
        let [v] = exact(path, &format!("{at} <scale>"), n)?;
        if v <= 0.0 {
            return Err(CameraError::new(
                path,
                format!("{at} <scale>"),
                format!("{v} is not positive"),
            ));
        }
        s = v;
    }
    Ok([0, 1, 2, 3].map(|i| {
        if i == 3 { [0.0, 0.0, 0.0, 1.0] } else { [s * r[i][0], s * r[i][1], s * r[i][2], t[i]] }
    }))
}

fn mul(a: &Mat4, b: &Mat4) -> Mat4 {
    [0, 1, 2, 3].map(|i| [0, 1, 2, 3].map(|j| (0..4).map(|k| a[i][k] * b[k][j]).sum()))
}

fn components(path: &Path, chunk: Node) -> Result<HashMap<String, Mat4>, CameraError> {
    let mut out = HashMap::new();
    let Some(list) = child(chunk, "components") else { return Ok(out) };
    for c in list.children().filter(|n| n.has_tag_name("component")) {
        let id = c.attribute("id").unwrap_or("");
        let at = format!("component {id:?} <transform>");
        let m = match child(c, "transform") {
            Some(t) => similarity(path, &at, t)?,
            None => crate::transform::IDENTITY,
        };
        out.insert(id.to_string(), m);
    }
    Ok(out)
}

fn sensors(path: &Path, chunk: Node) -> Result<HashMap<String, Intrinsics>, CameraError> {
    let mut out = HashMap::new();
    let Some(list) = child(chunk, "sensors") else {
        return Err(CameraError::new(path, "<chunk>", "no <sensors> element"));
    };
    for s in list.children().filter(|n| n.has_tag_name("sensor")) {
        let id = s.attribute("id").unwrap_or("");
        let at = format!("sensor {id:?}");
        let calibrations = s.children().filter(|n| n.has_tag_name("calibration"));
        // Metashape writes the initial calibration and, once solved, the
        // adjusted one: the adjusted one is what the poses were solved with.
        let mut chosen = None;
        for c in calibrations {
            if chosen.is_none() || c.attribute("class") == Some("adjusted") {
                chosen = Some(c);
            }
        }
        let Some(cal) = chosen else {
            return Err(CameraError::new(path, at, "no <calibration>"));
        };
        let (width, height) = resolution(path, &at, cal)
            .or_else(|e| child(s, "resolution").map_or(Err(e), |r| size_of(path, &at, r)))?;
        let field = |name: &str| -> Result<Option<f64>, CameraError> {
            child(cal, name)
                .map(|n| exact::<1>(path, &format!("{at} <calibration><{name}>"), n).map(|[v]| v))
                .transpose()
        };
        let f = field("f")?.ok_or_else(|| {
            CameraError::new(path, format!("{at} <calibration>"), "no focal length <f>")
        })?;
        let g = |name: &str| field(name).map(|v| v.unwrap_or(0.0));
        let (w, h) = (f64::from(width), f64::from(height));
        let intrinsics = Intrinsics {
            width,
            height,
            fx: f + g("b1")?,
            fy: f,
            skew: g("b2")?,
            cx: w * 0.5 + g("cx")?,
            cy: h * 0.5 + g("cy")?,
            distortion: Distortion {
                radial: [g("k1")?, g("k2")?, g("k3")?, g("k4")?],
                rational: [0.0; 3],
                tangential: [g("p2")?, g("p1")?],
            },
        };
        if let Some(why) = intrinsics.problem() {
            return Err(CameraError::new(path, format!("{at} <calibration>"), why));
        }
        out.insert(id.to_string(), intrinsics);
    }
    Ok(out)
}

fn resolution(path: &Path, at: &str, node: Node) -> Result<(u32, u32), CameraError> {
    let r = child(node, "resolution")
        .ok_or_else(|| CameraError::new(path, format!("{at} <calibration>"), "no <resolution>"))?;
    size_of(path, at, r)
}

fn size_of(path: &Path, at: &str, r: Node) -> Result<(u32, u32), CameraError> {
    let dim = |name: &str| {
        let raw = r.attribute(name).unwrap_or("");
        raw.parse::<u32>().ok().filter(|v| *v > 0).ok_or_else(|| {
            CameraError::new(
                path,
                format!("{at} <resolution> {name}"),
                format!("{raw:?} is not a positive whole number of pixels"),
            )
        })
    };
    Ok((dim("width")?, dim("height")?))
}
