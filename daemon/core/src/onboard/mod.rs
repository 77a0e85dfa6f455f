//! On-board incremental registration: the navigation drift corrected
//! against the photogrammetry model while the survey runs.
//!
//! - [`map`]: the bounded voxel map of recent accepted soundings;
//! - [`tracker`]: the pure state machine (`searching`, `tracking`, `lost`),
//!   driven by data time, with its gates, covariance and degeneracy
//!   handling (`gate`), the drift fit (`drift`) and the scoring of an
//!   answer on the soundings it puts over the model (`score`);
//! - [`update`]: what the tracker says at each attempt, the
//!   `/registration/correction` message;
//! - [`timeline`]: which accepted update corrects a ping and how it is
//!   carried to it, on board and in a finished log;
//! - [`lag`]: the fixed lag `/mbes/fused` waits, to take an update from
//!   seconds after a ping carried back to it (a fixed-lag smoother);
//! - [`fused`]: a swath's soundings corrected and fused with the model
//!   through [`crate::fusion`], what `/mbes/fused` carries.
//!
//! The service runs the tracker on a thread of its own
//! (`seafuse_service::worker`).
//!
//! All of it is pure: the same swaths give the same
//! updates, bit for bit. The one host-time value, an update's compute
//! `seconds`, is logged apart (`/registration/timing`), so the
//! registration topics of two replays are identical.

mod drift;
pub mod fused;
mod gate;
pub mod lag;
pub mod map;
mod score;
pub mod timeline;
pub mod tracker;
pub mod update;

pub use fused::{FusedSwath, fuse, fusion_params};
pub use lag::{FixedLag, LaggedCorrection, Released};
pub use map::VoxelMap;
pub use tracker::Tracker;
pub use update::{TrackState, TrackerCounts, Update, UpdateKind};

/// The state as the modem summary codes it (0 is "no registration").
pub fn modem_code(state: TrackState) -> u8 {
    match state {
        TrackState::Searching => 1,
        TrackState::Tracking => 2,
        TrackState::Lost => 3,
    }
}
