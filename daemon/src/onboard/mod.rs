//! On-board incremental registration: the navigation drift corrected
//! against the photogrammetry model while the survey runs.
//!
//! - [`map`]: the bounded voxel map of recent accepted soundings;
//! - [`tracker`]: the pure state machine (`searching`, `tracking`, `lost`),
//!   its gates, covariance and degeneracy handling, driven by data time;
//! - [`fuse`]: colour and signed distance from the model per sounding;
//! - [`worker`]: the service's thread around the tracker.
//!
//! Everything but the worker is pure: the same swaths give the same
//! updates, bit for bit (the reported compute `seconds` aside).

pub mod fuse;
pub mod map;
pub mod tracker;
pub mod worker;

pub use fuse::{Fused, FusionModel};
pub use map::VoxelMap;
pub use tracker::{Mat4, TrackState, Tracker, TrackerCounts, Update};
