//! Point-cloud files written as the points arrive, in batches of any size,
//! so a survey of any length is written in the memory of one batch. The
//! bytes do not depend on how the points are split into batches:
//! [`super::write_cloud`] is one batch of the whole cloud.
//!
//! What a file's header needs before its first point is the
//! [`CloudLayout`]: the point count (PLY states it up front), which
//! per-point values there are, and the centre of the whole cloud (the
//! LAS/LAZ coordinate offsets). A caller streaming a survey learns the
//! count and the centre in a cheap first pass ([`Bounds`]).

use super::las::LasStream;
use super::partial::Partial;
use super::ply_write::PlyStream;
use super::xyz::XyzStream;
use super::{CloudError, CloudFormat, PointCloud, ScalarKind};
use std::path::{Path, PathBuf};

/// The bounding box of positions seen so far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    pub points: u64,
}

impl Default for Bounds {
    fn default() -> Self {
        Bounds { lo: [f64::INFINITY; 3], hi: [f64::NEG_INFINITY; 3], points: 0 }
    }
}

impl Bounds {
    #[inline]
    pub fn add(&mut self, p: [f64; 3]) {
        if self.points == 0 {
            (self.lo, self.hi) = (p, p);
        }
        for ((l, h), v) in self.lo.iter_mut().zip(&mut self.hi).zip(p) {
            *l = l.min(v);
            *h = h.max(v);
        }
        self.points += 1;
    }

    pub fn merge(&mut self, other: &Bounds) {
        if other.points == 0 {
            return;
        }
        if self.points == 0 {
            *self = *other;
            return;
        }
        for ((l, h), (ol, oh)) in
            self.lo.iter_mut().zip(&mut self.hi).zip(other.lo.iter().zip(&other.hi))
        {
            *l = l.min(*ol);
            *h = h.max(*oh);
        }
        self.points += other.points;
    }

    /// [`PointCloud::centre`] of the points seen: the midpoint rounded to
    /// whole metres, `[0,0,0]` when none.
    pub fn centre(&self) -> [f64; 3] {
        if self.points == 0 {
            return [0.0; 3];
        }
        [0, 1, 2].map(|k| ((self.lo[k] + self.hi[k]) * 0.5).round())
    }
}

/// What a file's header says before its first point.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudLayout {
    /// How many points will be written (PLY states it in its header).
    pub points: u64,
    pub normals: bool,
    pub colours: bool,
    /// Named per-point values, in file order.
    pub attributes: Vec<(String, ScalarKind)>,
    /// [`PointCloud::centre`] of the whole cloud: LAS/LAZ offsets.
    pub centre: [f64; 3],
    pub crs_epsg: Option<u32>,
}

impl CloudLayout {
    /// The layout of a whole cloud in memory.
    pub fn of(cloud: &PointCloud, crs_epsg: Option<u32>) -> Self {
        CloudLayout {
            points: cloud.len() as u64,
            normals: cloud.normals.is_some(),
            colours: cloud.colours.is_some(),
            attributes: cloud.attributes.iter().map(|a| (a.name.clone(), a.kind)).collect(),
            centre: cloud.centre(),
            crs_epsg,
        }
    }

    /// A batch must carry exactly the layout's values, in its order.
    fn check(&self, batch: &PointCloud) -> Result<(), CloudError> {
        batch.check_shape()?;
        let same = batch.normals.is_some() == self.normals
            && batch.colours.is_some() == self.colours
            && batch.attributes.len() == self.attributes.len()
            && batch
                .attributes
                .iter()
                .zip(&self.attributes)
                .all(|(a, (n, k))| a.name == *n && a.kind == *k);
        if same {
            Ok(())
        } else {
            Err(CloudError::Shape {
                what: "a batch's per-point values (not the file's layout)".to_string(),
                got: batch.attributes.len(),
                expected: self.attributes.len(),
            })
        }
    }
}

enum Format {
    Ply(PlyStream),
    Xyz(XyzStream),
    Las(Box<LasStream>),
}

/// One output file being written, batch by batch. It appears at its path
/// only when [`CloudWriter::finish`] succeeds (`partial.rs`); dropped
/// before, it leaves nothing behind.
pub struct CloudWriter {
    path: PathBuf,
    partial: Partial,
    layout: CloudLayout,
    format: Format,
    written: u64,
}

impl CloudWriter {
    /// Creates the file (format by extension) and writes its header.
    pub fn create(path: &Path, layout: &CloudLayout) -> Result<Self, CloudError> {
        let kind = CloudFormat::from_path(path)?;
        let partial = Partial::beside(path);
        let at = partial.path();
        let format = match kind {
            CloudFormat::Ply => Format::Ply(PlyStream::create(at, layout)?),
            CloudFormat::Xyz => Format::Xyz(XyzStream::create(at, layout)?),
            CloudFormat::Las | CloudFormat::Laz => {
                Format::Las(Box::new(LasStream::create(at, layout)?))
            }
        };
        let path = path.to_path_buf();
        Ok(CloudWriter { path, partial, layout: layout.clone(), format, written: 0 })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends a batch; it must have the layout's values.
    pub fn write(&mut self, batch: &PointCloud) -> Result<(), CloudError> {
        self.layout.check(batch)?;
        let n = batch.len() as u64;
        if self.written + n > self.layout.points {
            return Err(self.count_error(self.written + n));
        }
        match &mut self.format {
            Format::Ply(w) => w.write(batch)?,
            Format::Xyz(w) => w.write(batch)?,
            Format::Las(w) => w.write(batch)?,
        }
        self.written += n;
        Ok(())
    }

    fn count_error(&self, got: u64) -> CloudError {
        CloudError::Shape {
            what: format!("{}: the points written", self.path.display()),
            got: usize::try_from(got).unwrap_or(usize::MAX),
            expected: usize::try_from(self.layout.points).unwrap_or(usize::MAX),
        }
    }

    /// Writes what is buffered and finishes the file (LAS/LAZ: the header's
    /// counts and bounds). Every point the layout announced must have come.
    pub fn finish(self) -> Result<(), CloudError> {
        self.complete()?.persist()
    }

    /// [`CloudWriter::finish`] but for the rename: the file is whole, and
    /// takes its name when the [`Finished`] is persisted, so that the
    /// files of one export appear only once every one of them is whole.
    pub fn complete(self) -> Result<Finished, CloudError> {
        if self.written != self.layout.points {
            return Err(self.count_error(self.written));
        }
        match self.format {
            Format::Ply(w) => w.finish(),
            Format::Xyz(w) => w.finish(),
            Format::Las(w) => w.finish(),
        }?;
        Ok(Finished { path: self.path, partial: self.partial })
    }
}

/// A whole cloud file, still under its hidden name (removed if dropped).
#[derive(Debug)]
pub struct Finished {
    path: PathBuf,
    partial: Partial,
}

impl Finished {
    /// Gives the file its name, replacing what was there.
    pub fn persist(self) -> Result<(), CloudError> {
        self.partial.persist(&self.path)
    }
}
