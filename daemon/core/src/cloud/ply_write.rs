//! PLY writer: binary little-endian, the layout every reader accepts.

use super::{CloudError, CloudLayout, PointCloud, ScalarKind};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

fn kind_name(kind: ScalarKind) -> &'static str {
    match kind {
        ScalarKind::I8 => "char",
        ScalarKind::U8 => "uchar",
        ScalarKind::I16 => "short",
        ScalarKind::U16 => "ushort",
        ScalarKind::I32 => "int",
        ScalarKind::U32 => "uint",
        ScalarKind::F32 => "float",
        ScalarKind::F64 => "double",
    }
}

#[inline]
/// One value in its kind, little-endian; integers round and saturate (NaN → 0).
pub(super) fn put_scalar(out: &mut Vec<u8>, v: f64, kind: ScalarKind) {
    match kind {
        ScalarKind::U8 => out.push(v.round().clamp(0.0, 255.0) as u8),
        ScalarKind::I8 => out.push(v.round().clamp(-128.0, 127.0) as i8 as u8),
        ScalarKind::U16 => {
            out.extend_from_slice(&(v.round().clamp(0.0, 65535.0) as u16).to_le_bytes())
        }
        ScalarKind::I16 => {
            out.extend_from_slice(&(v.round().clamp(-32768.0, 32767.0) as i16).to_le_bytes())
        }
        ScalarKind::U32 => {
            out.extend_from_slice(&(v.round().clamp(0.0, u32::MAX as f64) as u32).to_le_bytes())
        }
        ScalarKind::I32 => out.extend_from_slice(
            &(v.round().clamp(i32::MIN as f64, i32::MAX as f64) as i32).to_le_bytes(),
        ),
        ScalarKind::F32 => out.extend_from_slice(&(v as f32).to_le_bytes()),
        ScalarKind::F64 => out.extend_from_slice(&v.to_le_bytes()),
    }
}

/// Writes binary little-endian PLY: `double` x/y/z (UTM-safe), `float`
/// normals, `uchar` colours, then every attribute with its own kind.
pub fn write_ply(path: &Path, cloud: &PointCloud, crs_epsg: Option<u32>) -> Result<(), CloudError> {
    super::write_cloud(path, cloud, crs_epsg)
}

/// A PLY file being written: the header (with the announced count) first,
/// then each batch's records as it comes.
pub(super) struct PlyStream {
    path: PathBuf,
    file: File,
    out: Vec<u8>,
}

impl PlyStream {
    pub(super) fn create(path: &Path, layout: &CloudLayout) -> Result<Self, CloudError> {
        let mut h =
            String::from("ply\nformat binary_little_endian 1.0\ncomment written by seafuse\n");
        if let Some(epsg) = layout.crs_epsg {
            h.push_str(&format!("comment crs EPSG:{epsg}\n"));
        }
        h.push_str(&format!("element vertex {}\n", layout.points));
        h.push_str("property double x\nproperty double y\nproperty double z\n");
        if layout.normals {
            h.push_str("property float nx\nproperty float ny\nproperty float nz\n");
        }
        if layout.colours {
            h.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
        }
        for (name, kind) in &layout.attributes {
            h.push_str(&format!("property {} {}\n", kind_name(*kind), name));
        }
        h.push_str("end_header\n");
        let mut file = File::create(path).map_err(|e| CloudError::io(path, e))?;
        file.write_all(h.as_bytes()).map_err(|e| CloudError::io(path, e))?;
        Ok(PlyStream { path: path.to_path_buf(), file, out: Vec::new() })
    }

    pub(super) fn write(&mut self, cloud: &PointCloud) -> Result<(), CloudError> {
        let out = &mut self.out;
        out.clear();
        let record = 24
            + if cloud.normals.is_some() { 12 } else { 0 }
            + if cloud.colours.is_some() { 3 } else { 0 }
            + cloud.attributes.iter().map(|a| a.kind.size()).sum::<usize>();
        out.reserve(record * cloud.len());
        for (i, p) in cloud.positions.iter().enumerate() {
            for v in p {
                out.extend_from_slice(&v.to_le_bytes());
            }
            if let Some(n) = cloud.normals.as_ref().and_then(|n| n.get(i)) {
                for v in n {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
            if let Some(c) = cloud.colours.as_ref().and_then(|c| c.get(i)) {
                out.extend_from_slice(c);
            }
            for a in &cloud.attributes {
                put_scalar(out, a.values.get(i).copied().unwrap_or(0.0), a.kind);
            }
        }
        self.file.write_all(out).map_err(|e| CloudError::io(&self.path, e))
    }

    pub(super) fn finish(mut self) -> Result<(), CloudError> {
        self.file.flush().map_err(|e| CloudError::io(&self.path, e))
    }
}
