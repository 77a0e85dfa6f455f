//! seafuse-service: the running service around the pure stages of
//! `seafuse-core`. It moves data and decides nothing about it: sources
//! (sensors or the replay of a recording) → the core task (one
//! [`seafuse_core::pipeline::Processor`]) → the log thread ([`sink`]) and
//! the registration worker ([`worker`]); [`health`] serves the operator
//! socket and [`notify`] speaks to systemd.

pub mod health;
pub mod notify;
mod service;
pub mod sink;
pub mod worker;

pub use service::{
    EVENTS_TOPIC, Extensions, HEALTH_TOPIC, Mode, RAW_QUEUE, RunReport, ServiceError, SwathTap,
    run, run_with,
};
