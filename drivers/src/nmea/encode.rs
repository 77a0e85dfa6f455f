//! NMEA sentence encoder, used by the simulator to write INS/GNSS streams.
//!
//! Fixed resolutions, chosen finer than any real instrument so the encoder
//! never becomes the error source: latitude/longitude 1e-7 arc-minute
//! (~0.2 mm), angles 0.001°, lengths 1 mm, speeds 0.001 kn, time of day to
//! the 10 ms / 1 ms / 1 µs it needs. `None` and non-finite values are
//! written as empty fields.

use super::checksum;
use super::sentence::{Date, Psxn, Sentence, TimeOfDay};
use std::fmt::Write;

/// One sentence as it goes on the wire: `$ttXXX,…*hh\r\n`. `talker` is
/// ignored for proprietary sentences (PASHR, PHTRO, PSXN) and raw ones.
pub fn encode(talker: [u8; 2], sentence: &Sentence) -> String {
    let mut s = String::with_capacity(96);
    encode_into(&mut s, talker, sentence);
    s
}

/// Appends one encoded sentence to `out`.
pub fn encode_into(out: &mut String, talker: [u8; 2], sentence: &Sentence) {
    let start = out.len();
    let lead = match sentence {
        Sentence::Raw(raw) => raw.start,
        _ => '$',
    };
    out.push(lead);
    let body_start = out.len();
    body(out, talker, sentence);
    let sum = checksum(out.get(body_start..).unwrap_or("").as_bytes());
    let _ = write!(out, "*{sum:02X}\r\n");
    debug_assert!(out.len() > start);
}

struct W<'a>(&'a mut String);

impl W<'_> {
    fn sep(&mut self) -> &mut Self {
        self.0.push(',');
        self
    }
    fn text(&mut self, t: &str) -> &mut Self {
        self.0.push_str(t);
        self
    }
    fn f(&mut self, v: Option<f64>, decimals: usize) -> &mut Self {
        self.sep();
        if let Some(v) = v.filter(|v| v.is_finite()) {
            let _ = write!(self.0, "{v:.decimals$}");
        }
        self
    }
    fn u<T: std::fmt::Display>(&mut self, v: Option<T>) -> &mut Self {
        self.sep();
        if let Some(v) = v {
            let _ = write!(self.0, "{v}");
        }
        self
    }
    fn u2(&mut self, v: Option<u64>) -> &mut Self {
        self.sep();
        if let Some(v) = v {
            let _ = write!(self.0, "{v:02}");
        }
        self
    }
    fn c(&mut self, v: Option<char>) -> &mut Self {
        self.sep();
        if let Some(c) = v {
            self.0.push(c);
        }
        self
    }
    fn flag(&mut self, v: Option<bool>, yes: char, no: char) -> &mut Self {
        self.c(v.map(|b| if b { yes } else { no }))
    }
    fn time(&mut self, t: Option<TimeOfDay>) -> &mut Self {
        self.sep();
        if let Some(t) = t {
            let secs = t.nanos / 1_000_000_000;
            let frac = t.nanos % 1_000_000_000;
            let (h, m, s) = (secs / 3600, secs / 60 % 60, secs % 60);
            let _ = write!(self.0, "{h:02}{m:02}{s:02}");
            let _ = if frac % 10_000_000 == 0 {
                write!(self.0, ".{:02}", frac / 10_000_000)
            } else if frac % 1_000_000 == 0 {
                write!(self.0, ".{:03}", frac / 1_000_000)
            } else {
                write!(self.0, ".{:06}", frac / 1_000)
            };
        }
        self
    }
    /// `ddmm.mmmmmmm,N` / `dddmm.mmmmmmm,E`.
    fn latlon(&mut self, v: Option<f64>, deg_digits: usize, pos: char, neg: char) -> &mut Self {
        self.sep();
        match v.filter(|v| v.is_finite()) {
            Some(v) => {
                const UNITS_PER_DEG: u64 = 60 * 10_000_000;
                let total = (v.abs() * UNITS_PER_DEG as f64).round() as u64;
                let (deg, rem) = (total / UNITS_PER_DEG, total % UNITS_PER_DEG);
                let (min, frac) = (rem / 10_000_000, rem % 10_000_000);
                let _ = write!(self.0, "{deg:0deg_digits$}{min:02}.{frac:07}");
                self.sep();
                self.0.push(if v < 0.0 { neg } else { pos });
            }
            None => {
                self.sep();
            }
        }
        self
    }
    /// Magnitude and a direction letter for its sign.
    fn signed(&mut self, v: Option<f64>, decimals: usize, pos: char, neg: char) -> &mut Self {
        match v.filter(|v| v.is_finite()) {
            Some(v) => {
                self.f(Some(v.abs()), decimals);
                self.sep();
                self.0.push(if v < 0.0 { neg } else { pos });
            }
            None => {
                self.sep().sep();
            }
        }
        self
    }
    fn date(&mut self, d: Option<Date>) -> &mut Self {
        self.sep();
        if let Some(d) = d {
            let _ = write!(self.0, "{:02}{:02}{:02}", d.day, d.month, d.year % 100);
        }
        self
    }
}

const ANGLE: usize = 3;
const LENGTH: usize = 3;
const SPEED: usize = 3;

fn body(out: &mut String, talker: [u8; 2], sentence: &Sentence) {
    let talker_str = std::str::from_utf8(&talker).unwrap_or("GP");
    let mut w = W(out);
    let t = |w: &mut W, kind: &str| {
        w.text(talker_str).text(kind);
    };
    match sentence {
        Sentence::Gga(s) => {
            t(&mut w, "GGA");
            w.time(s.time)
                .latlon(s.lat, 2, 'N', 'S')
                .latlon(s.lon, 3, 'E', 'W')
                .u(s.quality)
                .u2(s.satellites.map(u64::from))
                .f(s.hdop, 2)
                .f(s.altitude_m, LENGTH)
                .text(",M")
                .f(s.geoid_separation_m, LENGTH)
                .text(",M")
                .f(s.dgps_age_s, 1);
            w.sep();
            if let Some(id) = s.dgps_station {
                let _ = write!(w.0, "{id:04}");
            }
        }
        Sentence::Rmc(s) => {
            t(&mut w, "RMC");
            w.time(s.time)
                .flag(s.valid, 'A', 'V')
                .latlon(s.lat, 2, 'N', 'S')
                .latlon(s.lon, 3, 'E', 'W')
                .f(s.speed_knots, SPEED)
                .f(s.course_deg, ANGLE)
                .date(s.date)
                .signed(s.magnetic_variation_deg, ANGLE, 'E', 'W')
                .c(s.mode);
        }
        Sentence::Zda(s) => {
            t(&mut w, "ZDA");
            w.time(s.time).u2(s.day.map(u64::from)).u2(s.month.map(u64::from));
            w.sep();
            if let Some(y) = s.year {
                let _ = write!(w.0, "{y:04}");
            }
            w.sep();
            if let Some(h) = s.zone_hours {
                let _ = if h < 0 {
                    write!(w.0, "-{:02}", h.unsigned_abs())
                } else {
                    write!(w.0, "{h:02}")
                };
            }
            w.u2(s.zone_minutes.map(u64::from));
        }
        Sentence::Gll(s) => {
            t(&mut w, "GLL");
            w.latlon(s.lat, 2, 'N', 'S')
                .latlon(s.lon, 3, 'E', 'W')
                .time(s.time)
                .flag(s.valid, 'A', 'V')
                .c(s.mode);
        }
        Sentence::Vtg(s) => {
            t(&mut w, "VTG");
            w.f(s.course_true_deg, ANGLE)
                .text(",T")
                .f(s.course_magnetic_deg, ANGLE)
                .text(",M")
                .f(s.speed_knots, SPEED)
                .text(",N")
                .f(s.speed_kmh, SPEED)
                .text(",K")
                .c(s.mode);
        }
        Sentence::Hdt(s) => {
            t(&mut w, "HDT");
            w.f(s.heading_deg, ANGLE).text(",T");
        }
        Sentence::Hdg(s) => {
            t(&mut w, "HDG");
            w.f(s.heading_magnetic_deg, ANGLE).signed(s.deviation_deg, ANGLE, 'E', 'W').signed(
                s.variation_deg,
                ANGLE,
                'E',
                'W',
            );
        }
        Sentence::Rot(s) => {
            t(&mut w, "ROT");
            w.f(s.rate_deg_per_min, ANGLE).flag(s.valid, 'A', 'V');
        }
        Sentence::Dpt(s) => {
            t(&mut w, "DPT");
            w.f(s.depth_m, LENGTH).f(s.offset_m, LENGTH).f(s.max_range_m, LENGTH);
        }
        Sentence::Dbt(s) => {
            t(&mut w, "DBT");
            w.f(s.depth_ft, LENGTH)
                .text(",f")
                .f(s.depth_m, LENGTH)
                .text(",M")
                .f(s.depth_fathoms, LENGTH)
                .text(",F");
        }
        Sentence::Mtw(s) => {
            t(&mut w, "MTW");
            w.f(s.temperature_c, LENGTH).text(",C");
        }
        Sentence::Pashr(s) => {
            w.text("PASHR");
            w.time(s.time)
                .f(s.heading_deg, ANGLE)
                .flag(s.heading_true, 'T', 'M')
                .f(s.roll_deg, ANGLE)
                .f(s.pitch_deg, ANGLE)
                .f(s.heave_m, LENGTH)
                .f(s.roll_sd_deg, ANGLE)
                .f(s.pitch_sd_deg, ANGLE)
                .f(s.heading_sd_deg, ANGLE)
                .u(s.aiding)
                .u(s.imu_status);
        }
        Sentence::Phtro(s) => {
            w.text("PHTRO");
            w.signed(s.pitch_deg, ANGLE, 'M', 'P').signed(s.roll_deg, ANGLE, 'T', 'B');
        }
        Sentence::Psxn(p) => {
            w.text("PSXN");
            match p {
                Psxn::Quality { horizontal, height, heading, roll_pitch } => {
                    w.text(",20").u(*horizontal).u(*height).u(*heading).u(*roll_pitch);
                }
                Psxn::Event { code } => {
                    w.text(",21").u(*code);
                }
                Psxn::Gyro { calibration_deg, offset_deg } => {
                    w.text(",22").f(*calibration_deg, ANGLE).f(*offset_deg, ANGLE);
                }
                Psxn::Attitude { roll_deg, pitch_deg, heading_deg, heave_m } => {
                    w.text(",23")
                        .f(*roll_deg, ANGLE)
                        .f(*pitch_deg, ANGLE)
                        .f(*heading_deg, ANGLE)
                        .f(*heave_m, LENGTH);
                }
                Psxn::Rates {
                    roll_rate_dps,
                    pitch_rate_dps,
                    yaw_rate_dps,
                    vertical_velocity_mps,
                } => {
                    w.text(",24")
                        .f(*roll_rate_dps, ANGLE)
                        .f(*pitch_rate_dps, ANGLE)
                        .f(*yaw_rate_dps, ANGLE)
                        .f(*vertical_velocity_mps, LENGTH);
                }
                Psxn::Other { id, fields } => {
                    w.sep().text(id);
                    if !fields.is_empty() {
                        w.sep().text(fields);
                    }
                }
            }
        }
        Sentence::Raw(raw) => {
            w.text(&raw.body);
        }
    }
}
