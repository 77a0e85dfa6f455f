//! `.xyz` / `.txt`: one point per line, `x y z [r g b]`, separated by
//! whitespace or commas. `#` and `//` start comments; blank lines and a
//! leading header line of column names are skipped. Colours are 0..255
//! integers, or 0..1 fractions when written with a decimal point.

use super::{CloudError, CloudLayout, Location, PointCloud};
use std::io::Write;
use std::path::{Path, PathBuf};

pub fn read_xyz(path: &Path) -> Result<PointCloud, CloudError> {
    let bytes = std::fs::read(path).map_err(|e| CloudError::io(path, e))?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        let line = bytes
            .get(..e.valid_up_to())
            .map(|b| memchr::memchr_iter(b'\n', b).count())
            .unwrap_or(0)
            + 1;
        CloudError::parse(path, Location::Line(line), "not UTF-8 text")
    })?;
    read_xyz_str(path, text)
}

/// Parses XYZ text already in memory; `path` is only used in errors.
pub fn read_xyz_str(path: &Path, text: &str) -> Result<PointCloud, CloudError> {
    let mut positions = Vec::new();
    let mut colours: Vec<[u8; 3]> = Vec::new();
    let mut with_colour: Option<bool> = None;
    let mut fractional = false;
    let mut header_skipped = false;
    let mut fields: Vec<&str> = Vec::with_capacity(8);
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let at = Location::Line(line_no);
        let line = raw.split('#').next().unwrap_or("");
        let line = line.split("//").next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        fields.clear();
        fields.extend(
            line.split(|c: char| c == ',' || c == ';' || c.is_ascii_whitespace())
                .filter(|f| !f.is_empty()),
        );
        let first_is_name = fields.first().is_some_and(|f| f.parse::<f64>().is_err());
        if first_is_name && positions.is_empty() && !header_skipped {
            // A column-name header such as `x,y,z,r,g,b`.
            header_skipped = true;
            continue;
        }
        if fields.len() < 3 {
            return Err(CloudError::parse(
                path,
                at,
                format!("expected at least 3 columns (x y z), found {}", fields.len()),
            ));
        }
        let mut p = [0.0f64; 3];
        for (k, slot) in p.iter_mut().enumerate() {
            let f = fields.get(k).copied().unwrap_or("");
            *slot = f.parse::<f64>().map_err(|_| {
                CloudError::parse(path, at, format!("column {}: bad number {f:?}", k + 1))
            })?;
            if !slot.is_finite() {
                return Err(CloudError::parse(
                    path,
                    at,
                    format!("column {}: not a finite number", k + 1),
                ));
            }
        }
        let this_colour = fields.len() >= 6;
        let colour_expected = *with_colour.get_or_insert_with(|| {
            fractional = fields.get(3..6).is_some_and(|c| c.iter().any(|f| f.contains('.')));
            this_colour
        });
        if colour_expected {
            if !this_colour {
                return Err(CloudError::parse(
                    path,
                    at,
                    "colour columns missing (earlier lines have r g b)",
                ));
            }
            let mut c = [0u8; 3];
            for (k, slot) in c.iter_mut().enumerate() {
                let f = fields.get(3 + k).copied().unwrap_or("");
                let v = f.parse::<f64>().map_err(|_| {
                    CloudError::parse(path, at, format!("column {}: bad colour {f:?}", 4 + k))
                })?;
                let v = if fractional { v * 255.0 } else { v };
                if !(0.0..=255.5).contains(&v) {
                    return Err(CloudError::parse(
                        path,
                        at,
                        format!("column {}: colour {f} out of range", 4 + k),
                    ));
                }
                *slot = v.round() as u8;
            }
            colours.push(c);
        }
        positions.push(p);
    }
    let has_colour = with_colour.unwrap_or(false);
    Ok(PointCloud {
        positions,
        colours: has_colour.then_some(colours),
        normals: None,
        attributes: Vec::new(),
    })
}

/// Writes `x y z [r g b]` with millimetre-and-better precision (UTM-safe).
/// A CRS, when given, goes in a leading `#` comment.
pub fn write_xyz(path: &Path, cloud: &PointCloud, crs_epsg: Option<u32>) -> Result<(), CloudError> {
    super::write_cloud(path, cloud, crs_epsg)
}

/// An XYZ file being written, batch by batch.
pub(super) struct XyzStream {
    path: PathBuf,
    w: std::io::BufWriter<std::fs::File>,
}

impl XyzStream {
    pub(super) fn create(path: &Path, layout: &CloudLayout) -> Result<Self, CloudError> {
        let f = std::fs::File::create(path).map_err(|e| CloudError::io(path, e))?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
        if let Some(epsg) = layout.crs_epsg {
            writeln!(w, "# crs EPSG:{epsg}").map_err(|e| CloudError::io(path, e))?;
        }
        Ok(XyzStream { path: path.to_path_buf(), w })
    }

    pub(super) fn write(&mut self, cloud: &PointCloud) -> Result<(), CloudError> {
        let w = &mut self.w;
        for (i, p) in cloud.positions.iter().enumerate() {
            match cloud.colours.as_ref().and_then(|c| c.get(i)) {
                Some(c) => {
                    writeln!(w, "{:.4} {:.4} {:.4} {} {} {}", p[0], p[1], p[2], c[0], c[1], c[2])
                }
                None => writeln!(w, "{:.4} {:.4} {:.4}", p[0], p[1], p[2]),
            }
            .map_err(|e| CloudError::io(&self.path, e))?;
        }
        Ok(())
    }

    pub(super) fn finish(mut self) -> Result<(), CloudError> {
        self.w.flush().map_err(|e| CloudError::io(&self.path, e))
    }
}
