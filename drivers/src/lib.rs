//! Sensor drivers: every byte the vehicle's sensors send, turned into typed
//! records, from real transports, robust to garbage.
//!
//! Parsers are plain, synchronous, I/O-free state machines fed with byte
//! slices (`s7k`, `nmea`, `pd0`, `pd6`, `can`); transports (`transport`,
//! `pps`) move bytes between the operating system and those parsers. Every
//! parser resynchronises after garbage and counts what it skipped
//! ([`summary::DecodeSummary`]).

pub mod bytesum;
pub mod can;
mod held;
pub mod nmea;
pub mod pd0;
pub mod pd6;
pub mod pps;
pub mod rx;
pub mod s7k;
pub mod summary;
pub mod transport;

pub use rx::RxTime;
pub use summary::{DecodeIssue, DecodeSummary};
