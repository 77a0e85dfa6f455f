//! Bathymetric SLAM where there is no photogrammetry model: the survey made
//! consistent with itself while it runs.
//!
//! - [`submap`]: consecutive filtered swaths grouped by along-track
//!   distance, voxel-thinned and capped;
//! - [`closure`]: a new submap registered to an older one it overlaps,
//!   gated on quality and degeneracy, with a covariance;
//! - [`information`]: which directions a closure constrains, one by one
//!   (the depth, the normal of a slope, across sand ripples, everything at
//!   a wreck);
//! - [`graph`]: the pose graph of the navigation's error per submap, the
//!   INS's drift model between them and the closures, solved incrementally;
//! - [`survey`]: the three together, fed one swath at a time;
//! - [`params`]: the numbers and why;
//! - [`health`]: what health's `registration` answer says of the graph.
//!
//! All of it is pure: the same swaths give the same corrections, bit for
//! bit. Building a dense submap thins and estimates normals through
//! `par::map_chunks`, which may use both cores chunk by chunk (with the
//! same result); the rest runs on the caller's thread.

pub mod closure;
pub mod graph;
pub mod health;
pub mod information;
pub mod params;
pub mod submap;
pub mod survey;

pub use closure::{Closure, Rejection};
pub use graph::{PoseGraph, SolveReport};
pub use health::GraphHealth;
pub use params::{DriftModel, SlamParams};
pub use submap::{Submap, SubmapBuilder};
pub use survey::{SlamCounts, SlamSurvey, SlamUpdate};
