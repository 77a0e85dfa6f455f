//! Per-beam records: 7004 beam geometry, 7006 bathymetry, 7027 raw detections.

use serde::{Deserialize, Serialize};

use super::RAW_DETECTION;
use crate::s7k::S7kError;
use crate::s7k::bytes::{Reader, Writer};

/// Record 7004: receive beam directions and widths (planar arrays of `N`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BeamGeometry {
    pub sonar_id: u64,
    /// Along-track (vertical) steering angle per beam.
    pub along_track_angle_rad: Vec<f32>,
    /// Across-track (horizontal) steering angle per beam.
    pub across_track_angle_rad: Vec<f32>,
    /// -3 dB beam width along-track (Y).
    pub beamwidth_along_rad: Vec<f32>,
    /// -3 dB beam width across-track (X).
    pub beamwidth_across_rad: Vec<f32>,
    /// Tx delay in fractional samples; only HydroSweep sonars send it,
    /// detected from the record size.
    pub tx_delay_samples: Option<Vec<f32>>,
}

impl BeamGeometry {
    pub fn beam_count(&self) -> usize {
        self.across_track_angle_rad.len()
    }

    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let sonar_id = r.u64("sonar_id")?;
        let n = r.u32("beam_count")?;
        let n = r.check_count(u64::from(n), 16, "beam arrays")?;
        let along = r.f32_array(n, "along_track_angle")?;
        let across = r.f32_array(n, "across_track_angle")?;
        let bw_along = r.f32_array(n, "beamwidth_along")?;
        let bw_across = r.f32_array(n, "beamwidth_across")?;
        let tx_delay =
            if n > 0 && r.remaining() >= 4 * n { Some(r.f32_array(n, "tx_delay")?) } else { None };
        Ok(Self {
            sonar_id,
            along_track_angle_rad: along,
            across_track_angle_rad: across,
            beamwidth_along_rad: bw_along,
            beamwidth_across_rad: bw_across,
            tx_delay_samples: tx_delay,
        })
    }

    pub(super) fn write(&self, w: &mut Writer) {
        let n = self.beam_count();
        w.u64(self.sonar_id);
        w.u32(n as u32);
        // Arrays of unequal length are padded/cut to the across-track count so
        // the record stays self-consistent.
        for a in [
            &self.along_track_angle_rad,
            &self.across_track_angle_rad,
            &self.beamwidth_along_rad,
            &self.beamwidth_across_rad,
        ] {
            write_n(w, a, n);
        }
        if let Some(d) = &self.tx_delay_samples {
            write_n(w, d, n);
        }
    }
}

fn write_n(w: &mut Writer, v: &[f32], n: usize) {
    for i in 0..n {
        w.f32(v.get(i).copied().unwrap_or(0.0));
    }
}

fn write_n_u8(w: &mut Writer, v: &[u8], n: usize) {
    for i in 0..n {
        w.u8(v.get(i).copied().unwrap_or(0));
    }
}

/// Record 7006: bathymetric data (deprecated by 7027, still sent by many sonars).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Bathymetry {
    pub sonar_id: u64,
    pub ping_number: u32,
    pub multi_ping: u16,
    /// Bit 0 layer compensation, bit 1 XYZ compensation.
    pub flags: u8,
    /// 0 measured, 1 manually entered.
    pub sound_velocity_flag: u8,
    pub sound_velocity_mps: f32,
    /// Two-way travel time per beam.
    pub range_twtt_s: Vec<f32>,
    /// Quality bit field per beam (bit 0 brightness, bit 1 colinearity, bit 2 magnitude, bit 3 phase).
    pub quality: Vec<u8>,
    pub intensity: Vec<f32>,
    /// Min/max depth gate (two-way travel time), when the record carries them.
    pub depth_gates_s: Option<(Vec<f32>, Vec<f32>)>,
}

impl Bathymetry {
    pub fn beam_count(&self) -> usize {
        self.range_twtt_s.len()
    }

    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let sonar_id = r.u64("sonar_id")?;
        let ping_number = r.u32("ping_number")?;
        let multi_ping = r.u16("multi_ping")?;
        let n = r.u32("beam_count")?;
        let flags = r.u8("flags")?;
        let sound_velocity_flag = r.u8("sound_velocity_flag")?;
        let sound_velocity_mps = r.f32("sound_velocity")?;
        let n = r.check_count(u64::from(n), 9, "beam arrays")?;
        let range_twtt_s = r.f32_array(n, "range")?;
        let quality = r.take(n, "quality")?.to_vec();
        let intensity = r.f32_array(n, "intensity")?;
        let depth_gates_s = if n > 0 && r.remaining() >= 8 * n {
            Some((r.f32_array(n, "min_depth_gate")?, r.f32_array(n, "max_depth_gate")?))
        } else {
            None
        };
        Ok(Self {
            sonar_id,
            ping_number,
            multi_ping,
            flags,
            sound_velocity_flag,
            sound_velocity_mps,
            range_twtt_s,
            quality,
            intensity,
            depth_gates_s,
        })
    }

    pub(super) fn write(&self, w: &mut Writer) {
        let n = self.beam_count();
        w.u64(self.sonar_id);
        w.u32(self.ping_number);
        w.u16(self.multi_ping);
        w.u32(n as u32);
        w.u8(self.flags);
        w.u8(self.sound_velocity_flag);
        w.f32(self.sound_velocity_mps);
        write_n(w, &self.range_twtt_s, n);
        write_n_u8(w, &self.quality, n);
        write_n(w, &self.intensity, n);
        if let Some((min, max)) = &self.depth_gates_s {
            write_n(w, min, n);
            write_n(w, max, n);
        }
    }
}

/// Record 7027: raw detections, one per detected beam.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RawDetection {
    pub sonar_id: u64,
    pub ping_number: u32,
    pub multi_ping: u16,
    /// Bytes per detection in the data section (34 in DFD v3; larger in
    /// newer versions, the extra bytes are kept in `detection_extra`).
    pub data_field_size: u32,
    pub detection_algorithm: u8,
    pub flags: u32,
    pub sample_rate_hz: f32,
    pub tx_angle_rad: f32,
    pub applied_roll_rad: f32,
    pub reserved: [u32; 15],
    pub detections: Vec<Detection>,
    /// For `data_field_size > 34`: the extra bytes of every detection, concatenated.
    pub detection_extra: Vec<u8>,
}

impl Default for RawDetection {
    fn default() -> Self {
        Self {
            sonar_id: 0,
            ping_number: 0,
            multi_ping: 0,
            data_field_size: Detection::LEN as u32,
            detection_algorithm: 0,
            flags: 0,
            sample_rate_hz: 0.0,
            tx_angle_rad: 0.0,
            applied_roll_rad: 0.0,
            reserved: [0; 15],
            detections: Vec::new(),
            detection_extra: Vec::new(),
        }
    }
}

/// One beam's detection in a 7027 record (34 bytes).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    pub beam: u16,
    /// Fractional sample index of the detection; zero is transmit time.
    pub detection_point: f32,
    /// Receive steering angle (across-track).
    pub rx_angle_rad: f32,
    /// Bit 0 magnitude, bit 1 phase, bits 2-8 quality type, bits 9-12 priority.
    pub flags: u32,
    pub quality: u32,
    pub uncertainty: f32,
    pub intensity: f32,
    pub min_limit: f32,
    pub max_limit: f32,
}

impl Detection {
    pub const LEN: usize = 34;

    /// Slant range in metres: two-way sample time × sound speed / 2.
    pub fn range_m(&self, sample_rate_hz: f32, sound_velocity_mps: f32) -> f64 {
        f64::from(self.detection_point) / f64::from(sample_rate_hz) * f64::from(sound_velocity_mps)
            / 2.0
    }
}

impl RawDetection {
    pub const RTH_LEN: usize = 99;

    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let sonar_id = r.u64("sonar_id")?;
        let ping_number = r.u32("ping_number")?;
        let multi_ping = r.u16("multi_ping")?;
        let n = r.u32("detection_count")?;
        let size = r.u32("data_field_size")?;
        let detection_algorithm = r.u8("detection_algorithm")?;
        let flags = r.u32("flags")?;
        let sample_rate_hz = r.f32("sample_rate")?;
        let tx_angle_rad = r.f32("tx_angle")?;
        let applied_roll_rad = r.f32("applied_roll")?;
        let mut reserved = [0u32; 15];
        for x in &mut reserved {
            *x = r.u32("reserved")?;
        }
        if (size as usize) < Detection::LEN {
            return Err(S7kError::Field {
                record_type: RAW_DETECTION,
                field: "data_field_size",
                value: u64::from(size),
            });
        }
        let n = r.check_count(u64::from(n), size as usize, "detections")?;
        let extra_len = size as usize - Detection::LEN;
        let mut detections = Vec::with_capacity(n);
        let mut detection_extra = Vec::with_capacity(n * extra_len);
        for _ in 0..n {
            // One bounds check per detection (the count was checked against
            // the body above), its fields at fixed offsets: the loop every
            // ping's beams go through stays tight however it is inlined.
            let d = r.take(size as usize, "detection")?;
            let Some((fixed, extra)) = d.split_first_chunk::<{ Detection::LEN }>() else {
                return Err(S7kError::Field {
                    record_type: RAW_DETECTION,
                    field: "data_field_size",
                    value: u64::from(size),
                });
            };
            let u32_at =
                |i: usize| u32::from_le_bytes([fixed[i], fixed[i + 1], fixed[i + 2], fixed[i + 3]]);
            let f32_at = |i: usize| f32::from_bits(u32_at(i));
            detections.push(Detection {
                beam: u16::from_le_bytes([fixed[0], fixed[1]]),
                detection_point: f32_at(2),
                rx_angle_rad: f32_at(6),
                flags: u32_at(10),
                quality: u32_at(14),
                uncertainty: f32_at(18),
                intensity: f32_at(22),
                min_limit: f32_at(26),
                max_limit: f32_at(30),
            });
            if !extra.is_empty() {
                detection_extra.extend_from_slice(extra);
            }
        }
        Ok(Self {
            sonar_id,
            ping_number,
            multi_ping,
            data_field_size: size,
            detection_algorithm,
            flags,
            sample_rate_hz,
            tx_angle_rad,
            applied_roll_rad,
            reserved,
            detections,
            detection_extra,
        })
    }

    pub(super) fn write(&self, w: &mut Writer) {
        let size = (self.data_field_size as usize).max(Detection::LEN);
        let extra = size - Detection::LEN;
        w.0.reserve(Self::RTH_LEN + self.detections.len() * size);
        w.u64(self.sonar_id);
        w.u32(self.ping_number);
        w.u16(self.multi_ping);
        w.u32(self.detections.len() as u32);
        w.u32(size as u32);
        w.u8(self.detection_algorithm);
        w.u32(self.flags);
        w.f32(self.sample_rate_hz);
        w.f32(self.tx_angle_rad);
        w.f32(self.applied_roll_rad);
        for x in self.reserved {
            w.u32(x);
        }
        for (i, d) in self.detections.iter().enumerate() {
            w.u16(d.beam);
            w.f32(d.detection_point);
            w.f32(d.rx_angle_rad);
            w.u32(d.flags);
            w.u32(d.quality);
            w.f32(d.uncertainty);
            w.f32(d.intensity);
            w.f32(d.min_limit);
            w.f32(d.max_limit);
            for k in 0..extra {
                w.u8(self.detection_extra.get(i * extra + k).copied().unwrap_or(0));
            }
        }
    }
}
