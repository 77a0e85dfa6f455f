//! seafuse-core: every pure stage of seafuse, no async runtime, no sockets,
//! no threads beyond the deterministic work split of
//! [`registration::par`].
//!
//! Stages: [`geodesy`], [`clock`], [`pose`], [`georef`], [`filters`],
//! [`registration`], [`onboard`] (the drift tracker and its correction
//! timeline), [`fusion`], [`coverage`], [`change`], [`modem`], [`onsite`]
//! (coverage, change and the modem summary while the survey runs), and
//! [`pipeline`] (the whole processing chain as one state machine). Data
//! types shared between them: [`sounding`], [`transform`], [`health`] (the
//! status the operator reads). Point-cloud files: [`cloud`] (PLY, XYZ,
//! LAS/LAZ).
//!
//! The MCAP log is `seafuse-log`; the running service (tasks, sockets,
//! threads) is `seafuse-service`. See `ARCHITECTURE.md` at the repository
//! root.

pub mod change;
pub mod clock;
pub mod cloud;
pub mod colour;
pub mod coverage;
pub mod crs;
pub mod filters;
pub mod fusion;
pub mod geodesy;
pub mod georef;
pub mod geotiff;
pub mod gps_time;
pub mod grid;
pub mod health;
pub mod layer;
pub mod modem;
pub mod onboard;
pub mod onsite;
pub mod pipeline;
pub mod pose;
pub mod registration;
pub mod slam;
pub mod sounding;
pub mod transform;
