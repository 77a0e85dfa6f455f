//! Teledyne RDI PD6 ASCII output (DVL).
//!
//! One line per data group, each starting with `:` and a two-letter id:
//! `:SA` system attitude (pitch, roll, heading, degrees), `:TS` timing and
//! scaling (time stamp, salinity, temperature, transducer depth, sound
//! speed, BIT result), velocity groups `:WI`/`:BI` (instrument x, y, z,
//! error), `:WS`/`:BS` (ship transverse, longitudinal, normal), `:WE`/`:BE`
//! (earth east, north, up) in mm/s with an `A`/`V` status, and `:WD`/`:BD`
//! (distance made good east, north, up, range to bottom for `:BD`, and time
//! since the last good velocity). `W…` is water-mass referenced, `B…`
//! bottom-track referenced. -32768 marks a bad velocity. PD6 has no
//! checksum, so malformed lines are rejected field by field.

use crate::nmea::num::{days_from_civil, parse_decimal, parse_int, valid_date};
use crate::rx::RxTime;
use crate::summary::DecodeSummary;
use serde::{Deserialize, Serialize};
use std::fmt::Write;

/// Velocity value the DVL writes when it has none, mm/s.
pub const BAD_VELOCITY: i32 = -32768;
/// Longest PD6 line accepted; real lines are under 80 bytes.
pub const MAX_LINE_LEN: usize = 128;

/// Velocity reference of a `W…`/`B…` group.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Reference {
    /// Relative to a water layer.
    Water,
    /// Relative to the seabed (bottom track).
    Bottom,
}

/// One PD6 data group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Pd6 {
    /// `:SA`: pitch, roll, heading, degrees.
    Attitude { pitch_deg: f64, roll_deg: f64, heading_deg: f64 },
    /// `:TS`: the DVL's clock and its scaling inputs.
    Timing {
        /// Year (2 digits), month, day, hour, minute, second, hundredths.
        stamp: [u8; 7],
        salinity_ppt: f64,
        temperature_c: f64,
        transducer_depth_m: f64,
        sound_speed_m_s: f64,
        bit_result: u32,
    },
    /// `:WI`/`:BI`: instrument-frame velocity, mm/s.
    Instrument { reference: Reference, x: i32, y: i32, z: i32, error: i32, valid: bool },
    /// `:WS`/`:BS`: ship-frame velocity, mm/s.
    Ship { reference: Reference, transverse: i32, longitudinal: i32, normal: i32, valid: bool },
    /// `:WE`/`:BE`: earth-frame velocity, mm/s.
    Earth { reference: Reference, east: i32, north: i32, up: i32, valid: bool },
    /// `:WD`/`:BD`: distance made good (m), range to bottom (m; `:BD` only
    /// meaningful), seconds since the last good velocity.
    Distance {
        reference: Reference,
        east_m: f64,
        north_m: f64,
        up_m: f64,
        range_to_bottom_m: f64,
        time_since_good_s: f64,
    },
}

impl Pd6 {
    /// Summary key: the group id (`SA`, `TS`, `BI`, `BS`, `BE`, `BD`, `WI`, …).
    pub fn kind(&self) -> &'static str {
        let bottom = |r: &Reference| *r == Reference::Bottom;
        match self {
            Pd6::Attitude { .. } => "SA",
            Pd6::Timing { .. } => "TS",
            Pd6::Instrument { reference, .. } => {
                if bottom(reference) {
                    "BI"
                } else {
                    "WI"
                }
            }
            Pd6::Ship { reference, .. } => {
                if bottom(reference) {
                    "BS"
                } else {
                    "WS"
                }
            }
            Pd6::Earth { reference, .. } => {
                if bottom(reference) {
                    "BE"
                } else {
                    "WE"
                }
            }
            Pd6::Distance { reference, .. } => {
                if bottom(reference) {
                    "BD"
                } else {
                    "WD"
                }
            }
        }
    }

    /// `:TS` time as ns since the Unix epoch (two-digit year pivots at 1980).
    pub fn sensor_time_ns(&self) -> Option<i64> {
        let Pd6::Timing { stamp: [yy, mo, d, h, mi, s, hs], .. } = *self else { return None };
        let year = if yy < 80 { 2000 } else { 1900 } + i64::from(yy);
        if !valid_date(year, u32::from(mo), u32::from(d)) || h > 23 || mi > 59 || s > 60 || hs > 99
        {
            return None;
        }
        let secs = days_from_civil(year, u32::from(mo), u32::from(d)) * 86_400
            + i64::from(u32::from(h) * 3600 + u32::from(mi) * 60 + u32::from(s));
        Some(secs * 1_000_000_000 + i64::from(hs) * 10_000_000)
    }
}

/// A PD6 line with where and when it arrived.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pd6Record {
    pub rx: RxTime,
    pub offset: u64,
    pub group: Pd6,
}

/// Why a PD6 line was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Pd6Error {
    #[error("line does not start with `:` and a group id")]
    NoStart,
    #[error("unknown PD6 group {0:?}")]
    UnknownGroup(String),
    #[error(":{group} needs {need} fields, has {have}")]
    FieldCount { group: String, need: usize, have: usize },
    #[error(":{group} field {index}: {value:?} is not valid")]
    Field { group: String, index: usize, value: String },
}

/// Decodes one PD6 line (trailing CR/LF allowed).
pub fn parse_line(line: &[u8]) -> Result<Pd6, Pd6Error> {
    let line = trim(line);
    let Some(rest) = line.strip_prefix(b":") else { return Err(Pd6Error::NoStart) };
    let mut fields = rest.split(|&b| b == b',');
    let id = fields.next().unwrap_or(&[]);
    let group = String::from_utf8_lossy(id).into_owned();
    let f: Vec<&[u8]> = fields.map(trim).collect();
    let need = |n: usize| {
        if f.len() < n {
            Err(Pd6Error::FieldCount { group: group.clone(), need: n, have: f.len() })
        } else {
            Ok(())
        }
    };
    let bad = |i: usize| Pd6Error::Field {
        group: group.clone(),
        index: i + 1,
        value: String::from_utf8_lossy(f.get(i).copied().unwrap_or(&[])).into_owned(),
    };
    let num = |i: usize| f.get(i).and_then(|t| parse_decimal(t)).ok_or_else(|| bad(i));
    let int = |i: usize| {
        f.get(i)
            .and_then(|t| parse_int(t))
            .and_then(|v| i32::try_from(v).ok())
            .ok_or_else(|| bad(i))
    };
    let status = |i: usize| match f.get(i).copied() {
        Some(b"A") => Ok(true),
        Some(b"V") => Ok(false),
        _ => Err(bad(i)),
    };
    let reference = match id.first() {
        Some(b'B') => Reference::Bottom,
        _ => Reference::Water,
    };
    Ok(match id {
        b"SA" => {
            need(3)?;
            Pd6::Attitude { pitch_deg: num(0)?, roll_deg: num(1)?, heading_deg: num(2)? }
        }
        b"TS" => {
            need(6)?;
            let t = f.first().copied().unwrap_or(&[]);
            if t.len() != 14 || !t.iter().all(u8::is_ascii_digit) {
                return Err(bad(0));
            }
            let mut stamp = [0u8; 7];
            for (i, s) in stamp.iter_mut().enumerate() {
                let hi = t.get(2 * i).copied().unwrap_or(b'0') - b'0';
                let lo = t.get(2 * i + 1).copied().unwrap_or(b'0') - b'0';
                *s = hi * 10 + lo;
            }
            let bit = f
                .get(5)
                .and_then(|t| parse_int(t))
                .and_then(|v| u32::try_from(v).ok())
                .ok_or_else(|| bad(5))?;
            Pd6::Timing {
                stamp,
                salinity_ppt: num(1)?,
                temperature_c: num(2)?,
                transducer_depth_m: num(3)?,
                sound_speed_m_s: num(4)?,
                bit_result: bit,
            }
        }
        b"WI" | b"BI" => {
            need(5)?;
            Pd6::Instrument {
                reference,
                x: int(0)?,
                y: int(1)?,
                z: int(2)?,
                error: int(3)?,
                valid: status(4)?,
            }
        }
        b"WS" | b"BS" => {
            need(4)?;
            Pd6::Ship {
                reference,
                transverse: int(0)?,
                longitudinal: int(1)?,
                normal: int(2)?,
                valid: status(3)?,
            }
        }
        b"WE" | b"BE" => {
            need(4)?;
            Pd6::Earth { reference, east: int(0)?, north: int(1)?, up: int(2)?, valid: status(3)? }
        }
        b"WD" | b"BD" => {
            need(5)?;
            Pd6::Distance {
                reference,
                east_m: num(0)?,
                north_m: num(1)?,
                up_m: num(2)?,
                range_to_bottom_m: num(3)?,
                time_since_good_s: num(4)?,
            }
        }
        _ => return Err(Pd6Error::UnknownGroup(group)),
    })
}

fn trim(mut s: &[u8]) -> &[u8] {
    while let Some((f, r)) = s.split_first() {
        if f.is_ascii_whitespace() { s = r } else { break }
    }
    while let Some((l, r)) = s.split_last() {
        if l.is_ascii_whitespace() { s = r } else { break }
    }
    s
}

/// Encodes one group as the DVL writes it, with CR LF.
pub fn encode(group: &Pd6) -> String {
    let mut s = String::with_capacity(80);
    let st = |v: bool| if v { 'A' } else { 'V' };
    let _ = match group {
        Pd6::Attitude { pitch_deg, roll_deg, heading_deg } => {
            write!(s, ":SA,{pitch_deg:+06.2},{roll_deg:+06.2},{heading_deg:06.2}")
        }
        Pd6::Timing {
            stamp,
            salinity_ppt,
            temperature_c,
            transducer_depth_m,
            sound_speed_m_s,
            bit_result,
        } => {
            s.push_str(":TS,");
            for v in stamp {
                let _ = write!(s, "{v:02}");
            }
            write!(
                s,
                ",{salinity_ppt:04.1},{temperature_c:+05.1},{transducer_depth_m:06.1},{sound_speed_m_s:06.1},{bit_result:03}"
            )
        }
        Pd6::Instrument { x, y, z, error, valid, .. } => {
            write!(s, ":{},{x:+06},{y:+06},{z:+06},{error:+06},{}", group.kind(), st(*valid))
        }
        Pd6::Ship { transverse, longitudinal, normal, valid, .. } => {
            write!(
                s,
                ":{},{transverse:+06},{longitudinal:+06},{normal:+06},{}",
                group.kind(),
                st(*valid)
            )
        }
        Pd6::Earth { east, north, up, valid, .. } => {
            write!(s, ":{},{east:+06},{north:+06},{up:+06},{}", group.kind(), st(*valid))
        }
        Pd6::Distance { east_m, north_m, up_m, range_to_bottom_m, time_since_good_s, .. } => {
            write!(
                s,
                ":{},{east_m:+012.2},{north_m:+012.2},{up_m:+012.2},{range_to_bottom_m:07.2},{time_since_good_s:06.2}",
                group.kind()
            )
        }
    };
    s.push_str("\r\n");
    s
}

/// Streaming PD6 decoder: lines split at CR/LF across arbitrary chunks.
#[derive(Debug)]
pub struct Pd6Decoder {
    pending: Vec<u8>,
    pending_start: u64,
    pending_rx: RxTime,
    fed: u64,
    summary: DecodeSummary,
}

impl Default for Pd6Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Pd6Decoder {
    pub fn new() -> Self {
        Self {
            pending: Vec::new(),
            pending_start: 0,
            pending_rx: RxTime::default(),
            fed: 0,
            summary: DecodeSummary::new("pd6"),
        }
    }

    pub fn feed(&mut self, chunk: &[u8], rx: RxTime, out: &mut Vec<Pd6Record>) {
        let chunk_start = self.fed;
        self.fed += chunk.len() as u64;
        self.summary.bytes = self.fed;
        let mut at = 0usize;
        for end in memchr::memchr2_iter(b'\n', b'\r', chunk) {
            let piece = chunk.get(at..end).unwrap_or(&[]);
            if self.pending.is_empty() {
                self.line(piece, chunk_start + at as u64, rx, out);
            } else {
                let mut line = std::mem::take(&mut self.pending);
                line.extend_from_slice(piece);
                let rx0 = self.pending_rx;
                self.line(&line, self.pending_start, rx0, out);
                line.clear();
                self.pending = line;
            }
            at = end + 1;
        }
        let tail = chunk.get(at..).unwrap_or(&[]);
        if !tail.is_empty() {
            if self.pending.is_empty() {
                self.pending_start = chunk_start + at as u64;
                self.pending_rx = rx;
            }
            self.pending.extend_from_slice(tail);
            if self.pending.len() > MAX_LINE_LEN {
                // No PD6 line is this long: drop what we have, resync at the next ':'.
                let keep = memchr::memrchr(b':', &self.pending)
                    .filter(|&p| p > 0)
                    .unwrap_or(self.pending.len());
                self.summary.skipped_bytes += keep as u64;
                self.summary.issue(self.pending_start, format!("{keep} bytes without a line end"));
                self.pending.drain(..keep);
                self.pending_start += keep as u64;
            }
        }
    }

    pub fn finish(&mut self, out: &mut Vec<Pd6Record>) {
        let line = std::mem::take(&mut self.pending);
        self.line(&line, self.pending_start, self.pending_rx, out);
    }

    fn line(&mut self, line: &[u8], offset: u64, rx: RxTime, out: &mut Vec<Pd6Record>) {
        let t = trim(line);
        if t.is_empty() {
            return;
        }
        // Garbage before the group start is skipped, the group still read.
        let start = memchr::memchr(b':', t).unwrap_or(t.len());
        let (junk, group_text) = t.split_at_checked(start).unwrap_or((t, &[]));
        let lead = line.iter().take_while(|b| b.is_ascii_whitespace()).count();
        let group_off = offset + (lead + start) as u64;
        if !junk.is_empty() {
            self.summary.skipped_bytes += junk.len() as u64;
            self.summary.issue(offset, format!("{} bytes before a PD6 group", junk.len()));
        }
        if group_text.is_empty() {
            return;
        }
        match parse_line(group_text) {
            Ok(group) => {
                self.summary.count(group.kind());
                out.push(Pd6Record { rx, offset: group_off, group });
            }
            Err(e) => {
                self.summary.skipped_bytes += group_text.len() as u64;
                self.summary.issue(group_off, e.to_string());
            }
        }
    }

    pub fn summary(&self) -> &DecodeSummary {
        &self.summary
    }
}

/// Decodes a whole buffer received at `rx`.
pub fn decode_pd6(bytes: &[u8], rx: RxTime) -> (Vec<Pd6Record>, DecodeSummary) {
    let mut dec = Pd6Decoder::new();
    let mut out = Vec::new();
    dec.feed(bytes, rx, &mut out);
    dec.finish(&mut out);
    (out, dec.summary().clone())
}

/// What `seafuse decode --format pd6` prints (see [`Pd6Summariser`]).
pub fn decode_pd6_summary(bytes: &[u8]) -> DecodeSummary {
    let mut s = Pd6Summariser::new();
    crate::summary::Summarise::push(&mut s, bytes);
    crate::summary::Summarise::finish(s)
}

/// What `seafuse decode --format pd6` prints, tallied chunk by chunk.
#[derive(Debug, Default)]
pub struct Pd6Summariser {
    decoder: Pd6Decoder,
    out: Vec<Pd6Record>,
}

impl Pd6Summariser {
    pub fn new() -> Self {
        Self { decoder: Pd6Decoder::new(), out: Vec::new() }
    }
}

impl crate::summary::Summarise for Pd6Summariser {
    fn push(&mut self, chunk: &[u8]) {
        self.decoder.feed(chunk, RxTime::default(), &mut self.out);
        self.out.clear();
    }

    fn finish(mut self) -> DecodeSummary {
        self.decoder.finish(&mut self.out);
        self.decoder.summary
    }
}
