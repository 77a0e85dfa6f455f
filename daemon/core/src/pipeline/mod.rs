//! The service pipeline: sources, stages, sinks.
//!
//! [`Processor`] is the whole processing chain as one synchronous, pure
//! state machine: raw bytes in (tagged with the sensor and the host receive
//! time), navigation samples and filtered swaths out. The live service, the
//! replay of a recording and `seafuse process` all drive the same
//! `Processor` with the same bytes in the same order, which is what makes a
//! replay reproduce a live run bit for bit.

mod nav;
mod processor;
mod recorded;
mod time;

pub use nav::{NavExtractor, SampleTime, pd0_altitude};
pub use processor::{
    Input, Output, Processor, ProcessorCounters, ProcessorError, ping_observation, unstabilise,
};
pub use recorded::{NavFile, PUSH_BYTES, RecordedRun, process_recorded};
pub use time::{
    ClockCountersView, PpsSnapshot, QualityCounts, SensorClockSnapshot, TimeModel, TimeSnapshot,
};
