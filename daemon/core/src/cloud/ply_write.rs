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

/// One value in its kind, little-endian; integers round and saturate (NaN → 0).
#[cfg(test)]
pub(super) fn put_scalar(out: &mut Vec<u8>, v: f64, kind: ScalarKind) {
    match kind {
        ScalarKind::U8 => out.push(to_u8(v)),
        ScalarKind::I8 => out.push(to_i8(v) as u8),
        ScalarKind::U16 => out.extend_from_slice(&to_u16(v).to_le_bytes()),
        ScalarKind::I16 => out.extend_from_slice(&to_i16(v).to_le_bytes()),
        ScalarKind::U32 => out.extend_from_slice(&to_u32(v).to_le_bytes()),
        ScalarKind::I32 => out.extend_from_slice(&to_i32(v).to_le_bytes()),
        ScalarKind::F32 => out.extend_from_slice(&(v as f32).to_le_bytes()),
        ScalarKind::F64 => out.extend_from_slice(&v.to_le_bytes()),
    }
}

/// Records encoded and written at a time: few enough that they are still
/// in the cache when each column is stored into them and when the kernel
/// copies them out, where a whole batch's would go out to memory and back
/// once per column and once more for the write.
const WRITE_RECORDS: usize = 4096;

/// Records `lo..hi` of the batch (cut to its length) into `out` (cleared
/// first), one column at a time: a value's kind is matched once per column
/// rather than once per value, and each column is a plain strided store.
pub(super) fn encode_records(cloud: &PointCloud, lo: usize, hi: usize, out: &mut Vec<u8>) {
    let record = 24
        + if cloud.normals.is_some() { 12 } else { 0 }
        + if cloud.colours.is_some() { 3 } else { 0 }
        + cloud.attributes.iter().map(|a| a.kind.size()).sum::<usize>();
    let hi = hi.min(cloud.len());
    out.clear();
    // Zeros stand for a short vector's missing values (a checked batch has none).
    out.resize(record * hi.saturating_sub(lo), 0);
    let mut at = 0;
    let positions = part(&cloud.positions, lo, hi).iter().map(|p| {
        let mut b = [0u8; 24];
        for (d, v) in b.chunks_exact_mut(8).zip(p) {
            d.copy_from_slice(&v.to_le_bytes());
        }
        b
    });
    fill(out, record, &mut at, positions);
    if let Some(normals) = &cloud.normals {
        let normals = part(normals, lo, hi).iter().map(|p| {
            let mut b = [0u8; 12];
            for (d, v) in b.chunks_exact_mut(4).zip(p) {
                d.copy_from_slice(&v.to_le_bytes());
            }
            b
        });
        fill(out, record, &mut at, normals);
    }
    if let Some(colours) = &cloud.colours {
        fill(out, record, &mut at, part(colours, lo, hi).iter().copied());
    }
    for a in &cloud.attributes {
        fill_scalar(out, record, &mut at, part(&a.values, lo, hi), a.kind);
    }
}

/// `v[lo..hi]`, cut to what `v` holds.
fn part<T>(v: &[T], lo: usize, hi: usize) -> &[T] {
    v.get(lo.min(v.len())..hi.min(v.len())).unwrap_or_default()
}

/// Stores one attribute's values, in its kind, at offset `at` of every
/// `record`-byte record (PLY records and LAS Extra Bytes alike).
pub(super) fn fill_scalar(
    out: &mut [u8],
    record: usize,
    at: &mut usize,
    values: &[f64],
    kind: ScalarKind,
) {
    let v = values.iter();
    match kind {
        ScalarKind::U8 => fill(out, record, at, v.map(|v| [to_u8(*v)])),
        ScalarKind::I8 => fill(out, record, at, v.map(|v| [to_i8(*v) as u8])),
        ScalarKind::U16 => fill(out, record, at, v.map(|v| to_u16(*v).to_le_bytes())),
        ScalarKind::I16 => fill(out, record, at, v.map(|v| to_i16(*v).to_le_bytes())),
        ScalarKind::U32 => fill(out, record, at, v.map(|v| to_u32(*v).to_le_bytes())),
        ScalarKind::I32 => fill(out, record, at, v.map(|v| to_i32(*v).to_le_bytes())),
        ScalarKind::F32 => fill(out, record, at, v.map(|v| (*v as f32).to_le_bytes())),
        ScalarKind::F64 => fill(out, record, at, v.map(|v| v.to_le_bytes())),
    }
}

/// Stores one `W`-byte field at offset `at` of every `record`-byte record.
#[inline]
fn fill<const W: usize>(
    out: &mut [u8],
    record: usize,
    at: &mut usize,
    values: impl Iterator<Item = [u8; W]>,
) {
    let start = *at;
    *at += W;
    if record == 0 {
        return;
    }
    for (r, v) in out.chunks_exact_mut(record).zip(values) {
        if let Some(f) = r.get_mut(start..start + W) {
            f.copy_from_slice(&v);
        }
    }
}

// Integers round and saturate (NaN → 0).
fn to_u8(v: f64) -> u8 {
    v.round().clamp(0.0, 255.0) as u8
}
fn to_i8(v: f64) -> i8 {
    v.round().clamp(-128.0, 127.0) as i8
}
fn to_u16(v: f64) -> u16 {
    v.round().clamp(0.0, 65535.0) as u16
}
fn to_i16(v: f64) -> i16 {
    v.round().clamp(-32768.0, 32767.0) as i16
}
fn to_u32(v: f64) -> u32 {
    v.round().clamp(0.0, u32::MAX as f64) as u32
}
fn to_i32(v: f64) -> i32 {
    v.round().clamp(i32::MIN as f64, i32::MAX as f64) as i32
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
        for lo in (0..cloud.len()).step_by(WRITE_RECORDS) {
            encode_records(cloud, lo, lo + WRITE_RECORDS, &mut self.out);
            self.file.write_all(&self.out).map_err(|e| CloudError::io(&self.path, e))?;
        }
        Ok(())
    }

    pub(super) fn finish(mut self) -> Result<(), CloudError> {
        self.file.flush().map_err(|e| CloudError::io(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::Attribute;

    /// Records as one point at a time writes them, with a short column's
    /// missing values as zeros.
    fn one_by_one(c: &PointCloud) -> Vec<u8> {
        let mut out = Vec::new();
        for i in 0..c.len() {
            for v in c.positions.get(i).copied().unwrap_or_default() {
                out.extend_from_slice(&v.to_le_bytes());
            }
            if let Some(normals) = &c.normals {
                for v in normals.get(i).copied().unwrap_or_default() {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
            if let Some(colours) = &c.colours {
                out.extend_from_slice(&colours.get(i).copied().unwrap_or_default());
            }
            for a in &c.attributes {
                match a.values.get(i) {
                    Some(v) => put_scalar(&mut out, *v, a.kind),
                    None => out.resize(out.len() + a.kind.size(), 0),
                }
            }
        }
        out
    }

    #[test]
    fn records_a_part_at_a_time_are_the_records_one_by_one() {
        for n in [0, 1, WRITE_RECORDS - 1, WRITE_RECORDS, 3 * WRITE_RECORDS + 7] {
            let f = |i: usize| i as f64;
            let mut c =
                PointCloud::from_positions((0..n).map(|i| [f(i), -f(i), 0.5 * f(i)]).collect());
            c.normals = Some((0..n).map(|i| [i as f32, 1.0, -1.0]).collect());
            c.colours = Some((0..n).map(|i| [i as u8, 7, (i >> 8) as u8]).collect());
            let kinds = [
                ScalarKind::U8,
                ScalarKind::I16,
                ScalarKind::U32,
                ScalarKind::F32,
                ScalarKind::F64,
            ];
            for (k, kind) in kinds.into_iter().enumerate() {
                // One column short by most of a part.
                let len = if k == 2 { n.saturating_sub(WRITE_RECORDS - 3) } else { n };
                let values = (0..len).map(|i| f(i) * 0.75 - 3.0).collect();
                c.attributes.push(Attribute { name: format!("a{k}"), kind, values });
            }
            let (mut out, mut part) = (Vec::new(), Vec::new());
            for lo in (0..n).step_by(WRITE_RECORDS) {
                encode_records(&c, lo, lo + WRITE_RECORDS, &mut part);
                out.extend_from_slice(&part);
            }
            assert_eq!(out, one_by_one(&c), "{n} points");
        }
    }
}
