//! Typed NMEA 0183 sentences and their field-level parsing.
//!
//! Every field is optional: instruments leave fields empty when they have no
//! value (no fix, no heading yet), and older talkers omit trailing fields
//! that later NMEA versions added. Missing and empty both decode as `None`.

use super::num::{days_from_civil, parse_decimal, parse_hhmmss, parse_int, parse_uint, valid_date};
use serde::{Deserialize, Serialize};

/// UTC time of day, nanoseconds since midnight, as NMEA `hhmmss.ss` carries it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct TimeOfDay {
    pub nanos: u64,
}

impl TimeOfDay {
    pub fn from_hms_milli(h: u32, m: u32, s: u32, milli: u32) -> Self {
        let secs = u64::from(h) * 3600 + u64::from(m) * 60 + u64::from(s);
        Self { nanos: secs * 1_000_000_000 + u64::from(milli) * 1_000_000 }
    }
    pub fn seconds(&self) -> f64 {
        self.nanos as f64 * 1e-9
    }
}

/// A calendar date (UTC).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Date {
    pub year: u16,
    pub month: u8,
    pub day: u8,
}

impl Date {
    /// Nanoseconds since the Unix epoch of `time` on this date.
    pub fn utc_ns(&self, time: TimeOfDay) -> Option<i64> {
        let days =
            days_from_civil(i64::from(self.year), u32::from(self.month), u32::from(self.day));
        days.checked_mul(86_400_000_000_000)?.checked_add(i64::try_from(time.nanos).ok()?)
    }
}

/// The time a sentence carries itself, as opposed to when the host received it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SensorTime {
    /// Time of day only (GGA, GLL, PASHR): the date comes from a ZDA/RMC or the host.
    TimeOfDay(TimeOfDay),
    /// Full UTC instant (ZDA, RMC), nanoseconds since the Unix epoch.
    Utc(i64),
}

/// GGA: GNSS fix.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Gga {
    pub time: Option<TimeOfDay>,
    /// Degrees, north positive.
    pub lat: Option<f64>,
    /// Degrees, east positive.
    pub lon: Option<f64>,
    /// Fix quality: 0 invalid, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float, 6 dead reckoning …
    pub quality: Option<u8>,
    pub satellites: Option<u8>,
    pub hdop: Option<f64>,
    /// Antenna altitude above mean sea level, metres.
    pub altitude_m: Option<f64>,
    /// Geoid height above the WGS-84 ellipsoid, metres.
    pub geoid_separation_m: Option<f64>,
    pub dgps_age_s: Option<f64>,
    pub dgps_station: Option<u16>,
}

/// RMC: recommended minimum position, velocity and time.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Rmc {
    pub time: Option<TimeOfDay>,
    /// `A` valid, `V` warning.
    pub valid: Option<bool>,
    pub lat: Option<f64>,
    pub lon: Option<f64>,
    pub speed_knots: Option<f64>,
    /// Course over ground, degrees true.
    pub course_deg: Option<f64>,
    pub date: Option<Date>,
    /// Magnetic variation, degrees, east positive.
    pub magnetic_variation_deg: Option<f64>,
    /// NMEA 2.3 mode indicator (`A`, `D`, `E`, `N`, …).
    pub mode: Option<char>,
}

/// ZDA: UTC date and time.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Zda {
    pub time: Option<TimeOfDay>,
    pub day: Option<u8>,
    pub month: Option<u8>,
    pub year: Option<u16>,
    pub zone_hours: Option<i8>,
    pub zone_minutes: Option<u8>,
}

impl Zda {
    pub fn date(&self) -> Option<Date> {
        let (year, month, day) = (self.year?, self.month?, self.day?);
        valid_date(i64::from(year), u32::from(month), u32::from(day)).then_some(Date {
            year,
            month,
            day,
        })
    }
}

/// GLL: geographic position.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Gll {
    pub lat: Option<f64>,
    pub lon: Option<f64>,
    pub time: Option<TimeOfDay>,
    pub valid: Option<bool>,
    pub mode: Option<char>,
}

/// VTG: course and speed over ground.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Vtg {
    pub course_true_deg: Option<f64>,
    pub course_magnetic_deg: Option<f64>,
    pub speed_knots: Option<f64>,
    pub speed_kmh: Option<f64>,
    pub mode: Option<char>,
}

/// HDT: true heading.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Hdt {
    pub heading_deg: Option<f64>,
}

/// HDG: magnetic heading with deviation and variation.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Hdg {
    pub heading_magnetic_deg: Option<f64>,
    /// East positive.
    pub deviation_deg: Option<f64>,
    /// East positive.
    pub variation_deg: Option<f64>,
}

/// ROT: rate of turn.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Rot {
    /// Degrees per minute, negative to port.
    pub rate_deg_per_min: Option<f64>,
    pub valid: Option<bool>,
}

/// DPT: depth of water below the transducer.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Dpt {
    pub depth_m: Option<f64>,
    /// Transducer offset: positive = distance to the waterline, negative = to the keel.
    pub offset_m: Option<f64>,
    pub max_range_m: Option<f64>,
}

/// DBT: depth below transducer in three units.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Dbt {
    pub depth_ft: Option<f64>,
    pub depth_m: Option<f64>,
    pub depth_fathoms: Option<f64>,
}

/// MTW: water temperature.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Mtw {
    pub temperature_c: Option<f64>,
}

/// PASHR: heading, roll, pitch, heave (Ashtech/Applanix/Hemisphere attitude).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Pashr {
    pub time: Option<TimeOfDay>,
    pub heading_deg: Option<f64>,
    /// `T` when the heading is relative to true north.
    pub heading_true: Option<bool>,
    pub roll_deg: Option<f64>,
    pub pitch_deg: Option<f64>,
    pub heave_m: Option<f64>,
    pub roll_sd_deg: Option<f64>,
    pub pitch_sd_deg: Option<f64>,
    pub heading_sd_deg: Option<f64>,
    /// 0 no aiding, 1 GNSS, 2 GNSS + GAMS.
    pub aiding: Option<u8>,
    /// 0 IMU satisfactory, 1 IMU out.
    pub imu_status: Option<u8>,
}

/// PHTRO: iXblue pitch and roll. Signs are folded in: pitch positive bow
/// up (`M`), roll positive port up (`T`), as PSXN,23 reports them.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Phtro {
    pub pitch_deg: Option<f64>,
    pub roll_deg: Option<f64>,
}

/// Seapath PSXN proprietary sentences, by their numeric message id.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Psxn {
    /// `PSXN,20`: quality of position, height, heading, roll/pitch (0 normal, 1 reduced, 2 invalid).
    Quality {
        horizontal: Option<u8>,
        height: Option<u8>,
        heading: Option<u8>,
        roll_pitch: Option<u8>,
    },
    /// `PSXN,21`: an event code.
    Event { code: Option<u32> },
    /// `PSXN,22`: gyro calibration since start-up and short-term gyro offset, degrees.
    Gyro { calibration_deg: Option<f64>, offset_deg: Option<f64> },
    /// `PSXN,23`: roll (port up positive), pitch (bow up positive), heading (true), heave (metres, Seapath: down positive).
    Attitude {
        roll_deg: Option<f64>,
        pitch_deg: Option<f64>,
        heading_deg: Option<f64>,
        heave_m: Option<f64>,
    },
    /// `PSXN,24`: roll, pitch and yaw rates (deg/s) and vertical velocity (m/s).
    Rates {
        roll_rate_dps: Option<f64>,
        pitch_rate_dps: Option<f64>,
        yaw_rate_dps: Option<f64>,
        vertical_velocity_mps: Option<f64>,
    },
    /// Another PSXN message id; its fields as text, comma separated.
    Other { id: String, fields: String },
}

/// A sentence this crate does not type, kept whole.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RawSentence {
    /// Counting key: the sentence type with the talker stripped (`GSV`), proprietary whole (`PTNTA`).
    pub kind: String,
    /// `$` or `!` (AIS encapsulation).
    pub start: char,
    /// Everything between the start character and `*`, address included.
    pub body: String,
}

/// One decoded NMEA sentence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Sentence {
    Gga(Gga),
    Rmc(Rmc),
    Zda(Zda),
    Gll(Gll),
    Vtg(Vtg),
    Hdt(Hdt),
    Hdg(Hdg),
    Rot(Rot),
    Dpt(Dpt),
    Dbt(Dbt),
    Mtw(Mtw),
    Pashr(Pashr),
    Phtro(Phtro),
    Psxn(Psxn),
    Raw(RawSentence),
}

/// Sentence types decoded into typed values, in counting order.
pub const TYPED_KINDS: [&str; 14] = [
    "GGA", "RMC", "ZDA", "GLL", "VTG", "HDT", "HDG", "ROT", "DPT", "DBT", "MTW", "PASHR", "PHTRO",
    "PSXN",
];

impl Sentence {
    /// The counting key: `GGA`, `PSXN`, or the raw sentence's kind.
    pub fn kind(&self) -> &str {
        match self {
            Sentence::Raw(raw) => &raw.kind,
            other => TYPED_KINDS.get(other.typed_index().unwrap_or(0)).copied().unwrap_or(""),
        }
    }

    /// Index into [`TYPED_KINDS`], `None` for raw sentences.
    pub(crate) fn typed_index(&self) -> Option<usize> {
        Some(match self {
            Sentence::Gga(_) => 0,
            Sentence::Rmc(_) => 1,
            Sentence::Zda(_) => 2,
            Sentence::Gll(_) => 3,
            Sentence::Vtg(_) => 4,
            Sentence::Hdt(_) => 5,
            Sentence::Hdg(_) => 6,
            Sentence::Rot(_) => 7,
            Sentence::Dpt(_) => 8,
            Sentence::Dbt(_) => 9,
            Sentence::Mtw(_) => 10,
            Sentence::Pashr(_) => 11,
            Sentence::Phtro(_) => 12,
            Sentence::Psxn(_) => 13,
            Sentence::Raw(_) => return None,
        })
    }

    /// The sentence's own time: full UTC for RMC (with date) and ZDA,
    /// time of day for GGA, GLL, PASHR and RMC without date.
    pub fn sensor_time(&self) -> Option<SensorTime> {
        match self {
            Sentence::Gga(s) => s.time.map(SensorTime::TimeOfDay),
            Sentence::Gll(s) => s.time.map(SensorTime::TimeOfDay),
            Sentence::Pashr(s) => s.time.map(SensorTime::TimeOfDay),
            Sentence::Rmc(s) => {
                let time = s.time?;
                match s.date.and_then(|d| d.utc_ns(time)) {
                    Some(ns) => Some(SensorTime::Utc(ns)),
                    None => Some(SensorTime::TimeOfDay(time)),
                }
            }
            Sentence::Zda(s) => {
                let time = s.time?;
                match s.date().and_then(|d| d.utc_ns(time)) {
                    Some(ns) => Some(SensorTime::Utc(ns)),
                    None => Some(SensorTime::TimeOfDay(time)),
                }
            }
            _ => None,
        }
    }
}

/// A field that is present but cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{kind} field {index} ({name}): {value:?} is not valid")]
pub struct FieldError {
    pub kind: &'static str,
    /// 1-based, counting the address as field 0, as NMEA documents number them.
    pub index: usize,
    pub name: &'static str,
    pub value: String,
}

/// Most fields any typed sentence needs; later fields of long sentences are ignored.
pub(crate) const MAX_FIELDS: usize = 24;

/// The comma-separated fields after the address.
pub(crate) struct Fields<'a> {
    kind: &'static str,
    items: [&'a [u8]; MAX_FIELDS],
    len: usize,
}

impl<'a> Fields<'a> {
    /// `data` is the text after the address field's comma.
    pub(crate) fn split(kind: &'static str, data: &'a [u8]) -> Self {
        let mut items: [&'a [u8]; MAX_FIELDS] = [&[]; MAX_FIELDS];
        let mut len = 0;
        for (slot, field) in items.iter_mut().zip(data.split(|&b| b == b',')) {
            *slot = field;
            len += 1;
        }
        Self { kind, items, len }
    }

    fn raw(&self, i: usize) -> &'a [u8] {
        if i < self.len { self.items.get(i).copied().unwrap_or(&[]) } else { &[] }
    }

    fn err(&self, i: usize, name: &'static str) -> FieldError {
        FieldError {
            kind: self.kind,
            index: i + 1,
            name,
            value: String::from_utf8_lossy(self.raw(i)).into_owned(),
        }
    }

    fn opt<T>(
        &self,
        i: usize,
        name: &'static str,
        parse: impl Fn(&[u8]) -> Option<T>,
    ) -> Result<Option<T>, FieldError> {
        let f = self.raw(i);
        if f.is_empty() {
            return Ok(None);
        }
        parse(f).map(Some).ok_or_else(|| self.err(i, name))
    }

    pub(crate) fn f64(&self, i: usize, name: &'static str) -> Result<Option<f64>, FieldError> {
        self.opt(i, name, parse_decimal)
    }

    fn uint<T: TryFrom<u64>>(&self, i: usize, name: &'static str) -> Result<Option<T>, FieldError> {
        self.opt(i, name, |f| parse_uint(f).and_then(|v| T::try_from(v).ok()))
    }

    fn int<T: TryFrom<i64>>(&self, i: usize, name: &'static str) -> Result<Option<T>, FieldError> {
        self.opt(i, name, |f| parse_int(f).and_then(|v| T::try_from(v).ok()))
    }

    fn time(&self, i: usize) -> Result<Option<TimeOfDay>, FieldError> {
        self.opt(i, "UTC time", |f| parse_hhmmss(f).map(|nanos| TimeOfDay { nanos }))
    }

    fn char(&self, i: usize, name: &'static str) -> Result<Option<char>, FieldError> {
        self.opt(i, name, |f| match f {
            [c] if c.is_ascii_alphanumeric() => Some(char::from(*c)),
            _ => None,
        })
    }

    /// A status letter: `yes` → true, `no` → false.
    fn flag(
        &self,
        i: usize,
        name: &'static str,
        yes: u8,
        no: u8,
    ) -> Result<Option<bool>, FieldError> {
        self.opt(i, name, |f| match f {
            [c] if *c == yes => Some(true),
            [c] if *c == no => Some(false),
            _ => None,
        })
    }

    /// `ddmm.mmm` + `N`/`S` (or `dddmm.mmm` + `E`/`W`).
    fn latlon(
        &self,
        i: usize,
        name: &'static str,
        pos: u8,
        neg: u8,
        max_deg: f64,
    ) -> Result<Option<f64>, FieldError> {
        let value = self.raw(i);
        let hemi = self.raw(i + 1);
        if value.is_empty() {
            return Ok(None);
        }
        let sign = match hemi {
            [c] if *c == pos => 1.0,
            [c] if *c == neg => -1.0,
            _ => return Err(self.err(i + 1, "hemisphere")),
        };
        // Degrees are every digit before the last two of the integer part.
        let point = value.iter().position(|&b| b == b'.').unwrap_or(value.len());
        let split = point.checked_sub(2).ok_or_else(|| self.err(i, name))?;
        let (deg_text, min_text) =
            value.split_at_checked(split).ok_or_else(|| self.err(i, name))?;
        let deg = if deg_text.is_empty() { Some(0) } else { parse_uint(deg_text) };
        let min = parse_decimal(min_text);
        match (deg, min) {
            (Some(d), Some(m)) if (0.0..60.0).contains(&m) && (d as f64) <= max_deg => {
                let v = d as f64 + m / 60.0;
                if v <= max_deg { Ok(Some(sign * v)) } else { Err(self.err(i, name)) }
            }
            _ => Err(self.err(i, name)),
        }
    }

    /// A value followed by a direction letter giving its sign.
    fn signed_by(
        &self,
        i: usize,
        name: &'static str,
        pos: u8,
        neg: u8,
    ) -> Result<Option<f64>, FieldError> {
        let Some(v) = self.f64(i, name)? else { return Ok(None) };
        match self.raw(i + 1) {
            [c] if *c == pos => Ok(Some(v)),
            [c] if *c == neg => Ok(Some(-v)),
            _ => Err(self.err(i + 1, "direction")),
        }
    }

    fn date_ddmmyy(&self, i: usize) -> Result<Option<Date>, FieldError> {
        self.opt(i, "date", |f| {
            if f.len() != 6 {
                return None;
            }
            let n = parse_uint(f)?;
            let (dd, mm, yy) = ((n / 10_000) as u8, (n / 100 % 100) as u8, (n % 100) as u16);
            // Two-digit years: the NMEA convention pivots at 1980 (GPS epoch).
            let year = if yy < 80 { 2000 + yy } else { 1900 + yy };
            valid_date(i64::from(year), u32::from(mm), u32::from(dd)).then_some(Date {
                year,
                month: mm,
                day: dd,
            })
        })
    }
}

/// Decodes the fields of a sentence of type `kind` (after the address).
/// `Ok(None)` means the type is not one this crate types.
pub(crate) fn parse_typed(kind: &[u8], data: &[u8]) -> Result<Option<Sentence>, FieldError> {
    Ok(Some(match kind {
        b"GGA" => {
            let f = Fields::split("GGA", data);
            Sentence::Gga(Gga {
                time: f.time(0)?,
                lat: f.latlon(1, "latitude", b'N', b'S', 90.0)?,
                lon: f.latlon(3, "longitude", b'E', b'W', 180.0)?,
                quality: f.uint(5, "fix quality")?,
                satellites: f.uint(6, "satellites")?,
                hdop: f.f64(7, "HDOP")?,
                altitude_m: f.f64(8, "altitude")?,
                geoid_separation_m: f.f64(10, "geoid separation")?,
                dgps_age_s: f.f64(12, "DGPS age")?,
                dgps_station: f.uint(13, "DGPS station")?,
            })
        }
        b"RMC" => {
            let f = Fields::split("RMC", data);
            Sentence::Rmc(Rmc {
                time: f.time(0)?,
                valid: f.flag(1, "status", b'A', b'V')?,
                lat: f.latlon(2, "latitude", b'N', b'S', 90.0)?,
                lon: f.latlon(4, "longitude", b'E', b'W', 180.0)?,
                speed_knots: f.f64(6, "speed")?,
                course_deg: f.f64(7, "course")?,
                date: f.date_ddmmyy(8)?,
                magnetic_variation_deg: f.signed_by(9, "magnetic variation", b'E', b'W')?,
                mode: f.char(11, "mode")?,
            })
        }
        b"ZDA" => {
            let f = Fields::split("ZDA", data);
            Sentence::Zda(Zda {
                time: f.time(0)?,
                day: f.uint(1, "day")?,
                month: f.uint(2, "month")?,
                year: f.uint(3, "year")?,
                zone_hours: f.int(4, "zone hours")?,
                zone_minutes: f.uint(5, "zone minutes")?,
            })
        }
        b"GLL" => {
            let f = Fields::split("GLL", data);
            Sentence::Gll(Gll {
                lat: f.latlon(0, "latitude", b'N', b'S', 90.0)?,
                lon: f.latlon(2, "longitude", b'E', b'W', 180.0)?,
                time: f.time(4)?,
                valid: f.flag(5, "status", b'A', b'V')?,
                mode: f.char(6, "mode")?,
            })
        }
        b"VTG" => {
            let f = Fields::split("VTG", data);
            Sentence::Vtg(Vtg {
                course_true_deg: f.f64(0, "course true")?,
                course_magnetic_deg: f.f64(2, "course magnetic")?,
                speed_knots: f.f64(4, "speed knots")?,
                speed_kmh: f.f64(6, "speed km/h")?,
                mode: f.char(8, "mode")?,
            })
        }
        b"HDT" => Sentence::Hdt(Hdt { heading_deg: Fields::split("HDT", data).f64(0, "heading")? }),
        b"HDG" => {
            let f = Fields::split("HDG", data);
            Sentence::Hdg(Hdg {
                heading_magnetic_deg: f.f64(0, "heading")?,
                deviation_deg: f.signed_by(1, "deviation", b'E', b'W')?,
                variation_deg: f.signed_by(3, "variation", b'E', b'W')?,
            })
        }
        b"ROT" => {
            let f = Fields::split("ROT", data);
            Sentence::Rot(Rot {
                rate_deg_per_min: f.f64(0, "rate of turn")?,
                valid: f.flag(1, "status", b'A', b'V')?,
            })
        }
        b"DPT" => {
            let f = Fields::split("DPT", data);
            Sentence::Dpt(Dpt {
                depth_m: f.f64(0, "depth")?,
                offset_m: f.f64(1, "offset")?,
                max_range_m: f.f64(2, "max range")?,
            })
        }
        b"DBT" => {
            let f = Fields::split("DBT", data);
            Sentence::Dbt(Dbt {
                depth_ft: f.f64(0, "depth feet")?,
                depth_m: f.f64(2, "depth metres")?,
                depth_fathoms: f.f64(4, "depth fathoms")?,
            })
        }
        b"MTW" => {
            Sentence::Mtw(Mtw { temperature_c: Fields::split("MTW", data).f64(0, "temperature")? })
        }
        b"PASHR" => {
            let f = Fields::split("PASHR", data);
            Sentence::Pashr(Pashr {
                time: f.time(0)?,
                heading_deg: f.f64(1, "heading")?,
                heading_true: f.flag(2, "true flag", b'T', b'M')?,
                roll_deg: f.f64(3, "roll")?,
                pitch_deg: f.f64(4, "pitch")?,
                heave_m: f.f64(5, "heave")?,
                roll_sd_deg: f.f64(6, "roll accuracy")?,
                pitch_sd_deg: f.f64(7, "pitch accuracy")?,
                heading_sd_deg: f.f64(8, "heading accuracy")?,
                aiding: f.uint(9, "aiding status")?,
                imu_status: f.uint(10, "IMU status")?,
            })
        }
        b"PHTRO" => {
            let f = Fields::split("PHTRO", data);
            Sentence::Phtro(Phtro {
                pitch_deg: f.signed_by(0, "pitch", b'M', b'P')?,
                roll_deg: f.signed_by(2, "roll", b'T', b'B')?,
            })
        }
        b"PSXN" => {
            let f = Fields::split("PSXN", data);
            let id = f.raw(0);
            Sentence::Psxn(match id {
                b"20" => Psxn::Quality {
                    horizontal: f.uint(1, "horizontal quality")?,
                    height: f.uint(2, "height quality")?,
                    heading: f.uint(3, "heading quality")?,
                    roll_pitch: f.uint(4, "roll/pitch quality")?,
                },
                b"21" => Psxn::Event { code: f.uint(1, "event")? },
                b"22" => Psxn::Gyro {
                    calibration_deg: f.f64(1, "gyro calibration")?,
                    offset_deg: f.f64(2, "gyro offset")?,
                },
                b"23" => Psxn::Attitude {
                    roll_deg: f.f64(1, "roll")?,
                    pitch_deg: f.f64(2, "pitch")?,
                    heading_deg: f.f64(3, "heading")?,
                    heave_m: f.f64(4, "heave")?,
                },
                b"24" => Psxn::Rates {
                    roll_rate_dps: f.f64(1, "roll rate")?,
                    pitch_rate_dps: f.f64(2, "pitch rate")?,
                    yaw_rate_dps: f.f64(3, "yaw rate")?,
                    vertical_velocity_mps: f.f64(4, "vertical velocity")?,
                },
                _ => {
                    let (id, rest) = match data.iter().position(|&b| b == b',') {
                        Some(p) => (data.get(..p).unwrap_or(&[]), data.get(p + 1..).unwrap_or(&[])),
                        None => (data, &[][..]),
                    };
                    Psxn::Other {
                        id: String::from_utf8_lossy(id).into_owned(),
                        fields: String::from_utf8_lossy(rest).into_owned(),
                    }
                }
            })
        }
        _ => return Ok(None),
    }))
}
