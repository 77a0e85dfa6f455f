//! Format-neutral sensor samples: what each sensor measured and when, before
//! any wire format. The adapter module turns them into 7k, NMEA and PD0
//! bytes with the drivers' encoders.
//!
//! Sonar frame: x forward, y starboard, z down. A beam's across-track angle
//! is positive to starboard; slant range = twtt × c / 2; detection sample =
//! range × 2 / c × sample rate (c: the sound speed the sonar reports).

use serde::{Deserialize, Serialize};

use crate::scenario::SensorId;

/// When a sample happened, on three clocks.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Stamp {
    /// True UTC of the measurement, ns since the Unix epoch.
    pub utc_ns: i64,
    /// The sensor's own time stamp for it (its clock: offset, drift, steps).
    pub sensor_ns: i64,
    /// The host clock (`CLOCK_REALTIME`) when the first byte reaches the host.
    pub host_ns: i64,
    /// The host's `CLOCK_MONOTONIC` at the same instant.
    pub host_mono_ns: u64,
}

/// One beam's detection as the MB2250 reports it (7027 raw detection).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SonarBeam {
    pub beam: u16,
    /// Receive angle across track, radians, positive to starboard.
    pub rx_angle: f32,
    /// Detection point in samples from transmit; `None`: no detection.
    pub detection_sample: Option<f32>,
    /// Two-way travel time of the detection, seconds (`None`: no detection).
    pub twtt_s: Option<f64>,
    /// 7027 quality bits: 1 brightness filter passed, 2 colinearity passed (3 = good).
    pub quality: u32,
    /// The sonar's own range uncertainty estimate (1 sigma), metres.
    pub uncertainty: f32,
    /// Backscatter intensity, arbitrary linear units.
    pub intensity: f32,
}

/// One MB2250 ping: settings plus all beams (7000 + 7004 + 7027 in 7k).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SonarPing {
    pub ping: u32,
    pub stamp: Stamp,
    /// Sound speed the sonar uses, m/s.
    pub sound_speed: f64,
    /// Sample rate of the detection samples, Hz.
    pub sample_rate: f64,
    /// Along/across beam width, radians.
    pub beam_width: f32,
    pub min_range: f32,
    pub max_range: f32,
    pub beams: Vec<SonarBeam>,
}

/// One INS output (position, depth, attitude, velocity), as navigated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InsSample {
    pub stamp: Stamp,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// UTM of the same position (scenario zone).
    pub easting: f64,
    pub northing: f64,
    /// Depth of the vehicle reference point, metres, positive down.
    pub depth: f64,
    /// Radians: roll starboard down +, pitch bow up +, heading clockwise from north in [0, 2π).
    pub roll: f64,
    pub pitch: f64,
    pub heading: f64,
    /// Ground velocity, m/s east, north, up.
    pub vel_enu: [f64; 3],
}

/// One DVL bottom-track ensemble.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DvlSample {
    pub stamp: Stamp,
    pub ensemble: u32,
    /// Mean of the valid beams' vertical ranges, metres (`None`: no bottom lock).
    pub altitude: Option<f64>,
    /// Vertical range to the bottom per Janus beam (beam 1..4 at azimuths
    /// 45°, 135°, 225°, 315° clockwise from forward), metres.
    pub beam_range: [Option<f64>; 4],
    /// Velocity over ground in the vehicle frame (x fwd, y stbd, z down), m/s.
    pub vel_body: [f64; 3],
}

/// A PPS assert edge as the host's PPS API would time-stamp it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PpsEdge {
    pub sequence: u32,
    /// The UTC second the edge marks, seconds since the Unix epoch.
    pub utc_second: i64,
    /// Host clock (`CLOCK_REALTIME`) at the edge, ns: the kernel's assert time stamp.
    pub host_ns: i64,
    /// Host `CLOCK_MONOTONIC` at the edge.
    pub host_mono_ns: u64,
}

/// Things happening on a stream that are not measurements.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum StreamEvent {
    /// Bytes of garbage on the sensor's line, between two messages.
    Garbage { sensor: SensorId, host_ns: i64, host_mono_ns: u64, bytes: Vec<u8> },
    /// The sonar's TCP connection drops.
    SonarDisconnect { host_ns: i64 },
    /// The sonar accepts connections again.
    SonarReconnect { host_ns: i64 },
}

impl StreamEvent {
    pub fn host_ns(&self) -> i64 {
        match self {
            StreamEvent::Garbage { host_ns, .. }
            | StreamEvent::SonarDisconnect { host_ns }
            | StreamEvent::SonarReconnect { host_ns } => *host_ns,
        }
    }
}
