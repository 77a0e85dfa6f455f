//! ASCII number and time parsing shared by the NMEA and PD6 decoders.
//!
//! Hand-rolled because the decoders must run at hundreds of MB/s and every
//! field is a short decimal: parsing the digits into an integer mantissa and
//! dividing once by an exact power of ten is correctly rounded (both operands
//! are exact doubles), so the result equals `str::parse::<f64>` bit for bit.

/// Exact powers of ten representable as f64.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// A decimal number such as `-12.345`, `+00.39`, `.5` or `7`. `None` if the
/// text is not a plain decimal (exponents, spaces, hex are refused).
pub(crate) fn parse_decimal(text: &[u8]) -> Option<f64> {
    let (negative, digits) = match text.split_first() {
        Some((b'-', rest)) => (true, rest),
        Some((b'+', rest)) => (false, rest),
        Some(_) => (false, text),
        None => return None,
    };
    let mut mantissa: u64 = 0;
    let mut significant = 0usize;
    let mut frac_digits = 0usize;
    let mut seen_point = false;
    let mut seen_digit = false;
    for &b in digits {
        match b {
            b'0'..=b'9' => {
                seen_digit = true;
                if mantissa == 0 && b == b'0' {
                    // Leading zeros carry no precision.
                } else {
                    significant += 1;
                }
                mantissa = mantissa.wrapping_mul(10).wrapping_add(u64::from(b - b'0'));
                if seen_point {
                    frac_digits += 1;
                }
            }
            b'.' if !seen_point => seen_point = true,
            _ => return None,
        }
    }
    if !seen_digit {
        return None;
    }
    let value = if significant <= 15 && frac_digits < POW10.len() {
        let scale = POW10.get(frac_digits).copied().unwrap_or(1.0);
        mantissa as f64 / scale
    } else {
        // Too many digits for the exact path: fall back to the standard parser.
        std::str::from_utf8(digits).ok()?.parse::<f64>().ok()?
    };
    Some(if negative { -value } else { value })
}

/// An unsigned decimal integer, at most 18 digits.
pub(crate) fn parse_uint(text: &[u8]) -> Option<u64> {
    if text.is_empty() || text.len() > 18 {
        return None;
    }
    let mut v: u64 = 0;
    for &b in text {
        if !b.is_ascii_digit() {
            return None;
        }
        v = v * 10 + u64::from(b - b'0');
    }
    Some(v)
}

/// A signed decimal integer (optional `+`/`-`).
pub(crate) fn parse_int(text: &[u8]) -> Option<i64> {
    match text.split_first() {
        Some((b'-', rest)) => parse_uint(rest).and_then(|v| i64::try_from(v).ok()).map(|v| -v),
        Some((b'+', rest)) => parse_uint(rest).and_then(|v| i64::try_from(v).ok()),
        _ => parse_uint(text).and_then(|v| i64::try_from(v).ok()),
    }
}

/// Two ASCII digits at `pos`.
fn two_digits(text: &[u8], pos: usize) -> Option<u32> {
    let hi = *text.get(pos)?;
    let lo = *text.get(pos + 1)?;
    if hi.is_ascii_digit() && lo.is_ascii_digit() {
        Some(u32::from(hi - b'0') * 10 + u32::from(lo - b'0'))
    } else {
        None
    }
}

/// A fraction of a second, `.sss…`, as nanoseconds (digits past the ninth
/// are ignored). Empty text is zero.
fn fraction_ns(text: &[u8]) -> Option<u64> {
    let Some((b'.', digits)) = text.split_first() else {
        return if text.is_empty() { Some(0) } else { None };
    };
    let mut ns: u64 = 0;
    let mut scale: u64 = 100_000_000;
    for &b in digits {
        if !b.is_ascii_digit() {
            return None;
        }
        ns += u64::from(b - b'0') * scale;
        scale /= 10;
    }
    Some(ns)
}

/// `hhmmss[.sss]` as nanoseconds since midnight. Seconds up to 60 are
/// accepted because a leap second is a real UTC time.
pub(crate) fn parse_hhmmss(text: &[u8]) -> Option<u64> {
    let h = two_digits(text, 0)?;
    let m = two_digits(text, 2)?;
    let s = two_digits(text, 4)?;
    if h > 23 || m > 59 || s > 60 {
        return None;
    }
    let frac = fraction_ns(text.get(6..)?)?;
    Some((u64::from(h) * 3600 + u64::from(m) * 60 + u64::from(s)) * 1_000_000_000 + frac)
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
pub(crate) fn days_from_civil(year: i64, month: u32, day: u32) -> i64 {
    let y = if month <= 2 { year - 1 } else { year };
    let era = if y >= 0 { y } else { y - 399 } / 400;
    let yoe = y - era * 400;
    let m = i64::from(month);
    let mp = if m > 2 { m - 3 } else { m + 9 };
    let doy = (153 * mp + 2) / 5 + i64::from(day) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Whether `day` exists in `month` of `year`.
pub(crate) fn valid_date(year: i64, month: u32, day: u32) -> bool {
    if !(1..=12).contains(&month) || day == 0 {
        return false;
    }
    let leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
    let len = match month {
        2 if leap => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    };
    day <= len
}

/// An ISO-8601 UTC time as written by logging hosts:
/// `YYYY-MM-DDTHH:MM:SS[.fff…][Z|+hh:mm|-hh:mm]` (a space is accepted for `T`).
/// Returns nanoseconds since the Unix epoch.
pub(crate) fn parse_iso8601(text: &[u8]) -> Option<i64> {
    let year = i64::from(two_digits(text, 0)? * 100 + two_digits(text, 2)?);
    if text.get(4) != Some(&b'-') || text.get(7) != Some(&b'-') {
        return None;
    }
    let month = two_digits(text, 5)?;
    let day = two_digits(text, 8)?;
    if !matches!(text.get(10), Some(b'T' | b't' | b' ')) {
        return None;
    }
    let hour = two_digits(text, 11)?;
    let minute = two_digits(text, 14)?;
    let second = two_digits(text, 17)?;
    if text.get(13) != Some(&b':') || text.get(16) != Some(&b':') {
        return None;
    }
    if !valid_date(year, month, day) || hour > 23 || minute > 59 || second > 60 {
        return None;
    }
    let rest = text.get(19..)?;
    let zone_at =
        rest.iter().position(|&b| matches!(b, b'Z' | b'z' | b'+' | b'-')).unwrap_or(rest.len());
    let (frac, zone) = rest.split_at_checked(zone_at)?;
    let frac_ns = fraction_ns(frac)?;
    let offset_s: i64 = match zone {
        [] | [b'Z' | b'z'] => 0,
        [sign @ (b'+' | b'-'), ..] => {
            let hh = i64::from(two_digits(zone, 1)?);
            let mm = match zone.len() {
                3 => 0,
                5 => i64::from(two_digits(zone, 3)?),
                6 if zone.get(3) == Some(&b':') => i64::from(two_digits(zone, 4)?),
                _ => return None,
            };
            let off = hh * 3600 + mm * 60;
            if *sign == b'+' { off } else { -off }
        }
        _ => return None,
    };
    let days = days_from_civil(year, month, day);
    let secs = days * 86_400 + i64::from(hour) * 3600 + i64::from(minute) * 60 + i64::from(second)
        - offset_s;
    secs.checked_mul(1_000_000_000)?.checked_add(i64::try_from(frac_ns).ok()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimals_match_the_standard_parser() {
        for s in [
            "0",
            "-0.80",
            "+00.39",
            "4674.70",
            ".5",
            "12000.0",
            "2200.110899",
            "1.7976931348623157",
        ] {
            let ours = parse_decimal(s.as_bytes()).unwrap();
            let std: f64 = s.trim_start_matches('+').parse().unwrap();
            assert_eq!(ours.to_bits(), std.to_bits(), "{s}");
        }
        for bad in ["", "-", ".", "1.2.3", "1e5", " 1", "0x1", "--1"] {
            assert_eq!(parse_decimal(bad.as_bytes()), None, "{bad:?}");
        }
    }

    #[test]
    fn times_and_dates() {
        assert_eq!(parse_hhmmss(b"000000.17"), Some(170_000_000));
        assert_eq!(parse_hhmmss(b"235960"), Some((23 * 3600 + 59 * 60 + 60) * 1_000_000_000));
        assert_eq!(parse_hhmmss(b"2400"), None);
        assert_eq!(parse_hhmmss(b"246000"), None);
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(days_from_civil(2014, 8, 1), 16_283);
        assert_eq!(parse_iso8601(b"2014-08-01T00:00:00.183000Z"), Some(1_406_851_200_183_000_000));
        assert_eq!(parse_iso8601(b"2014-08-01T02:00:00+02:00"), Some(1_406_851_200_000_000_000));
        assert_eq!(parse_iso8601(b"2014-02-30T00:00:00Z"), None);
    }
}
