//! seafuse: the processing and service library behind `seafused` and `seafuse`.
//!
//! Pure stages, no I/O: [`geodesy`], [`clock`], [`pose`], [`georef`],
//! [`filters`], [`registration`], [`fusion`], [`coverage`], [`change`],
//! [`modem`]. Data types shared between them:
//! [`sounding`]. Files: [`cloud`] (PLY, XYZ, LAS/LAZ point clouds) and
//! [`log`] (the MCAP log). The running service: [`pipeline`], [`health`],
//! [`onsite`] (coverage and the modem summary while the survey runs).

pub mod change;
pub mod clock;
pub mod cloud;
pub mod coverage;
pub mod filters;
pub mod fusion;
pub mod geodesy;
pub mod georef;
pub mod health;
pub mod log;
pub mod modem;
pub mod notify;
pub mod onboard;
pub mod onsite;
pub mod pipeline;
pub mod pose;
pub mod registration;
pub mod service;
pub mod sounding;
pub mod transform;
