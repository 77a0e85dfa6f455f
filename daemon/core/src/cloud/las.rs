//! LAS / LAZ through the `las` crate (LAZ by extension).
//!
//! Written as LAS 1.4 point format 6 (7 with colour), the CRS as OGC WKT
//! (classes, GPS time and the CRS: `las_point.rs`). Named attributes go in Extra Bytes (each in its own scalar
//! type, described by the standard Extra Bytes VLR) so `ping`, `beam`,
//! `flags`… survive; a 3.7 M point fused export is then 68 bytes a point
//! rather than 114 with every attribute a double. An
//! attribute named `source` is also written as each point's Point Source ID
//! (seafuse's fused exports: 1 = multibeam, 2 = photogrammetry), which
//! CloudCompare and PDAL show and filter on without reading Extra Bytes.

use super::las_header;
use super::las_point::{DESCRIPTOR, EXTRA_BYTES_RECORD, EXTRA_BYTES_USER, LasLayout};
use super::{Attribute, CloudError, CloudLayout, PointCloud, ScalarKind};
use las::{Color, LazParallelism, ReaderOptions, Vlr};
use laz::ParLasZipCompressor;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

fn las_err(path: &Path, e: impl std::fmt::Display) -> CloudError {
    CloudError::Las { path: path.to_path_buf(), reason: e.to_string() }
}

/// One Extra Bytes attribute: name, LAS data type, byte size.
fn parse_extra_bytes(vlr: &Vlr) -> Vec<(String, u8, usize)> {
    vlr.data
        .chunks_exact(DESCRIPTOR)
        .map(|d| {
            let ty = d.get(2).copied().unwrap_or(0);
            let name = d.get(4..36).unwrap_or(&[]);
            let end = name.iter().position(|&b| b == 0).unwrap_or(name.len());
            let name = String::from_utf8_lossy(name.get(..end).unwrap_or(&[])).into_owned();
            let size = match ty {
                1 | 2 => 1,
                3 | 4 => 2,
                5 | 6 | 9 => 4,
                7 | 8 | 10 => 8,
                // Undocumented type: its size is in the options byte's place (`options` = size).
                _ => d.get(3).copied().unwrap_or(0) as usize,
            };
            (name, ty, size)
        })
        .collect()
}

fn extra_value(b: &[u8], ty: u8) -> Option<f64> {
    let a = |n: usize| b.get(..n);
    Some(match ty {
        1 => *b.first()? as f64,
        2 => *b.first()? as i8 as f64,
        3 => u16::from_le_bytes(a(2)?.try_into().ok()?) as f64,
        4 => i16::from_le_bytes(a(2)?.try_into().ok()?) as f64,
        5 => u32::from_le_bytes(a(4)?.try_into().ok()?) as f64,
        6 => i32::from_le_bytes(a(4)?.try_into().ok()?) as f64,
        7 => u64::from_le_bytes(a(8)?.try_into().ok()?) as f64,
        8 => i64::from_le_bytes(a(8)?.try_into().ok()?) as f64,
        9 => f32::from_le_bytes(a(4)?.try_into().ok()?) as f64,
        10 => f64::from_le_bytes(a(8)?.try_into().ok()?),
        _ => return None,
    })
}

/// The point count a LAS/LAZ header declares, after the checks a full read
/// makes of the header, its extended VLRs and a LAZ chunk table; no point
/// is read.
pub fn las_point_count(path: &Path) -> Result<u64, CloudError> {
    let file = File::open(path).map_err(|e| CloudError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| CloudError::io(path, e))?.len();
    Ok(las_header::check_file(path, &mut BufReader::new(file), file_len)?.points)
}

/// Reads LAS or LAZ: positions, colours (scaled to 8 bits), Extra Bytes attributes.
pub fn read_las(path: &Path) -> Result<PointCloud, CloudError> {
    let file = File::open(path).map_err(|e| CloudError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| CloudError::io(path, e))?.len();
    read_las_from(path, BufReader::new(file), file_len)
}

/// Reads LAS or LAZ from any seekable source of `file_len` bytes (a file,
/// bytes in memory); `path` is only used in errors.
pub fn read_las_from<R>(path: &Path, mut source: R, file_len: u64) -> Result<PointCloud, CloudError>
where
    R: Read + Seek + Send + Sync + 'static,
{
    let layout = las_header::check_file(path, &mut source, file_len)?;
    source.seek(SeekFrom::Start(0)).map_err(|e| CloudError::io(path, e))?;
    // Sequential LAZ decompression streams each chunk from the file; the
    // parallel one sizes its buffers by the chunk table's byte counts,
    // which a damaged file sets to anything.
    let options = ReaderOptions::default().with_laz_parallelism(LazParallelism::No);
    let mut reader = las::Reader::with_options(source, options).map_err(|e| las_err(path, e))?;
    let header = reader.header().clone();
    let has_colour = header.point_format().has_color;
    let extras: Vec<(String, u8, usize)> = header
        .all_vlrs()
        .find(|v| v.user_id == EXTRA_BYTES_USER && v.record_id == EXTRA_BYTES_RECORD)
        .map(parse_extra_bytes)
        .unwrap_or_default();
    // The count was checked against the file for LAS, but a LAZ point may
    // take less than a byte and each Extra Bytes attribute has a vector of
    // its own: the vectors start at most a million long and grow as points
    // are actually read.
    let n = usize::try_from(header.number_of_points().min(layout.points).min(1 << 20)).unwrap_or(0);
    let mut positions = Vec::with_capacity(n);
    let mut colours16: Vec<[u16; 3]> = Vec::new();
    let mut attributes: Vec<Attribute> = extras
        .iter()
        .map(|(name, ty, _)| Attribute {
            name: name.clone(),
            kind: kind_of(*ty),
            values: Vec::with_capacity(n),
        })
        .collect();
    for (i, point) in reader.points().enumerate() {
        let point = point.map_err(|e| las_err(path, format!("point {i}: {e}")))?;
        positions.push([point.x, point.y, point.z]);
        if has_colour {
            let c = point.color.unwrap_or(Color { red: 0, green: 0, blue: 0 });
            colours16.push([c.red, c.green, c.blue]);
        }
        let mut off = 0usize;
        for ((_, ty, size), a) in extras.iter().zip(attributes.iter_mut()) {
            let v =
                point.extra_bytes.get(off..).and_then(|b| extra_value(b, *ty)).unwrap_or(f64::NAN);
            a.values.push(v);
            off += size;
        }
    }
    // LAS colours are 16-bit by the standard, but many writers store 8-bit values.
    let wide = colours16.iter().any(|c| c.iter().any(|&v| v > 255));
    let colours = has_colour.then(|| {
        colours16.iter().map(|c| c.map(|v| if wide { (v >> 8) as u8 } else { v as u8 })).collect()
    });
    Ok(PointCloud { positions, colours, normals: None, attributes })
}

fn kind_of(ty: u8) -> ScalarKind {
    match ty {
        1 => ScalarKind::U8,
        2 => ScalarKind::I8,
        3 => ScalarKind::U16,
        4 => ScalarKind::I16,
        5 => ScalarKind::U32,
        6 => ScalarKind::I32,
        9 => ScalarKind::F32,
        _ => ScalarKind::F64,
    }
}

/// Writes LAS 1.4 (or LAZ when the extension is `.laz`) with millimetre
/// scale; every point as [`LasLayout`] decides it.
pub fn write_las(path: &Path, cloud: &PointCloud, crs_epsg: Option<u32>) -> Result<(), CloudError> {
    super::write_cloud(path, cloud, crs_epsg)
}

/// Points go to the compressor in batches of whole LAZ chunks (50 000
/// points each), which it spreads over the cores; the bytes written do not
/// depend on how many there are.
const BATCH: usize = 8 * 50_000;

/// Where the records go: the file, or the `laz` crate's compressor (the
/// one `las::Writer` uses), which compresses whole chunks as they fill and
/// writes the chunk table when done.
enum Records {
    Las(BufWriter<File>),
    Laz(Box<ParLasZipCompressor<BufWriter<File>>>),
}

/// A LAS/LAZ file being written: the header [`LasLayout`] makes, the
/// points as the raw records `las_record.rs` encodes, and on closing the
/// header again with the counts and bounds, in the steps and bytes of
/// `las::Writer` (which would build a `las::Point` per point).
pub(super) struct LasStream {
    path: PathBuf,
    header: las::Header,
    records: Records,
    layout: LasLayout,
    /// Encoded records not yet handed on.
    buffer: Vec<u8>,
    bounds: las::Bounds,
    points: u64,
}

impl LasStream {
    pub(super) fn create(path: &Path, layout: &CloudLayout) -> Result<Self, CloudError> {
        let las = LasLayout::new(&layout.attributes, layout.colours);
        // By extension, as `las::Writer::from_path` decides.
        let compressed = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("laz"));
        let mut header = las.header(path, layout.crs_epsg, layout.centre, compressed)?;
        if !header.evlrs().is_empty() {
            // Their start is the writer's to record, which only `las::Writer` can.
            return Err(las_err(path, "the header has extended VLRs"));
        }
        if usize::from(header.point_format().len()) != las.record_len() {
            return Err(las_err(path, "the point format's record length is not the layout's"));
        }
        let file = File::create(path).map_err(|e| CloudError::io(path, e))?;
        let mut file = BufWriter::new(file);
        header.clear();
        if compressed {
            header.add_laz_vlr().map_err(|e| las_err(path, e))?;
        }
        header.write_to(&mut file).map_err(|e| las_err(path, e))?;
        let records = if compressed {
            let vlr = header.laz_vlr().map_err(|e| las_err(path, e))?;
            let c = ParLasZipCompressor::new(file, vlr).map_err(|e| las_err(path, e))?;
            Records::Laz(Box::new(c))
        } else {
            Records::Las(file)
        };
        let room = BATCH.min(usize::try_from(layout.points).unwrap_or(BATCH)) * las.record_len();
        Ok(LasStream {
            path: path.to_path_buf(),
            header,
            records,
            layout: las,
            buffer: Vec::with_capacity(room),
            bounds: las::Bounds::default(),
            points: 0,
        })
    }

    pub(super) fn write(&mut self, cloud: &PointCloud) -> Result<(), CloudError> {
        let first = self.points;
        self.layout
            .encode_records(cloud, self.header.transforms(), &mut self.buffer, &mut self.bounds)
            .map_err(|e| las_err(&self.path, format!("points from {first}: {e}")))?;
        self.points += cloud.len() as u64;
        if self.buffer.len() >= BATCH * self.layout.record_len() {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), CloudError> {
        let path = &self.path;
        match &mut self.records {
            Records::Las(f) => f.write_all(&self.buffer),
            Records::Laz(c) => c.compress_many(&self.buffer),
        }
        .map_err(|e| CloudError::io(path, e))?;
        self.buffer.clear();
        Ok(())
    }

    pub(super) fn finish(mut self) -> Result<(), CloudError> {
        self.flush()?;
        let path = self.path.clone();
        let mut file = match self.records {
            Records::Las(f) => f,
            Records::Laz(mut c) => {
                c.done().map_err(|e| las_err(&path, e))?;
                c.into_inner()
            }
        };
        let io = |e| CloudError::io(&path, e);
        file.write_all(self.header.point_padding()).map_err(io)?;
        let mut raw = self.header.clone().into_raw().map_err(|e| las_err(&path, e))?;
        let bounds = self.bounds.adapt(self.header.transforms()).map_err(|e| las_err(&path, e))?;
        (raw.min_x, raw.min_y, raw.min_z) = (bounds.min.x, bounds.min.y, bounds.min.z);
        (raw.max_x, raw.max_y, raw.max_z) = (bounds.max.x, bounds.max.y, bounds.max.z);
        // Every point is return 1 of 1. LAS 1.4 keeps the legacy counts 0
        // past u32, as `las::Header` does.
        let n = self.points;
        let legacy = u32::try_from(n).unwrap_or(0);
        raw.number_of_point_records = legacy;
        raw.number_of_points_by_return = [legacy, 0, 0, 0, 0];
        let mut by_return = [0u64; 15];
        by_return[0] = n;
        raw.large_file = Some(las::raw::header::LargeFile {
            number_of_point_records: n,
            number_of_points_by_return: by_return,
        });
        file.seek(SeekFrom::Start(0)).map_err(io)?;
        raw.write_to(&mut file).map_err(|e| las_err(&path, e))?;
        file.flush().map_err(io)
    }
}
