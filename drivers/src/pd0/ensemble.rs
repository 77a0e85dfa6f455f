//! The decoded ensemble and its typed blocks.

use super::BAD_VELOCITY;
use crate::nmea::num::{days_from_civil, valid_date};
use crate::rx::RxTime;
use serde::{Deserialize, Serialize};

/// Fixed leader (0x0000): the instrument's configuration.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct FixedLeader {
    pub firmware_version: u8,
    pub firmware_revision: u8,
    /// System configuration bits (frequency, beam pattern, orientation, beam angle, beam config).
    pub system_config: u16,
    /// Non-zero for simulated data.
    pub real_sim_flag: u8,
    pub lag_length: u8,
    pub beams: u8,
    pub cells: u8,
    pub pings_per_ensemble: u16,
    pub cell_length_cm: u16,
    pub blank_after_transmit_cm: u16,
    pub profiling_mode: u8,
    pub low_correlation_threshold: u8,
    pub code_repetitions: u8,
    pub percent_good_min: u8,
    pub error_velocity_max_mm_s: u16,
    /// Time between pings: minutes, seconds, hundredths.
    pub time_per_ping: [u8; 3],
    /// EX command: coordinate system (bits 3-4), tilts, 3-beam, bin mapping.
    pub coord_transform: u8,
    pub heading_alignment_cdeg: i16,
    pub heading_bias_cdeg: i16,
    pub sensor_source: u8,
    pub sensors_available: u8,
    pub bin1_distance_cm: u16,
    pub transmit_pulse_length_cm: u16,
    pub reference_layer: [u8; 2],
    pub false_target_threshold: u8,
    pub spare: u8,
    pub transmit_lag_distance_cm: u16,
    pub cpu_board_serial: [u8; 8],
    pub system_bandwidth: u16,
    pub system_power: u8,
    pub spare2: u8,
    pub serial_number: u32,
    /// Workhorse only (59-byte leader).
    pub beam_angle_deg: Option<u8>,
    /// Bytes after the decoded fields (newer firmware).
    pub extra: Vec<u8>,
}

impl FixedLeader {
    /// Nominal frequency, kHz, from the system configuration bits.
    pub fn frequency_khz(&self) -> Option<u32> {
        [75, 150, 300, 600, 1200, 2400].get(usize::from(self.system_config & 0x7)).copied()
    }
    /// True when the transducer faces up.
    pub fn upward(&self) -> bool {
        self.system_config & 0x80 != 0
    }
    /// Coordinate system of velocities: 0 beam, 1 instrument, 2 ship, 3 earth.
    pub fn coordinate_system(&self) -> u8 {
        (self.coord_transform >> 3) & 0x3
    }
}

/// Variable leader (0x0080): per-ensemble state and the instrument's clock.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct VariableLeader {
    /// Ensemble number including its MSB byte.
    pub ensemble_number: u32,
    /// Real-time clock: year (2 digits), month, day, hour, minute, second, hundredths.
    pub rtc: [u8; 7],
    pub bit_result: u16,
    pub sound_speed_m_s: u16,
    pub transducer_depth_dm: u16,
    pub heading_cdeg: u16,
    pub pitch_cdeg: i16,
    pub roll_cdeg: i16,
    pub salinity_ppt: u16,
    pub temperature_cdeg_c: i16,
    /// Minimum pre-ping wait: minutes, seconds, hundredths.
    pub pre_ping_wait: [u8; 3],
    pub heading_sd_deg: u8,
    /// 0.1° units.
    pub pitch_sd: u8,
    /// 0.1° units.
    pub roll_sd: u8,
    pub adc: [u8; 8],
    pub error_status: u32,
    pub spare: u16,
    /// Pressure, deca-pascal (0 on instruments without a sensor).
    pub pressure_dapa: u32,
    pub pressure_variance_dapa: u32,
    /// Byte 56, before the Y2K clock (only kept when the clock is present).
    pub spare2: u8,
    /// Y2K clock: century, year, month, day, hour, minute, second, hundredths (65-byte leader).
    pub rtc_y2k: Option<[u8; 8]>,
    pub extra: Vec<u8>,
}

impl VariableLeader {
    /// The instrument's own time of the ensemble, ns since the Unix epoch,
    /// from the Y2K clock when present, else the two-digit-year clock.
    pub fn sensor_time_ns(&self) -> Option<i64> {
        let (year, rest) = match self.rtc_y2k {
            Some([c, y, mo, d, h, mi, s, hs]) => {
                (i64::from(c) * 100 + i64::from(y), [mo, d, h, mi, s, hs])
            }
            None => {
                let [y, mo, d, h, mi, s, hs] = self.rtc;
                (if y < 80 { 2000 } else { 1900 } + i64::from(y), [mo, d, h, mi, s, hs])
            }
        };
        let [month, day, hour, minute, second, hundredths] = rest.map(u32::from);
        if !valid_date(year, month, day)
            || hour > 23
            || minute > 59
            || second > 60
            || hundredths > 99
        {
            return None;
        }
        let secs = days_from_civil(year, month, day) * 86_400
            + i64::from(hour * 3600 + minute * 60 + second);
        Some(secs * 1_000_000_000 + i64::from(hundredths) * 10_000_000)
    }
    pub fn heading_deg(&self) -> f64 {
        f64::from(self.heading_cdeg) / 100.0
    }
    pub fn pitch_deg(&self) -> f64 {
        f64::from(self.pitch_cdeg) / 100.0
    }
    pub fn roll_deg(&self) -> f64 {
        f64::from(self.roll_cdeg) / 100.0
    }
}

/// Per-cell, per-beam values, cell-major as PD0 stores them.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Cells<T> {
    pub beams: usize,
    pub values: Vec<T>,
    /// Bytes after the cells within the block (a Workhorse ends its last
    /// block with 2 reserved bytes); kept so re-encoding is byte exact.
    pub extra: Vec<u8>,
}

impl<T: Copy> Cells<T> {
    pub fn get(&self, cell: usize, beam: usize) -> Option<T> {
        if beam >= self.beams {
            return None;
        }
        self.values.get(cell.checked_mul(self.beams)?.checked_add(beam)?).copied()
    }
    pub fn cells(&self) -> usize {
        self.values.len().checked_div(self.beams).unwrap_or(0)
    }
    /// One beam's profile, cell by cell.
    pub fn beam(&self, beam: usize) -> Vec<T> {
        (0..self.cells()).filter_map(|c| self.get(c, beam)).collect()
    }
}

/// Bottom track (0x0600): per-beam range to the seabed and velocity over it.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct BottomTrack {
    pub pings_per_ensemble: u16,
    pub delay_before_reacquire: u16,
    pub correlation_min: u8,
    pub amplitude_min: u8,
    pub percent_good_min: u8,
    pub mode: u8,
    pub error_velocity_max_mm_s: u16,
    pub reserved: [u8; 4],
    /// Low 16 bits of the per-beam range, cm (see [`BottomTrack::range_cm`]).
    pub range_lsw_cm: [u16; 4],
    /// mm/s, [`BAD_VELOCITY`] when invalid.
    pub velocity_mm_s: [i16; 4],
    pub correlation: [u8; 4],
    pub evaluation_amplitude: [u8; 4],
    pub percent_good: [u8; 4],
    pub ref_layer_min_dm: u16,
    pub ref_layer_near_dm: u16,
    pub ref_layer_far_dm: u16,
    pub ref_velocity_mm_s: [i16; 4],
    pub ref_correlation: [u8; 4],
    pub ref_intensity: [u8; 4],
    pub ref_percent_good: [u8; 4],
    pub max_depth_dm: u16,
    pub rssi_amplitude: [u8; 4],
    pub gain: u8,
    /// High byte of each range (bits 16-23), absent on old firmware.
    pub range_msb: Option<[u8; 4]>,
    pub extra: Vec<u8>,
}

impl BottomTrack {
    /// Range to the bottom along `beam`, cm; 0 means no detection.
    pub fn range_cm(&self, beam: usize) -> Option<u32> {
        let lsw = u32::from(*self.range_lsw_cm.get(beam)?);
        let msb = self.range_msb.map_or(0, |m| u32::from(m.get(beam).copied().unwrap_or(0)));
        Some(msb << 16 | lsw)
    }
    /// Velocity over ground along `beam` (in the ensemble's coordinate system), m/s.
    pub fn velocity_m_s(&self, beam: usize) -> Option<f64> {
        let v = *self.velocity_mm_s.get(beam)?;
        (v != BAD_VELOCITY).then(|| f64::from(v) / 1000.0)
    }
}

/// A block with an id this crate does not decode (or could not slice), kept whole.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RawBlock {
    pub id: u16,
    /// Block bytes after the 2-byte id.
    pub data: Vec<u8>,
}

/// One PD0 ensemble.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Ensemble {
    /// Host receive time of the chunk holding the first `7F`.
    pub rx: RxTime,
    /// Byte offset of the first `7F` in the stream.
    pub offset: u64,
    /// Header byte 4 (spare).
    pub header_spare: u8,
    pub fixed_leader: Option<FixedLeader>,
    pub variable_leader: Option<VariableLeader>,
    /// mm/s, [`BAD_VELOCITY`] when invalid.
    pub velocity: Option<Cells<i16>>,
    pub correlation: Option<Cells<u8>>,
    pub echo_intensity: Option<Cells<u8>>,
    pub percent_good: Option<Cells<u8>>,
    pub bottom_track: Option<BottomTrack>,
    pub other_blocks: Vec<RawBlock>,
}

impl Ensemble {
    /// Instrument time from the variable leader.
    pub fn sensor_time_ns(&self) -> Option<i64> {
        self.variable_leader.as_ref()?.sensor_time_ns()
    }
}
