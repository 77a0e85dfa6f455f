//! Teledyne RDI PD0 binary ensembles (DVL); encoder for the simulator.
//!
//! An ensemble is `7F 7F`, a u16 byte count (checksum excluded), a spare
//! byte, the number of data types and one u16 offset per data type (from the
//! first `7F`), then the blocks, then a u16 byte-sum checksum. Block lengths
//! differ by instrument model (fixed leader 59 B on a Workhorse, 58 B on an
//! ExplorerDVL; bottom track 81 vs 85 B), so blocks are always sliced by the
//! offsets, never by assumed lengths.
//!
//! [`Pd0Decoder`] is a streaming decoder: it resynchronises on `7F 7F`,
//! counts checksum mismatches, reports a damaged ensemble with its byte
//! offset and keeps looking from the next byte, so a valid ensemble hidden
//! behind garbage is never lost.

mod encode;

pub use encode::encode_ensemble;

use crate::nmea::num::{days_from_civil, valid_date};
use crate::rx::RxTime;
use crate::summary::DecodeSummary;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Ensemble header id.
pub const SYNC: [u8; 2] = [0x7f, 0x7f];
/// Block ids.
pub const ID_FIXED_LEADER: u16 = 0x0000;
pub const ID_VARIABLE_LEADER: u16 = 0x0080;
pub const ID_VELOCITY: u16 = 0x0100;
pub const ID_CORRELATION: u16 = 0x0200;
pub const ID_ECHO_INTENSITY: u16 = 0x0300;
pub const ID_PERCENT_GOOD: u16 = 0x0400;
pub const ID_BOTTOM_TRACK: u16 = 0x0600;
/// Velocity value the instrument writes when it has none.
pub const BAD_VELOCITY: i16 = -32768;
/// More data types than any TRDI instrument writes; a header claiming more is garbage.
pub const MAX_DATA_TYPES: u8 = 32;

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

/// Why an ensemble (or one of its blocks) could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Pd0Error {
    #[error(
        "ensemble checksum mismatch: computed 0x{computed:04X}, stored 0x{stored:04X} ({len} bytes)"
    )]
    Checksum { computed: u16, stored: u16, len: usize },
    #[error("ensemble header is not valid: {0}")]
    Header(&'static str),
    #[error("ensemble truncated: {have} of {need} bytes")]
    Truncated { have: usize, need: usize },
    #[error("block 0x{id:04X} at ensemble byte {at}: {reason}")]
    Block { id: u16, at: usize, reason: String },
}

fn u16_at(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes([*b.get(at)?, *b.get(at + 1)?]))
}
fn i16_at(b: &[u8], at: usize) -> Option<i16> {
    u16_at(b, at).map(|v| v as i16)
}
fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes([*b.get(at)?, *b.get(at + 1)?, *b.get(at + 2)?, *b.get(at + 3)?]))
}
fn u8_at(b: &[u8], at: usize) -> Option<u8> {
    b.get(at).copied()
}
fn arr<const N: usize>(b: &[u8], at: usize) -> Option<[u8; N]> {
    b.get(at..at + N)?.try_into().ok()
}
fn arr_u16<const N: usize>(b: &[u8], at: usize) -> Option<[u16; N]> {
    let mut out = [0u16; N];
    for (i, v) in out.iter_mut().enumerate() {
        *v = u16_at(b, at + 2 * i)?;
    }
    Some(out)
}
fn arr_i16<const N: usize>(b: &[u8], at: usize) -> Option<[i16; N]> {
    arr_u16::<N>(b, at).map(|a| a.map(|v| v as i16))
}
fn tail(b: &[u8], from: usize) -> Vec<u8> {
    b.get(from..).map(<[u8]>::to_vec).unwrap_or_default()
}

/// Shortest blocks decoded; past these lengths fields are optional.
pub const FIXED_LEADER_MIN: usize = 58;
pub const VARIABLE_LEADER_MIN: usize = 56;
pub const BOTTOM_TRACK_MIN: usize = 77;

fn parse_fixed_leader(b: &[u8]) -> Option<FixedLeader> {
    if b.len() < FIXED_LEADER_MIN {
        return None;
    }
    let beam_angle_deg = u8_at(b, 58);
    Some(FixedLeader {
        firmware_version: u8_at(b, 2)?,
        firmware_revision: u8_at(b, 3)?,
        system_config: u16_at(b, 4)?,
        real_sim_flag: u8_at(b, 6)?,
        lag_length: u8_at(b, 7)?,
        beams: u8_at(b, 8)?,
        cells: u8_at(b, 9)?,
        pings_per_ensemble: u16_at(b, 10)?,
        cell_length_cm: u16_at(b, 12)?,
        blank_after_transmit_cm: u16_at(b, 14)?,
        profiling_mode: u8_at(b, 16)?,
        low_correlation_threshold: u8_at(b, 17)?,
        code_repetitions: u8_at(b, 18)?,
        percent_good_min: u8_at(b, 19)?,
        error_velocity_max_mm_s: u16_at(b, 20)?,
        time_per_ping: arr(b, 22)?,
        coord_transform: u8_at(b, 25)?,
        heading_alignment_cdeg: i16_at(b, 26)?,
        heading_bias_cdeg: i16_at(b, 28)?,
        sensor_source: u8_at(b, 30)?,
        sensors_available: u8_at(b, 31)?,
        bin1_distance_cm: u16_at(b, 32)?,
        transmit_pulse_length_cm: u16_at(b, 34)?,
        reference_layer: arr(b, 36)?,
        false_target_threshold: u8_at(b, 38)?,
        spare: u8_at(b, 39)?,
        transmit_lag_distance_cm: u16_at(b, 40)?,
        cpu_board_serial: arr(b, 42)?,
        system_bandwidth: u16_at(b, 50)?,
        system_power: u8_at(b, 52)?,
        spare2: u8_at(b, 53)?,
        serial_number: u32_at(b, 54)?,
        beam_angle_deg,
        extra: tail(b, 59),
    })
}

fn parse_variable_leader(b: &[u8]) -> Option<VariableLeader> {
    if b.len() < VARIABLE_LEADER_MIN {
        return None;
    }
    let (rtc_y2k, spare2, extra) = match arr::<8>(b, 57) {
        Some(y2k) => (Some(y2k), u8_at(b, 56)?, tail(b, 65)),
        None => (None, 0, tail(b, 56)),
    };
    let ens_lsw = u16_at(b, 2)?;
    let ens_msb = u8_at(b, 11)?;
    Some(VariableLeader {
        ensemble_number: u32::from(ens_msb) << 16 | u32::from(ens_lsw),
        rtc: arr(b, 4)?,
        bit_result: u16_at(b, 12)?,
        sound_speed_m_s: u16_at(b, 14)?,
        transducer_depth_dm: u16_at(b, 16)?,
        heading_cdeg: u16_at(b, 18)?,
        pitch_cdeg: i16_at(b, 20)?,
        roll_cdeg: i16_at(b, 22)?,
        salinity_ppt: u16_at(b, 24)?,
        temperature_cdeg_c: i16_at(b, 26)?,
        pre_ping_wait: arr(b, 28)?,
        heading_sd_deg: u8_at(b, 31)?,
        pitch_sd: u8_at(b, 32)?,
        roll_sd: u8_at(b, 33)?,
        adc: arr(b, 34)?,
        error_status: u32_at(b, 42)?,
        spare: u16_at(b, 46)?,
        pressure_dapa: u32_at(b, 48)?,
        pressure_variance_dapa: u32_at(b, 52)?,
        spare2,
        rtc_y2k,
        extra,
    })
}

fn parse_bottom_track(b: &[u8]) -> Option<BottomTrack> {
    if b.len() < BOTTOM_TRACK_MIN {
        return None;
    }
    let (range_msb, extra) = match arr::<4>(b, 77) {
        Some(m) => (Some(m), tail(b, 81)),
        None => (None, tail(b, 77)),
    };
    Some(BottomTrack {
        pings_per_ensemble: u16_at(b, 2)?,
        delay_before_reacquire: u16_at(b, 4)?,
        correlation_min: u8_at(b, 6)?,
        amplitude_min: u8_at(b, 7)?,
        percent_good_min: u8_at(b, 8)?,
        mode: u8_at(b, 9)?,
        error_velocity_max_mm_s: u16_at(b, 10)?,
        reserved: arr(b, 12)?,
        range_lsw_cm: arr_u16(b, 16)?,
        velocity_mm_s: arr_i16(b, 24)?,
        correlation: arr(b, 32)?,
        evaluation_amplitude: arr(b, 36)?,
        percent_good: arr(b, 40)?,
        ref_layer_min_dm: u16_at(b, 44)?,
        ref_layer_near_dm: u16_at(b, 46)?,
        ref_layer_far_dm: u16_at(b, 48)?,
        ref_velocity_mm_s: arr_i16(b, 50)?,
        ref_correlation: arr(b, 58)?,
        ref_intensity: arr(b, 62)?,
        ref_percent_good: arr(b, 66)?,
        max_depth_dm: u16_at(b, 70)?,
        rssi_amplitude: arr(b, 72)?,
        gain: u8_at(b, 76)?,
        range_msb,
        extra,
    })
}

fn parse_cells_u8(b: &[u8], cells: usize, beams: usize) -> Option<Cells<u8>> {
    let n = cells.checked_mul(beams)?;
    Some(Cells { beams, values: b.get(2..2 + n)?.to_vec(), extra: tail(b, 2 + n) })
}

fn parse_cells_i16(b: &[u8], cells: usize, beams: usize) -> Option<Cells<i16>> {
    let n = cells.checked_mul(beams)?;
    let bytes = b.get(2..2 + 2 * n)?;
    let values =
        bytes.chunks_exact(2).map(|c| i16::from_le_bytes(c.try_into().unwrap_or([0, 0]))).collect();
    Some(Cells { beams, values, extra: tail(b, 2 + 2 * n) })
}

/// Header checks that make a `7F 7F` a candidate ensemble; needs the first
/// `6 + 2 * ntypes + 2` bytes. Returns (nbytes, offsets).
fn check_header(b: &[u8]) -> Result<Option<(usize, Vec<usize>)>, Pd0Error> {
    let (Some(nbytes), Some(&ntypes)) = (u16_at(b, 2), b.get(5)) else { return Ok(None) };
    let nbytes = usize::from(nbytes);
    if ntypes == 0 || ntypes > MAX_DATA_TYPES {
        return Err(Pd0Error::Header("data type count out of range"));
    }
    let header_len = 6 + 2 * usize::from(ntypes);
    if nbytes < header_len + 2 {
        return Err(Pd0Error::Header("byte count shorter than the header"));
    }
    if b.len() < header_len + 2 {
        return Ok(None);
    }
    let mut offsets = Vec::with_capacity(usize::from(ntypes));
    let mut prev = header_len - 1;
    for i in 0..usize::from(ntypes) {
        let off = usize::from(u16_at(b, 6 + 2 * i).unwrap_or(0));
        if off <= prev || off + 2 > nbytes {
            return Err(Pd0Error::Header("block offsets out of order or past the end"));
        }
        prev = off;
        offsets.push(off);
    }
    // Every TRDI ensemble begins with its fixed leader; demanding it keeps
    // a stray 7F 7F in garbage from holding up the stream.
    if offsets.first() != Some(&header_len) || u16_at(b, header_len) != Some(ID_FIXED_LEADER) {
        return Err(Pd0Error::Header("first block is not a fixed leader"));
    }
    Ok(Some((nbytes, offsets)))
}

/// Block-level problems found in an ensemble whose checksum matched.
pub type BlockIssues = Vec<Pd0Error>;

/// Decodes one complete, checksum-verified ensemble (`bytes` = exactly the ensemble + checksum).
fn decode_blocks(bytes: &[u8], nbytes: usize, offsets: &[usize]) -> (Ensemble, BlockIssues) {
    let mut e =
        Ensemble { header_spare: bytes.get(4).copied().unwrap_or(0), ..Ensemble::default() };
    let mut issues = Vec::new();
    // Leaders first: the cell data needs the cell and beam counts.
    let mut blocks: Vec<(usize, u16, &[u8])> = Vec::with_capacity(offsets.len());
    for (i, &start) in offsets.iter().enumerate() {
        let end = offsets.get(i + 1).copied().unwrap_or(nbytes);
        let block = bytes.get(start..end).unwrap_or(&[]);
        blocks.push((start, u16_at(block, 0).unwrap_or(0), block));
    }
    let raw = |e: &mut Ensemble, id: u16, block: &[u8]| {
        e.other_blocks.push(RawBlock { id, data: block.get(2..).unwrap_or(&[]).to_vec() });
    };
    for &(at, id, block) in &blocks {
        let short = |what: &str, min: usize| Pd0Error::Block {
            id,
            at,
            reason: format!("{what} block is {} bytes, needs at least {min}", block.len()),
        };
        match id {
            ID_FIXED_LEADER if e.fixed_leader.is_none() => match parse_fixed_leader(block) {
                Some(fl) => e.fixed_leader = Some(fl),
                None => {
                    issues.push(short("fixed leader", FIXED_LEADER_MIN));
                    raw(&mut e, id, block);
                }
            },
            ID_VARIABLE_LEADER if e.variable_leader.is_none() => match parse_variable_leader(block)
            {
                Some(vl) => e.variable_leader = Some(vl),
                None => {
                    issues.push(short("variable leader", VARIABLE_LEADER_MIN));
                    raw(&mut e, id, block);
                }
            },
            ID_BOTTOM_TRACK if e.bottom_track.is_none() => match parse_bottom_track(block) {
                Some(bt) => e.bottom_track = Some(bt),
                None => {
                    issues.push(short("bottom track", BOTTOM_TRACK_MIN));
                    raw(&mut e, id, block);
                }
            },
            // A repeated leader or bottom track: keep it, do not overwrite.
            ID_FIXED_LEADER | ID_VARIABLE_LEADER | ID_BOTTOM_TRACK => raw(&mut e, id, block),
            _ => {}
        }
    }
    let dims = e.fixed_leader.as_ref().map(|fl| (usize::from(fl.cells), usize::from(fl.beams)));
    for &(at, id, block) in &blocks {
        let kind = match id {
            ID_VELOCITY => 0,
            ID_CORRELATION => 1,
            ID_ECHO_INTENSITY => 2,
            ID_PERCENT_GOOD => 3,
            ID_FIXED_LEADER | ID_VARIABLE_LEADER | ID_BOTTOM_TRACK => continue,
            _ => {
                raw(&mut e, id, block);
                continue;
            }
        };
        let Some((cells, beams)) = dims else {
            issues.push(Pd0Error::Block {
                id,
                at,
                reason: "no fixed leader to give cells and beams".into(),
            });
            raw(&mut e, id, block);
            continue;
        };
        let ok = match kind {
            0 if e.velocity.is_none() => {
                parse_cells_i16(block, cells, beams).map(|c| e.velocity = Some(c))
            }
            1 if e.correlation.is_none() => {
                parse_cells_u8(block, cells, beams).map(|c| e.correlation = Some(c))
            }
            2 if e.echo_intensity.is_none() => {
                parse_cells_u8(block, cells, beams).map(|c| e.echo_intensity = Some(c))
            }
            3 if e.percent_good.is_none() => {
                parse_cells_u8(block, cells, beams).map(|c| e.percent_good = Some(c))
            }
            _ => None,
        };
        if ok.is_none() {
            let per = if kind == 0 { 2 } else { 1 };
            issues.push(Pd0Error::Block {
                id,
                at,
                reason: format!(
                    "{} bytes, {cells} cells x {beams} beams need {} (or a repeated block)",
                    block.len(),
                    2 + per * cells * beams
                ),
            });
            raw(&mut e, id, block);
        }
    }
    (e, issues)
}

fn byte_sum(b: &[u8]) -> u16 {
    b.iter().fold(0u16, |acc, &x| acc.wrapping_add(u16::from(x)))
}

/// Decodes one ensemble at the start of `bytes` (which may hold more after it).
/// Returns the ensemble, its length with checksum, and block-level problems.
pub fn parse_ensemble(bytes: &[u8]) -> Result<(Ensemble, usize, BlockIssues), Pd0Error> {
    if bytes.get(..2) != Some(&SYNC[..]) {
        return Err(Pd0Error::Header("no 7F 7F header id"));
    }
    let (nbytes, offsets) =
        check_header(bytes)?.ok_or(Pd0Error::Truncated { have: bytes.len(), need: 8 })?;
    let total = nbytes + 2;
    let Some(ens) = bytes.get(..total) else {
        return Err(Pd0Error::Truncated { have: bytes.len(), need: total });
    };
    let computed = byte_sum(ens.get(..nbytes).unwrap_or(&[]));
    let stored = u16_at(ens, nbytes).unwrap_or(0);
    if computed != stored {
        return Err(Pd0Error::Checksum { computed, stored, len: total });
    }
    let (e, issues) = decode_blocks(ens, nbytes, &offsets);
    Ok((e, total, issues))
}

/// Summary keys per block kind, in the order `seafuse decode` lists them.
fn block_key(id: u16) -> Option<&'static str> {
    Some(match id {
        ID_FIXED_LEADER => "fixed_leader",
        ID_VARIABLE_LEADER => "variable_leader",
        ID_VELOCITY => "velocity",
        ID_CORRELATION => "correlation",
        ID_ECHO_INTENSITY => "echo_intensity",
        ID_PERCENT_GOOD => "percent_good",
        ID_BOTTOM_TRACK => "bottom_track",
        _ => return None,
    })
}

/// Streaming PD0 decoder. See the module documentation.
#[derive(Debug, Default)]
pub struct Pd0Decoder {
    buf: Vec<u8>,
    /// Stream offset of `buf[0]`.
    buf_start: u64,
    /// (stream offset, receive time) of each chunk still (partly) in `buf`.
    chunks: VecDeque<(u64, RxTime)>,
    fed: u64,
    summary: DecodeSummary,
}

impl Pd0Decoder {
    pub fn new() -> Self {
        Self { summary: DecodeSummary::new("pd0"), ..Self::default() }
    }

    fn rx_at(&self, offset: u64) -> RxTime {
        self.chunks
            .iter()
            .rev()
            .find(|(start, _)| *start <= offset)
            .map(|(_, rx)| *rx)
            .unwrap_or_default()
    }

    /// Decodes every ensemble completed by `chunk`, appending them to `out`.
    pub fn feed(&mut self, chunk: &[u8], rx: RxTime, out: &mut Vec<Ensemble>) {
        if chunk.is_empty() {
            return;
        }
        self.chunks.push_back((self.fed, rx));
        self.fed += chunk.len() as u64;
        self.summary.bytes = self.fed;
        self.buf.extend_from_slice(chunk);
        self.run(false, out);
    }

    /// Ends the stream: whatever is left cannot complete and is reported.
    pub fn finish(&mut self, out: &mut Vec<Ensemble>) {
        self.run(true, out);
    }

    fn run(&mut self, at_end: bool, out: &mut Vec<Ensemble>) {
        let mut pos = 0usize;
        let mut skipped_from: Option<usize> = None;
        while pos < self.buf.len() {
            let rest = self.buf.get(pos..).unwrap_or(&[]);
            // Jump to the next candidate header.
            let next = memchr::memmem::find(rest, &SYNC);
            let Some(found) = next else {
                // Keep a trailing 7F: it may be the first half of a header.
                let keep = usize::from(!at_end && rest.last() == Some(&0x7f));
                skipped_from.get_or_insert(pos);
                pos = self.buf.len() - keep;
                break;
            };
            if found > 0 {
                skipped_from.get_or_insert(pos);
                pos += found;
            }
            let cand = self.buf.get(pos..).unwrap_or(&[]);
            let offset = self.buf_start + pos as u64;
            match parse_ensemble(cand) {
                Ok((mut e, len, issues)) => {
                    self.close_skip(&mut skipped_from, pos);
                    for issue in issues {
                        self.summary.issue(offset, issue.to_string());
                    }
                    e.offset = offset;
                    e.rx = self.rx_at(offset);
                    self.count(&e);
                    out.push(e);
                    pos += len;
                }
                Err(Pd0Error::Truncated { have, need }) => {
                    if at_end {
                        self.summary.issue(
                            offset,
                            format!("ensemble truncated at end of input: {have} of {need} bytes"),
                        );
                        skipped_from.get_or_insert(pos);
                        pos += 1;
                    } else {
                        break;
                    }
                }
                Err(e) => {
                    if let Pd0Error::Checksum { .. } = e {
                        self.summary.bad_checksum += 1;
                        self.summary.issue(offset, e.to_string());
                    }
                    // A damaged or false header: look again from the next byte,
                    // so an ensemble starting inside it is still found.
                    skipped_from.get_or_insert(pos);
                    pos += 1;
                }
            }
        }
        self.close_skip(&mut skipped_from, pos);
        self.buf.drain(..pos.min(self.buf.len()));
        self.buf_start += pos as u64;
        while self.chunks.len() > 1 && self.chunks.get(1).is_some_and(|(s, _)| *s <= self.buf_start)
        {
            self.chunks.pop_front();
        }
    }

    fn close_skip(&mut self, from: &mut Option<usize>, to: usize) {
        if let Some(f) = from.take() {
            self.summary.skipped_bytes += to.saturating_sub(f) as u64;
        }
    }

    fn count(&mut self, e: &Ensemble) {
        self.summary.count("ensemble");
        let present = [
            (ID_FIXED_LEADER, e.fixed_leader.is_some()),
            (ID_VARIABLE_LEADER, e.variable_leader.is_some()),
            (ID_VELOCITY, e.velocity.is_some()),
            (ID_CORRELATION, e.correlation.is_some()),
            (ID_ECHO_INTENSITY, e.echo_intensity.is_some()),
            (ID_PERCENT_GOOD, e.percent_good.is_some()),
            (ID_BOTTOM_TRACK, e.bottom_track.is_some()),
        ];
        for (id, yes) in present {
            if let (true, Some(key)) = (yes, block_key(id)) {
                self.summary.count(key);
            }
        }
        for b in &e.other_blocks {
            let key = format!("block_{:04X}", b.id);
            self.summary.count(&key);
        }
    }

    /// Counts so far (format `pd0`, keys `ensemble` and one per block kind).
    pub fn summary(&self) -> &DecodeSummary {
        &self.summary
    }
}

/// Decodes a whole buffer (a PD0 file) received at `rx`.
pub fn decode_pd0(bytes: &[u8], rx: RxTime) -> (Vec<Ensemble>, DecodeSummary) {
    let mut dec = Pd0Decoder::new();
    let mut out = Vec::new();
    dec.feed(bytes, rx, &mut out);
    dec.finish(&mut out);
    (out, dec.summary().clone())
}

/// What `seafuse decode --format pd0` prints.
pub fn decode_pd0_summary(bytes: &[u8]) -> DecodeSummary {
    let mut dec = Pd0Decoder::new();
    let mut out = Vec::new();
    for block in bytes.chunks(1 << 16) {
        dec.feed(block, RxTime::default(), &mut out);
        out.clear();
    }
    dec.finish(&mut out);
    dec.summary().clone()
}

/// Block ids of an ensemble in file order, for inspection tools.
pub fn block_ids(bytes: &[u8]) -> Option<Vec<u16>> {
    let (_, offsets) = check_header(bytes).ok()??;
    offsets.iter().map(|&o| u16_at(bytes, o)).collect()
}
