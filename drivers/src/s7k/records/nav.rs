//! Navigation records: 1003 position, 1012 roll/pitch/heave, 1013 heading,
//! 1015 navigation, 1016 attitude.

use serde::{Deserialize, Serialize};

use crate::s7k::S7kError;
use crate::s7k::bytes::{Reader, Writer};

/// Record 1003: a position fix.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Position {
    /// 0 = WGS84.
    pub datum: u32,
    pub latency_s: f32,
    /// Latitude (rad) when `position_type` is 0, northing (m) when 1.
    pub lat_or_northing: f64,
    /// Longitude (rad) when `position_type` is 0, easting (m) when 1.
    pub lon_or_easting: f64,
    pub height_m: f64,
    /// 0 geographic, 1 grid.
    pub position_type: u8,
    pub utm_zone: u8,
    /// 0 navigation quality, 1 dead reckoning.
    pub quality: u8,
    /// 0 GPS, 1 DGPS, ..., 15 RTK fixed, 16 RTK float.
    pub method: u8,
    pub satellites: u8,
}

impl Position {
    pub const LEN: usize = 37;
    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        Ok(Self {
            datum: r.u32("datum")?,
            latency_s: r.f32("latency")?,
            lat_or_northing: r.f64("latitude")?,
            lon_or_easting: r.f64("longitude")?,
            height_m: r.f64("height")?,
            position_type: r.u8("position_type")?,
            utm_zone: r.u8("utm_zone")?,
            quality: r.u8("quality")?,
            method: r.u8("method")?,
            satellites: r.u8("satellites")?,
        })
    }
    pub(super) fn write(&self, w: &mut Writer) {
        w.u32(self.datum);
        w.f32(self.latency_s);
        w.f64(self.lat_or_northing);
        w.f64(self.lon_or_easting);
        w.f64(self.height_m);
        w.u8(self.position_type);
        w.u8(self.utm_zone);
        w.u8(self.quality);
        w.u8(self.method);
        w.u8(self.satellites);
    }
}

/// Record 1012: roll, pitch, heave.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RollPitchHeave {
    pub roll_rad: f32,
    pub pitch_rad: f32,
    pub heave_m: f32,
}

impl RollPitchHeave {
    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        Ok(Self { roll_rad: r.f32("roll")?, pitch_rad: r.f32("pitch")?, heave_m: r.f32("heave")? })
    }
    pub(super) fn write(&self, w: &mut Writer) {
        w.f32(self.roll_rad);
        w.f32(self.pitch_rad);
        w.f32(self.heave_m);
    }
}

/// Record 1013: heading.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Heading {
    pub heading_rad: f32,
}

impl Heading {
    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        Ok(Self { heading_rad: r.f32("heading")? })
    }
    pub(super) fn write(&self, w: &mut Writer) {
        w.f32(self.heading_rad);
    }
}

/// Record 1015: navigation (position, height, speed and course over ground, heading).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Navigation {
    /// 1 ellipsoid, 2 geoid, 3 chart datum.
    pub vertical_reference: u8,
    pub latitude_rad: f64,
    pub longitude_rad: f64,
    pub horizontal_accuracy_m: f32,
    pub height_m: f32,
    pub vertical_accuracy_m: f32,
    pub speed_over_ground_mps: f32,
    pub course_over_ground_rad: f32,
    pub heading_rad: f32,
}

impl Navigation {
    pub const LEN: usize = 41;
    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        Ok(Self {
            vertical_reference: r.u8("vertical_reference")?,
            latitude_rad: r.f64("latitude")?,
            longitude_rad: r.f64("longitude")?,
            horizontal_accuracy_m: r.f32("horizontal_accuracy")?,
            height_m: r.f32("height")?,
            vertical_accuracy_m: r.f32("vertical_accuracy")?,
            speed_over_ground_mps: r.f32("speed_over_ground")?,
            course_over_ground_rad: r.f32("course_over_ground")?,
            heading_rad: r.f32("heading")?,
        })
    }
    pub(super) fn write(&self, w: &mut Writer) {
        w.u8(self.vertical_reference);
        w.f64(self.latitude_rad);
        w.f64(self.longitude_rad);
        w.f32(self.horizontal_accuracy_m);
        w.f32(self.height_m);
        w.f32(self.vertical_accuracy_m);
        w.f32(self.speed_over_ground_mps);
        w.f32(self.course_over_ground_rad);
        w.f32(self.heading_rad);
    }
}

/// Record 1016: a burst of attitude samples.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Attitude {
    pub samples: Vec<AttitudeSample>,
}

/// One 1016 sample (18 bytes).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct AttitudeSample {
    /// Milliseconds after the record's DRF time.
    pub dt_ms: u16,
    pub roll_rad: f32,
    pub pitch_rad: f32,
    pub heave_m: f32,
    pub heading_rad: f32,
}

impl Attitude {
    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let n = r.u8("sample_count")?;
        let n = r.check_count(u64::from(n), 18, "samples")?;
        let mut samples = Vec::with_capacity(n);
        for _ in 0..n {
            samples.push(AttitudeSample {
                dt_ms: r.u16("dt_ms")?,
                roll_rad: r.f32("roll")?,
                pitch_rad: r.f32("pitch")?,
                heave_m: r.f32("heave")?,
                heading_rad: r.f32("heading")?,
            });
        }
        Ok(Self { samples })
    }
    /// At most 255 samples fit in one record; the rest are not written.
    pub(super) fn write(&self, w: &mut Writer) {
        let n = self.samples.len().min(255);
        w.u8(n as u8);
        for s in self.samples.iter().take(n) {
            w.u16(s.dt_ms);
            w.f32(s.roll_rad);
            w.f32(s.pitch_rad);
            w.f32(s.heave_m);
            w.f32(s.heading_rad);
        }
    }
}
