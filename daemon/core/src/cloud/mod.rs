//! Point-cloud files: PLY (ASCII, binary little/big endian), XYZ/TXT and
//! LAS/LAZ, read into and written from one small [`PointCloud`] type.
//!
//! Coordinates stay `f64` here: photogrammetry models and soundings may be in
//! UTM (easting ~ 10^5 m, northing ~ 10^6 m), where `f32` has only decimetre
//! resolution. Numeric stages shift to a local origin with
//! [`PointCloud::local_f32`] before any `f32` work.

mod las;
mod las_header;
mod las_point;
mod las_record;
mod partial;
mod ply;
mod ply_write;
mod sink;
mod xyz;

use std::path::{Path, PathBuf};

/// The most points a cloud file may claim. A wreck's photogrammetry model
/// holds tens of millions; two billion positions are 48 GB, more than any
/// field computer has, so a larger count is a lying header, refused before
/// anything is sized by it. Readers also check every count against the
/// bytes the file can hold.
pub const MAX_CLOUD_POINTS: u64 = 1 << 31;

pub use self::las::{las_point_count, read_las, read_las_from, write_las};
pub use self::las_point::{
    CLASS_BATHYMETRY, CLASS_NOISE, CLASS_PHOTOGRAMMETRY, CLASS_UNCLASSIFIED, LasLayout,
};
pub use self::ply::{ply_point_count, read_ply, read_ply_bytes};
pub use self::ply_write::write_ply;
pub use self::sink::{Bounds, CloudLayout, CloudWriter, Finished};
pub use self::xyz::{read_xyz, read_xyz_str, write_xyz};

/// How a named per-point attribute is stored in files that keep types (PLY).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScalarKind {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
    F64,
}

impl ScalarKind {
    pub(crate) fn size(self) -> usize {
        match self {
            ScalarKind::U8 | ScalarKind::I8 => 1,
            ScalarKind::U16 | ScalarKind::I16 => 2,
            ScalarKind::U32 | ScalarKind::I32 | ScalarKind::F32 => 4,
            ScalarKind::F64 => 8,
        }
    }
}

/// A named per-point value such as `ping`, `beam`, `flags`, `uncertainty`,
/// `distance` or `source`. Values are held as `f64`, which represents every
/// integer kind up to 32 bits exactly; `kind` says how to write them.
#[derive(Debug, Clone, PartialEq)]
pub struct Attribute {
    pub name: String,
    pub kind: ScalarKind,
    pub values: Vec<f64>,
}

/// Points with optional colours, normals and named attributes. Every
/// present per-point vector has `positions.len()` entries.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Absolute coordinates, metres (projected or local frame).
    pub positions: Vec<[f64; 3]>,
    pub colours: Option<Vec<[u8; 3]>>,
    pub normals: Option<Vec<[f32; 3]>>,
    pub attributes: Vec<Attribute>,
}

impl PointCloud {
    pub fn from_positions(positions: Vec<[f64; 3]>) -> Self {
        PointCloud { positions, ..Default::default() }
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// The named attribute, if present.
    pub fn attribute(&self, name: &str) -> Option<&Attribute> {
        self.attributes.iter().find(|a| a.name == name)
    }

    /// Adds (or replaces) a named attribute; `values` must have one entry per point.
    pub fn set_attribute(
        &mut self,
        name: &str,
        kind: ScalarKind,
        values: Vec<f64>,
    ) -> Result<(), CloudError> {
        if values.len() != self.positions.len() {
            return Err(CloudError::Shape {
                what: format!("attribute {name}"),
                got: values.len(),
                expected: self.positions.len(),
            });
        }
        self.attributes.retain(|a| a.name != name);
        self.attributes.push(Attribute { name: name.to_string(), kind, values });
        Ok(())
    }

    /// The midpoint of the bounding box, rounded to whole metres so that
    /// written local coordinates stay readable. `[0,0,0]` when empty.
    pub fn centre(&self) -> [f64; 3] {
        let mut b = Bounds::default();
        self.positions.iter().for_each(|p| b.add(*p));
        b.centre()
    }

    /// Positions relative to `origin`, as `f32` for numeric work.
    pub fn local_f32(&self, origin: [f64; 3]) -> Vec<[f32; 3]> {
        self.positions
            .iter()
            .map(|p| {
                [(p[0] - origin[0]) as f32, (p[1] - origin[1]) as f32, (p[2] - origin[2]) as f32]
            })
            .collect()
    }

    /// Checks that every optional vector has one entry per point.
    pub fn check_shape(&self) -> Result<(), CloudError> {
        let n = self.positions.len();
        let bad =
            |what: &str, got: usize| CloudError::Shape { what: what.to_string(), got, expected: n };
        if let Some(c) = &self.colours
            && c.len() != n
        {
            return Err(bad("colours", c.len()));
        }
        if let Some(c) = &self.normals
            && c.len() != n
        {
            return Err(bad("normals", c.len()));
        }
        for a in &self.attributes {
            if a.values.len() != n {
                return Err(bad(&format!("attribute {}", a.name), a.values.len()));
            }
        }
        Ok(())
    }
}

/// Where in a file a problem is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// 1-based line of a text file or header.
    Line(usize),
    /// Byte offset from the start of the file.
    Offset(u64),
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Location::Line(l) => write!(f, "line {l}"),
            Location::Offset(o) => write!(f, "byte offset {o}"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CloudError {
    #[error("cannot read or write {}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}, {at}: {reason}", path.display())]
    Parse { path: PathBuf, at: Location, reason: String },
    #[error("{}: {reason}", path.display())]
    Las { path: PathBuf, reason: String },
    #[error("{}: unknown point-cloud format (expected .ply, .xyz, .txt, .las or .laz)", path.display())]
    UnknownFormat { path: PathBuf },
    #[error("{what} has {got} entries for {expected} points")]
    Shape { what: String, got: usize, expected: usize },
}

impl CloudError {
    pub(crate) fn parse(path: &Path, at: Location, reason: impl Into<String>) -> Self {
        CloudError::Parse { path: path.to_path_buf(), at, reason: reason.into() }
    }
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        CloudError::Io { path: path.to_path_buf(), source }
    }
}

/// File kinds, chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CloudFormat {
    Ply,
    Xyz,
    Las,
    Laz,
}

impl CloudFormat {
    pub fn from_path(path: &Path) -> Result<Self, CloudError> {
        let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("ply") => Ok(CloudFormat::Ply),
            Some("xyz") | Some("txt") | Some("csv") | Some("pts") => Ok(CloudFormat::Xyz),
            Some("las") => Ok(CloudFormat::Las),
            Some("laz") => Ok(CloudFormat::Laz),
            _ => Err(CloudError::UnknownFormat { path: path.to_path_buf() }),
        }
    }
}

/// Reads any supported file, chosen by extension.
pub fn read_cloud(path: &Path) -> Result<PointCloud, CloudError> {
    match CloudFormat::from_path(path)? {
        CloudFormat::Ply => read_ply(path),
        CloudFormat::Xyz => read_xyz(path),
        CloudFormat::Las | CloudFormat::Laz => read_las(path),
    }
}

/// How many points the file at `path` holds, from its header alone where it
/// has one (PLY, LAS/LAZ), with the header checks of a full read: what
/// `seafused --check-config` needs to refuse a model before a dive without
/// loading it. XYZ/TXT has no header and is read whole.
pub fn cloud_point_count(path: &Path) -> Result<u64, CloudError> {
    match CloudFormat::from_path(path)? {
        CloudFormat::Ply => ply_point_count(path),
        CloudFormat::Xyz => Ok(read_xyz(path)?.len() as u64),
        CloudFormat::Las | CloudFormat::Laz => las_point_count(path),
    }
}

/// Writes any supported file, chosen by extension. `crs_epsg` is recorded
/// where the format can hold it (LAS/LAZ OGC WKT compound with the
/// instantaneous water level, a PLY comment). The same bytes as a
/// [`CloudWriter`] given the cloud in any number of batches.
pub fn write_cloud(
    path: &Path,
    cloud: &PointCloud,
    crs_epsg: Option<u32>,
) -> Result<(), CloudError> {
    cloud.check_shape()?;
    let mut writer = CloudWriter::create(path, &CloudLayout::of(cloud, crs_epsg))?;
    writer.write(cloud)?;
    writer.finish()
}
