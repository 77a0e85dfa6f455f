//! LAS 1.4 point records (formats 6 and 7) written straight into a byte
//! buffer, column by column, as the `las` crate would write the
//! `las::Point` that [`LasLayout`] decides: the same bytes, without a
//! `las::Point` (and its Vec of Extra Bytes) built, cloned and converted
//! for every point. A test checks them against that crate's writer.
//!
//! Record layout (LAS 1.4 R15, table 15): X, Y, Z as `i32` on the
//! header's grid; intensity `u16`; return number and count in one byte;
//! the flags byte; classification; user data; scan angle `i16`; Point
//! Source ID `u16`; GPS time `f64`; in format 7 red, green, blue `u16`;
//! then the Extra Bytes.

use super::las_point::{
    CLASS_BATHYMETRY, CLASS_NOISE, CLASS_PHOTOGRAMMETRY, CLASS_UNCLASSIFIED, LasLayout,
    SOURCE_PHOTOGRAMMETRY,
};
use super::{PointCloud, ply_write};
use crate::gps_time::adjusted_standard_gps_time;
use las::{Bounds, Transform, Vector};

/// Bytes of a record before its colour: format 6's fixed part.
const FIXED: usize = 30;
/// Bytes of format 7's colour.
const COLOUR: usize = 6;
/// Return number 1 of 1 (the low and high nibbles).
const SINGLE_RETURN: u8 = 0x11;

impl LasLayout {
    /// Bytes of one record of this layout.
    pub(super) fn record_len(&self) -> usize {
        FIXED
            + if self.has_colour { COLOUR } else { 0 }
            + self.attributes.iter().map(|(_, k)| k.size()).sum::<usize>()
    }

    /// Appends the batch's records to `out` and grows `bounds` by its
    /// positions as the `las` writer does (before rounding to the grid).
    /// The batch carries the layout's attributes in its order. A position
    /// off the `i32` grid of `transforms` is refused, by its index in the
    /// batch, as the `las` writer refuses it.
    pub(super) fn encode_records(
        &self,
        cloud: &PointCloud,
        transforms: &Vector<Transform>,
        out: &mut Vec<u8>,
        bounds: &mut Bounds,
    ) -> Result<(), String> {
        let record = self.record_len();
        let n = cloud.len();
        let start = out.len();
        out.resize(start + record * n, 0);
        let body = out.get_mut(start..).unwrap_or_default();
        let column =
            |i: Option<usize>| i.and_then(|i| cloud.attributes.get(i)).map(|a| a.values.as_slice());
        let (flags, source, time) = (column(self.flags), column(self.source), column(self.time));
        let value = |c: Option<&[f64]>, k: usize| c.map(|c| c.get(k).copied().unwrap_or(f64::NAN));
        for (k, r) in body.chunks_exact_mut(record).enumerate() {
            let p = cloud.positions.get(k).copied().unwrap_or([f64::NAN; 3]);
            grow(bounds, p);
            let mut fixed = [0u8; FIXED + COLOUR];
            for (d, (v, t)) in fixed.chunks_exact_mut(4).zip(p.iter().zip([
                transforms.x,
                transforms.y,
                transforms.z,
            ])) {
                let q = inverse(*v, &t)
                    .ok_or_else(|| format!("point {k}: {v} is off the i32 grid of {t}"))?;
                d.copy_from_slice(&q.to_le_bytes());
            }
            let (flag, src) = (value(flags, k), value(source, k));
            let class = if src == Some(SOURCE_PHOTOGRAMMETRY) {
                CLASS_PHOTOGRAMMETRY
            } else if let Some(f) = flag {
                if f == 0.0 { CLASS_BATHYMETRY } else { CLASS_NOISE }
            } else if src.is_some() {
                CLASS_BATHYMETRY
            } else {
                CLASS_UNCLASSIFIED
            };
            let gps_time =
                value(time, k).filter(|t| t.is_finite()).map_or(0.0, adjusted_standard_gps_time);
            // Saturating like the `las::Point` field it replaces (NaN → 0).
            let point_source = src.map_or(0, |v| v.clamp(0.0, f64::from(u16::MAX)) as u16);
            fixed[14] = SINGLE_RETURN;
            fixed[16] = class;
            fixed[20..22].copy_from_slice(&point_source.to_le_bytes());
            fixed[22..30].copy_from_slice(&gps_time.to_le_bytes());
            let mut len = FIXED;
            if self.has_colour {
                let c = cloud.colours.as_ref().and_then(|c| c.get(k)).copied().unwrap_or([0; 3]);
                for (d, v) in fixed[FIXED..].chunks_exact_mut(2).zip(c) {
                    d.copy_from_slice(&(u16::from(v) * 257).to_le_bytes());
                }
                len += COLOUR;
            }
            if let (Some(d), Some(s)) = (r.get_mut(..len), fixed.get(..len)) {
                d.copy_from_slice(s);
            }
        }
        let mut at = FIXED + if self.has_colour { COLOUR } else { 0 };
        for (i, (_, kind)) in self.attributes.iter().enumerate() {
            let values = cloud.attributes.get(i).map_or(&[][..], |a| a.values.as_slice());
            ply_write::fill_scalar(body, record, &mut at, values, *kind);
        }
        Ok(())
    }
}

/// `las::Bounds::grow` of one position: a NaN coordinate leaves it be.
#[inline]
fn grow(b: &mut Bounds, p: [f64; 3]) {
    let (lo, hi) = (&mut b.min, &mut b.max);
    for (l, (h, v)) in [&mut lo.x, &mut lo.y, &mut lo.z]
        .into_iter()
        .zip([&mut hi.x, &mut hi.y, &mut hi.z].into_iter().zip(p))
    {
        if v < *l {
            *l = v;
        }
        if v > *h {
            *h = v;
        }
    }
}

/// `las::Transform::inverse`: the nearest grid step, none off the `i32`
/// range (NaN becomes 0, as there).
#[inline]
fn inverse(v: f64, t: &Transform) -> Option<i32> {
    let n = ((v - t.offset) / t.scale).round();
    if n > f64::from(i32::MAX) || n < f64::from(i32::MIN) { None } else { Some(n as i32) }
}

#[cfg(test)]
mod tests {
    use super::super::{Attribute, CloudLayout, CloudWriter, ScalarKind};
    use super::*;
    use std::path::Path;

    /// A cloud with every class, NaNs, colours and each attribute kind.
    fn cloud(n: usize, colours: bool) -> PointCloud {
        let f = |i: usize| i as f64;
        let attr =
            |name: &str, kind, values: Vec<f64>| Attribute { name: name.to_string(), kind, values };
        let positions = (0..n)
            .map(|i| {
                let z = if i % 97 == 5 { f64::NAN } else { -30.0 - f(i % 13) * 0.123_456 };
                [500_000.0 + f(i) * 0.0137, 6_000_000.0 - f(i) * 0.021, z]
            })
            .collect();
        let attributes = vec![
            attr("ping", ScalarKind::U32, (0..n).map(|i| f(i / 7)).collect()),
            attr("beam", ScalarKind::U16, (0..n).map(|i| f(i % 7)).collect()),
            attr("flags", ScalarKind::U8, (0..n).map(|i| f(i % 5 / 3)).collect()),
            attr(
                "time",
                ScalarKind::F64,
                (0..n).map(|i| if i % 11 == 3 { f64::NAN } else { 1.7e9 + f(i) * 0.01 }).collect(),
            ),
            attr(
                "distance",
                ScalarKind::F32,
                (0..n).map(|i| if i % 3 == 0 { f64::NAN } else { f(i) * -0.01 }).collect(),
            ),
            attr(
                "model_index",
                ScalarKind::I32,
                (0..n).map(|i| if i % 4 == 0 { -1.0 } else { f(i) }).collect(),
            ),
            attr("offset", ScalarKind::I16, (0..n).map(|i| f(i) - 40_000.0).collect()),
            attr("tilt", ScalarKind::I8, (0..n).map(|i| f(i % 300) - 150.0).collect()),
            attr(
                "source",
                ScalarKind::U8,
                (0..n).map(|i| if i % 9 == 0 { 2.0 } else { 1.0 }).collect(),
            ),
        ];
        let colours = colours.then(|| (0..n).map(|i| [i as u8, (i / 3) as u8, 255]).collect());
        PointCloud { positions, colours, normals: None, attributes }
    }

    fn part(c: &PointCloud, r: std::ops::Range<usize>) -> PointCloud {
        PointCloud {
            positions: c.positions[r.clone()].to_vec(),
            colours: c.colours.as_ref().map(|k| k[r.clone()].to_vec()),
            normals: None,
            attributes: c
                .attributes
                .iter()
                .map(|a| Attribute { values: a.values[r.clone()].to_vec(), ..a.clone() })
                .collect(),
        }
    }

    /// The file `las::Writer` makes of `las::Point`s, as written before the
    /// raw records.
    fn through_las_points(path: &Path, c: &PointCloud, layout: &CloudLayout) {
        let las = LasLayout::of_attributes(&c.attributes, c.colours.is_some());
        let header = las.header(path, layout.crs_epsg, layout.centre, false).unwrap();
        let mut w = las::Writer::from_path(path, header).unwrap();
        let mut values = vec![0.0; c.attributes.len()];
        let mut points = Vec::new();
        for i in 0..c.len() {
            for (v, a) in values.iter_mut().zip(&c.attributes) {
                *v = a.values[i];
            }
            let colour = c.colours.as_ref().map(|k| k[i]);
            points.push(las.point(c.positions[i], colour, &values));
        }
        for batch in points.chunks(400_000) {
            w.write_points(batch).unwrap();
        }
        w.close().unwrap();
    }

    #[test]
    fn raw_records_make_the_file_las_points_make() {
        let dir = tempfile::tempdir().unwrap();
        for (n, colours) in [(0, false), (1, true), (120_007, false), (130_001, true)] {
            let c = cloud(n, colours);
            let layout = CloudLayout::of(&c, Some(32633));
            for ext in ["las", "laz"] {
                let (a, b) =
                    (dir.path().join(format!("a.{ext}")), dir.path().join(format!("b.{ext}")));
                through_las_points(&a, &c, &layout);
                let mut w = CloudWriter::create(&b, &layout).unwrap();
                for start in (0..n).step_by(65_536) {
                    w.write(&part(&c, start..(start + 65_536).min(n))).unwrap();
                }
                w.finish().unwrap();
                let (a, b) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
                assert!(a == b, "{n} points, colours {colours}, .{ext}: the bytes differ");
            }
        }
    }

    #[test]
    fn a_point_off_the_grid_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = cloud(10, false);
        let layout = CloudLayout::of(&c, None);
        c.positions[4][0] = 1e12;
        let mut w = CloudWriter::create(&dir.path().join("x.laz"), &layout).unwrap();
        let e = w.write(&c).unwrap_err().to_string();
        assert!(e.contains("point 4"), "{e}");
    }
}
