//! UTC to GPS time, as LAS 1.4 records it: adjusted standard GPS time,
//! the seconds since the GPS epoch (1980-01-06 00:00:00 UTC) minus 10⁹.
//!
//! GPS time does not stop for leap seconds, UTC does: GPS − UTC grew from 0
//! in 1980 to 18 s on 2017-01-01. The table is the IERS list; a leap
//! second announced after it would make later times 1 s early, which is
//! why the last entry's date is named in `LAST_LEAP_SECOND_UNIX_S`.

/// The GPS epoch in Unix seconds (UTC).
pub const GPS_EPOCH_UNIX_S: i64 = 315_964_800;

/// Unix time (UTC) at which GPS − UTC became 1, 2, … 18 seconds.
const LEAP_SECONDS_UNIX_S: [i64; 18] = [
    362_793_600,   // 1981-07-01
    394_329_600,   // 1982-07-01
    425_865_600,   // 1983-07-01
    489_024_000,   // 1985-07-01
    567_993_600,   // 1988-01-01
    631_152_000,   // 1990-01-01
    662_688_000,   // 1991-01-01
    709_948_800,   // 1992-07-01
    741_484_800,   // 1993-07-01
    773_020_800,   // 1994-07-01
    820_454_400,   // 1996-01-01
    867_715_200,   // 1997-07-01
    915_148_800,   // 1999-01-01
    1_136_073_600, // 2006-01-01
    1_230_768_000, // 2009-01-01
    1_341_100_800, // 2012-07-01
    1_435_708_800, // 2015-07-01
    1_483_228_800, // 2017-01-01
];

/// The last leap second the table knows (2017-01-01, GPS − UTC = 18 s).
pub const LAST_LEAP_SECOND_UNIX_S: i64 = 1_483_228_800;

/// GPS − UTC at a Unix time (UTC), seconds.
pub fn gps_minus_utc_s(unix_s: f64) -> u32 {
    LEAP_SECONDS_UNIX_S.iter().filter(|&&t| unix_s >= t as f64).count() as u32
}

/// Adjusted standard GPS time (GPS seconds − 10⁹) of a Unix time (UTC, s).
pub fn adjusted_standard_gps_time(unix_s: f64) -> f64 {
    unix_s - GPS_EPOCH_UNIX_S as f64 + f64::from(gps_minus_utc_s(unix_s)) - 1e9
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_instants() {
        // 2011-09-14 01:46:25 UTC is GPS 1e9 s (GPS − UTC was 15 s then).
        assert_eq!(adjusted_standard_gps_time(1_315_964_785.0), 0.0);
        assert_eq!(gps_minus_utc_s(1_483_228_799.0), 17);
        assert_eq!(gps_minus_utc_s(1_483_228_800.0), 18);
        assert_eq!(gps_minus_utc_s(GPS_EPOCH_UNIX_S as f64), 0);
    }
}
