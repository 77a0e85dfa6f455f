//! Colouring soundings from photographs: the divers' (or, later, the
//! vehicle's own) images, with the cameras a photogrammetry solver placed.
//!
//! The chain. [`metashape`] and [`colmap`] read the cameras in the model's
//! frame; the model's placement on the UTM grid moves them there
//! ([`Camera`]'s pose is then in metres on the grid, the soundings' frame).
//! [`colourer::colour_soundings`] takes them one photograph at a time
//! through an [`ImageSource`]: a depth buffer splatted from the
//! photogrammetry points says which soundings the camera sees
//! ([`visibility`]), the image is sampled through the full lens model
//! ([`camera`]), and each sounding keeps its best views. After the last
//! photograph, per-image gains even out exposure from the soundings seen
//! twice, and the views are blended ([`blend`]).
//!
//! On board. A camera on the vehicle, stamped on the PPS clock, needs no
//! solver: its pose is the navigation pose at the exposure time composed
//! with the camera's mounting, already on the grid. Such a camera becomes a
//! [`Camera`] like any other and an [`ImageSource`] that hands out its
//! frames; nothing below the import changes.

pub mod blend;
pub mod camera;
pub mod colmap;
pub mod colourer;
pub mod image;
pub mod metashape;
pub mod render;
pub mod visibility;

pub use self::camera::{Camera, Distortion, Intrinsics, Pose};
pub use self::colourer::{ColourParams, Colouring, Coverage, colour_soundings};
pub use self::image::{ImageError, ImageSource, RgbImage, decode_image, encode_png};
pub use self::render::render_points;

use std::path::{Path, PathBuf};

/// A camera file that cannot be used: which file, where in it, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}, {at}: {reason}", path.display())]
pub struct CameraError {
    pub path: PathBuf,
    /// The line, or the element and field, the problem is in.
    pub at: String,
    pub reason: String,
}

impl CameraError {
    pub(crate) fn new(path: &Path, at: impl Into<String>, reason: impl Into<String>) -> Self {
        CameraError { path: path.to_path_buf(), at: at.into(), reason: reason.into() }
    }
}

/// The most cameras one file may describe: a dive of ten thousand
/// photographs is ten times the largest the survey took, so a file that
/// claims more is refused before anything is sized by it.
pub const MAX_CAMERAS: usize = 100_000;

/// Cameras read from a file, and the ones it holds but did not place
/// (the solver failed to align them), by label.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CameraSet {
    pub cameras: Vec<Camera>,
    pub unaligned: Vec<String>,
}

impl CameraSet {
    /// Every camera moved by the placement `m` (model frame → grid, see
    /// [`camera::grid_rotation`]); `None` when `m` is no such placement.
    pub fn moved(&self, m: &[[f64; 4]; 4]) -> Option<CameraSet> {
        let cameras = self
            .cameras
            .iter()
            .map(|c| Some(Camera { pose: c.pose.moved(m)?, ..c.clone() }))
            .collect::<Option<Vec<_>>>()?;
        Some(CameraSet { cameras, unaligned: self.unaligned.clone() })
    }
}
