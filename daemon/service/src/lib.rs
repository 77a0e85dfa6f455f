//! seafuse-service: the running service around the pure stages of
//! `seafuse-core`. It moves data and decides nothing about it.
//!
//! One task per source ([`sources`]: sonar TCP, serial ports, UDP, CAN,
//! PPS; or [`replay`] of a recording) sends raw chunks into a bounded
//! queue of its own whose policy is to *wait*: raw data is never dropped
//! before it is logged (UDP, which cannot be slowed, drops and counts at
//! its bound instead). The [`core`] task takes from the queues in turn,
//! queues every chunk raw for the log thread ([`sink`], waiting for
//! room), then hands it to the
//! [`Processor`](seafuse_core::pipeline::Processor), then queues the
//! processed outputs (dropped and counted if the log thread is behind; in
//! a replay they wait too) and offers each filtered swath to the
//! registration [`worker`]. The [`status`] task assembles health snapshots
//! for the operator socket ([`health`]) and the `/health` topic, and pings
//! systemd's watchdog ([`notify`]) only while the core task's heartbeat
//! moves. [`run`] wires them from the configuration.
//!
//! # Channels and their policies
//! | from → to | bound | when full |
//! |---|---|---|
//! | sonar, serial, replay → core | [`RAW_QUEUE`] chunks, its own | the source waits (kernel buffers fill) |
//! | UDP, CAN, PPS → core | [`SENSOR_QUEUE`] chunks, its own | the source waits; UDP drops, counted (`dropped_chunks`) |
//! | core → log thread, raw | `log.queue_kib` | the core waits |
//! | core → log thread, processed | `log.queue_kib` | dropped, counted (`dropped_processed`); replay waits |
//! | core → registration worker | `registration.onboard.queue_swaths` | dropped, counted (`dropped_swaths`); replay waits |
//! | health → log thread (`/health`, live) | `log.queue_kib` | dropped, counted |
//! | any thread's warnings → log thread (`/log`, live; [`log_layer`]) | `log.queue_kib` | dropped, counted by the layer |

mod arrivals;
pub mod core;
pub mod health;
mod layers;
pub mod log_layer;
pub mod model;
pub mod notify;
pub mod replay;
mod run;
pub mod sink;
pub mod slam_worker;
pub mod sources;
pub mod status;
mod swath_queue;
pub mod view;
pub mod worker;

pub use arrivals::{RAW_QUEUE, SENSOR_QUEUE};
pub use replay::EVENTS_TOPIC;
pub use run::{Extensions, Mode, RunReport, ServiceError, run, run_with};
pub use status::HEALTH_TOPIC;
