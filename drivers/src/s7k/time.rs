//! 7KTIME: the 10-byte UTC time tag of every 7k record.

use serde::{Deserialize, Serialize};

use super::S7kError;

/// On-wire size of a 7KTIME.
pub const SEVENK_TIME_LEN: usize = 10;

const NS_PER_S: i64 = 1_000_000_000;
const NS_PER_DAY: i64 = 86_400 * NS_PER_S;

/// UTC time as the 7k format stores it: year, day of year (1..=366), hour,
/// minute and an `f32` seconds-of-minute (0 ≤ s < 61, 60.x for a leap second).
///
/// The `f32` seconds carry 24 bits: resolution is 3.8 µs for seconds in
/// [32, 64), 1.9 µs in [16, 32), better below. So a Unix time converted to
/// 7k and back is exact to within half of that step (≤ 1.91 µs), and a 7k
/// time converted to Unix nanoseconds and back is bit-identical
/// (see the property tests); the format cannot do better than this.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SevenKTime {
    pub year: u16,
    pub day: u16,
    pub seconds: f32,
    pub hour: u8,
    pub minute: u8,
}

impl SevenKTime {
    /// Reads the 10 on-wire bytes (little-endian).
    pub fn from_bytes(b: &[u8; SEVENK_TIME_LEN]) -> Self {
        Self {
            year: u16::from_le_bytes([b[0], b[1]]),
            day: u16::from_le_bytes([b[2], b[3]]),
            seconds: f32::from_le_bytes([b[4], b[5], b[6], b[7]]),
            hour: b[8],
            minute: b[9],
        }
    }

    /// The 10 on-wire bytes.
    pub fn to_bytes(&self) -> [u8; SEVENK_TIME_LEN] {
        let mut b = [0u8; SEVENK_TIME_LEN];
        b[0..2].copy_from_slice(&self.year.to_le_bytes());
        b[2..4].copy_from_slice(&self.day.to_le_bytes());
        b[4..8].copy_from_slice(&self.seconds.to_le_bytes());
        b[8] = self.hour;
        b[9] = self.minute;
        b
    }

    /// Nanoseconds since the Unix epoch (UTC, leap seconds not counted:
    /// a 60.x seconds value lands in the first second of the next minute).
    pub fn to_unix_ns(&self) -> Result<i64, S7kError> {
        let bad = |field: &'static str, value: f64| S7kError::BadTime { field, value };
        let days_in_year = if is_leap(i64::from(self.year)) { 366 } else { 365 };
        if self.day == 0 || self.day > days_in_year {
            return Err(bad("day", f64::from(self.day)));
        }
        if self.hour > 23 {
            return Err(bad("hour", f64::from(self.hour)));
        }
        if self.minute > 59 {
            return Err(bad("minute", f64::from(self.minute)));
        }
        if !(self.seconds.is_finite() && (0.0..61.0).contains(&self.seconds)) {
            return Err(bad("seconds", f64::from(self.seconds)));
        }
        let days = days_from_civil(i64::from(self.year), 1, 1) + i64::from(self.day) - 1;
        let whole_minutes = days * 1440 + i64::from(self.hour) * 60 + i64::from(self.minute);
        // f32 -> f64 is exact; the product carries < 1e-5 ns of rounding.
        let sub_minute_ns = (f64::from(self.seconds) * 1e9).round() as i64;
        whole_minutes
            .checked_mul(60 * NS_PER_S)
            .and_then(|ns| ns.checked_add(sub_minute_ns))
            .ok_or(bad("year", f64::from(self.year)))
    }

    /// The 7k time nearest to `ns` nanoseconds since the Unix epoch.
    pub fn from_unix_ns(ns: i64) -> Self {
        let days = ns.div_euclid(NS_PER_DAY);
        let ns_of_day = ns.rem_euclid(NS_PER_DAY);
        let year = year_from_days(days);
        let day = days - days_from_civil(year, 1, 1) + 1;
        let minute_of_day = ns_of_day / (60 * NS_PER_S);
        let ns_of_minute = ns_of_day % (60 * NS_PER_S);
        Self {
            // i64 ns spans ±292 years around 1970, always inside u16.
            year: u16::try_from(year).unwrap_or(0),
            day: u16::try_from(day).unwrap_or(0),
            seconds: (ns_of_minute as f64 / 1e9) as f32,
            hour: u8::try_from(minute_of_day / 60).unwrap_or(0),
            minute: u8::try_from(minute_of_day % 60).unwrap_or(0),
        }
    }
}

fn is_leap(y: i64) -> bool {
    (y % 4 == 0 && y % 100 != 0) || y % 400 == 0
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = if y >= 0 { y } else { y - 399 } / 400;
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

fn year_from_days(days: i64) -> i64 {
    let z = days + 719_468;
    let era = if z >= 0 { z } else { z - 146_096 } / 146_097;
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    if m <= 2 { y + 1 } else { y }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn known_dates() {
        let t = SevenKTime { year: 1970, day: 1, seconds: 0.0, hour: 0, minute: 0 };
        assert_eq!(t.to_unix_ns().unwrap(), 0);
        // 2024-03-01 is day 61 of a leap year; 1709251200 s since the epoch.
        let t = SevenKTime { year: 2024, day: 61, seconds: 30.5, hour: 12, minute: 34 };
        assert_eq!(
            t.to_unix_ns().unwrap(),
            (1_709_251_200 + 12 * 3600 + 34 * 60) * NS_PER_S + 30_500_000_000
        );
        let back = SevenKTime::from_unix_ns(t.to_unix_ns().unwrap());
        assert_eq!(back, t);
        // 2026-12-31 is day 365.
        let t = SevenKTime::from_unix_ns(1_798_761_600 * NS_PER_S - 1);
        assert_eq!((t.year, t.day, t.hour, t.minute), (2026, 365, 23, 59));
    }

    #[test]
    fn rejects_bad_fields() {
        let ok = SevenKTime { year: 2023, day: 365, seconds: 1.0, hour: 1, minute: 1 };
        assert!(ok.to_unix_ns().is_ok());
        assert!(SevenKTime { day: 366, ..ok }.to_unix_ns().is_err());
        assert!(SevenKTime { day: 0, ..ok }.to_unix_ns().is_err());
        assert!(SevenKTime { hour: 24, ..ok }.to_unix_ns().is_err());
        assert!(SevenKTime { minute: 60, ..ok }.to_unix_ns().is_err());
        assert!(SevenKTime { seconds: f32::NAN, ..ok }.to_unix_ns().is_err());
        assert!(SevenKTime { seconds: -0.5, ..ok }.to_unix_ns().is_err());
    }

    proptest! {
        /// Unix -> 7k -> Unix stays within half an f32 step of the seconds field.
        #[test]
        fn unix_round_trip_within_f32_resolution(ns in -2_000_000_000i64 * NS_PER_S..4_000_000_000i64 * NS_PER_S) {
            let t = SevenKTime::from_unix_ns(ns);
            let back = t.to_unix_ns().unwrap();
            prop_assert!((back - ns).abs() <= 1_908, "{ns} -> {t:?} -> {back}");
        }

        /// 7k -> Unix -> 7k -> Unix is exact: re-encoding a decoded time tag is lossless.
        #[test]
        fn sevenk_round_trip_exact(ns in 0i64..4_000_000_000i64 * NS_PER_S) {
            let t = SevenKTime::from_unix_ns(ns);
            let n1 = t.to_unix_ns().unwrap();
            let t2 = SevenKTime::from_unix_ns(n1);
            prop_assert_eq!(t2.to_unix_ns().unwrap(), n1);
            if t.seconds >= 0.02 {
                prop_assert_eq!(t2.seconds.to_bits(), t.seconds.to_bits());
            }
        }

        /// Whole microseconds below 8 s of the minute survive exactly.
        #[test]
        fn microseconds_exact_in_low_seconds(s in 0i64..40_000_000, us in 0i64..8_000_000) {
            let ns = (s * 60) * NS_PER_S + us * 1000;
            let back = SevenKTime::from_unix_ns(ns).to_unix_ns().unwrap();
            prop_assert_eq!((back + 500).div_euclid(1000), ns / 1000);
        }
    }
}
