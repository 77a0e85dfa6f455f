//! candump output (log and screen formats) as recorded input.

use super::{CAN_EFF_MASK, CAN_ERR_FLAG, CAN_SFF_MASK, CanFrame};
use std::io::BufRead;

/// One frame from a candump file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CandumpRecord {
    /// `(sec.frac)` timestamp as ns (absolute for `-ta`/log files,
    /// relative for `-td`/`-tz`); `None` when candump printed none.
    pub time_ns: Option<i64>,
    pub interface: String,
    pub frame: CanFrame,
}

/// A candump line that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CandumpError {
    #[error("candump line {line}: {reason}")]
    Line { line: u64, reason: String },
    #[error("candump read error after line {line}: {source}")]
    Io { line: u64, source: std::io::Error },
}

/// Parses one candump line, in the log format (`candump -l`/`-L`:
/// `(1600000000.123456) can0 123#DEADBEEF`) or the screen format
/// (`can0  123   [4]  DE AD BE EF`, optionally after a `(...)` timestamp).
/// `Ok(None)` for blank and `#` comment lines.
pub fn parse_candump_line(line: &str) -> Result<Option<CandumpRecord>, String> {
    let mut rest = line.trim();
    if rest.is_empty() || rest.starts_with('#') {
        return Ok(None);
    }
    let mut time_ns = None;
    if let Some(after) = rest.strip_prefix('(') {
        let (stamp, tail) = after.split_once(')').ok_or("timestamp '(' without ')'")?;
        time_ns = Some(parse_timestamp(stamp.trim())?);
        rest = tail.trim_start();
    }
    let mut tokens = rest.split_whitespace();
    let interface = tokens.next().ok_or("missing interface name")?.to_string();
    let frame_token = tokens.next().ok_or("missing CAN frame")?;
    let frame = if frame_token.contains('#') {
        parse_log_frame(frame_token)?
    } else {
        parse_screen_frame(frame_token, &mut tokens)?
    };
    Ok(Some(CandumpRecord { time_ns, interface, frame }))
}

fn parse_timestamp(stamp: &str) -> Result<i64, String> {
    let bad = || format!("bad timestamp '{stamp}'");
    let (negative, unsigned) = match stamp.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, stamp),
    };
    let (sec, frac) = unsigned.split_once('.').unwrap_or((unsigned, ""));
    if frac.len() > 9
        || !frac.bytes().all(|b| b.is_ascii_digit())
        || sec.is_empty()
        || !sec.bytes().all(|b| b.is_ascii_digit())
    {
        return Err(bad());
    }
    let sec: i64 = sec.parse().map_err(|_| bad())?;
    let mut ns: i64 = 0;
    for i in 0..9 {
        let digit = frac.as_bytes().get(i).map_or(0, |b| i64::from(b - b'0'));
        ns = ns * 10 + digit;
    }
    let total = sec.checked_mul(1_000_000_000).and_then(|s| s.checked_add(ns)).ok_or_else(bad)?;
    Ok(if negative { -total } else { total })
}

/// candump prints 3 hex digits for a standard id and 8 for an extended one
/// (error frames too, with `CAN_ERR_FLAG` set in those 8).
fn parse_id(text: &str) -> Result<(u32, bool, bool), String> {
    if text.is_empty() || text.len() > 8 || !text.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(format!("bad CAN id '{text}'"));
    }
    let raw = u32::from_str_radix(text, 16).map_err(|_| format!("bad CAN id '{text}'"))?;
    let error = text.len() == 8 && raw & CAN_ERR_FLAG != 0;
    if text.len() <= 3 {
        if raw > CAN_SFF_MASK {
            return Err(format!("standard CAN id '{text}' exceeds 0x7FF"));
        }
        Ok((raw, false, false))
    } else {
        Ok((raw & CAN_EFF_MASK, !error, error))
    }
}

fn parse_hex_byte(text: &str) -> Result<u8, String> {
    if text.len() != 2 {
        return Err(format!("bad data byte '{text}'"));
    }
    u8::from_str_radix(text, 16).map_err(|_| format!("bad data byte '{text}'"))
}

fn frame_from(id: u32, extended: bool, error: bool, data: &[u8]) -> Result<CanFrame, String> {
    if data.len() > 8 {
        return Err(format!("{} data bytes (at most 8 in a classic frame)", data.len()));
    }
    let mut frame = CanFrame::data_frame(id, extended, data).map_err(|e| e.to_string())?;
    frame.error = error;
    Ok(frame)
}

fn parse_log_frame(token: &str) -> Result<CanFrame, String> {
    let (id_text, data_text) = token.split_once('#').ok_or("missing '#'")?;
    if data_text.starts_with('#') {
        return Err("CAN FD frames ('##') are not supported".into());
    }
    let (id, extended, error) = parse_id(id_text)?;
    if let Some(len) = data_text.strip_prefix(['R', 'r']) {
        let mut frame = frame_from(id, extended, error, &[])?;
        frame.remote = true;
        if !len.is_empty() {
            frame.len = len
                .parse::<u8>()
                .ok()
                .filter(|l| *l <= 8)
                .ok_or_else(|| format!("bad remote frame length '{len}'"))?;
        }
        return Ok(frame);
    }
    let hex: String = data_text.chars().filter(|c| *c != '.').collect();
    if !hex.len().is_multiple_of(2) {
        return Err(format!("odd number of hex digits in data '{data_text}'"));
    }
    let data = (0..hex.len() / 2)
        .map(|i| parse_hex_byte(hex.get(2 * i..2 * i + 2).unwrap_or("")))
        .collect::<Result<Vec<u8>, String>>()?;
    frame_from(id, extended, error, &data)
}

fn parse_screen_frame<'a>(
    id_text: &str,
    tokens: &mut impl Iterator<Item = &'a str>,
) -> Result<CanFrame, String> {
    let (id, extended, error) = parse_id(id_text)?;
    let len_token = tokens.next().ok_or("missing '[len]'")?;
    let len: u8 = len_token
        .strip_prefix('[')
        .and_then(|t| t.strip_suffix(']'))
        .and_then(|t| t.parse().ok())
        .filter(|l| *l <= 8)
        .ok_or_else(|| format!("bad length '{len_token}'"))?;
    let mut rest = tokens.peekable();
    if rest.peek() == Some(&"remote") {
        let mut frame = frame_from(id, extended, error, &[])?;
        frame.remote = true;
        frame.len = len;
        return Ok(frame);
    }
    let data = (0..len)
        .map(|_| parse_hex_byte(rest.next().ok_or("fewer data bytes than [len]")?))
        .collect::<Result<Vec<u8>, String>>()?;
    // Anything after the data (`ERRORFRAME` text, ASCII column) is ignored.
    frame_from(id, extended, error, &data)
}

/// The longest line a candump file holds: a CAN FD frame of 64 bytes in
/// the screen format (three characters a byte) with its timestamp and
/// interface is under 300. A longer line is refused without being held.
pub const MAX_CANDUMP_LINE: usize = 512;

/// Reads a candump file line by line; bad lines are errors naming the line,
/// and reading continues after them.
#[derive(Debug)]
pub struct CandumpReader<R> {
    reader: R,
    line: u64,
    buf: Vec<u8>,
}

impl<R: BufRead> CandumpReader<R> {
    pub fn new(reader: R) -> Self {
        Self { reader, line: 0, buf: Vec::with_capacity(MAX_CANDUMP_LINE) }
    }

    /// Reads one line of at most [`MAX_CANDUMP_LINE`] bytes into `buf`;
    /// the rest of a longer line is passed over. `Ok(None)` at the end.
    fn read_line(&mut self) -> std::io::Result<Option<bool>> {
        self.buf.clear();
        let limit = MAX_CANDUMP_LINE as u64 + 1;
        let n = std::io::Read::take(&mut self.reader, limit).read_until(b'\n', &mut self.buf)?;
        if n == 0 {
            return Ok(None);
        }
        if self.buf.len() <= MAX_CANDUMP_LINE || self.buf.ends_with(b"\n") {
            return Ok(Some(true));
        }
        loop {
            let chunk = self.reader.fill_buf()?;
            if chunk.is_empty() {
                break;
            }
            match memchr::memchr(b'\n', chunk) {
                Some(i) => {
                    self.reader.consume(i + 1);
                    break;
                }
                None => {
                    let len = chunk.len();
                    self.reader.consume(len);
                }
            }
        }
        Ok(Some(false))
    }
}

impl<R: BufRead> Iterator for CandumpReader<R> {
    type Item = Result<CandumpRecord, CandumpError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let whole = match self.read_line() {
                Ok(None) => return None,
                Ok(Some(whole)) => whole,
                Err(source) => return Some(Err(CandumpError::Io { line: self.line, source })),
            };
            self.line += 1;
            let line = self.line;
            let bad = |reason: String| Some(Err(CandumpError::Line { line, reason }));
            if !whole {
                return bad(format!("longer than {MAX_CANDUMP_LINE} bytes"));
            }
            // A non-UTF-8 line is one bad line, not the end of the file.
            let Ok(text) = std::str::from_utf8(&self.buf) else {
                return bad("not UTF-8 text".into());
            };
            match parse_candump_line(text) {
                Ok(Some(record)) => return Some(Ok(record)),
                Ok(None) => continue,
                Err(reason) => return bad(reason),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlong_line_is_one_bad_line_and_reading_goes_on() {
        let mut text = vec![b'9'; 10 * MAX_CANDUMP_LINE];
        text.extend_from_slice(b"\n(1600000000.000001) can0 123#01\n");
        let mut reader = CandumpReader::new(text.as_slice());
        let e = reader.next().unwrap().unwrap_err();
        assert!(e.to_string().contains("line 1: longer than 512 bytes"), "{e}");
        let r = reader.next().unwrap().unwrap();
        assert_eq!(r.interface, "can0");
        assert!(reader.next().is_none());
    }

    #[test]
    fn candump_log_format() {
        let r = parse_candump_line("(1600000000.123456) can0 123#DEADBEEF").unwrap().unwrap();
        assert_eq!(r.time_ns, Some(1_600_000_000_123_456_000));
        assert_eq!(r.interface, "can0");
        assert_eq!(
            (r.frame.id, r.frame.extended, r.frame.payload()),
            (0x123, false, &[0xDE, 0xAD, 0xBE, 0xEF][..])
        );
        let r = parse_candump_line("(0.5) vcan1 12345678#11.22.33").unwrap().unwrap();
        assert_eq!((r.frame.id, r.frame.extended, r.frame.len), (0x1234_5678, true, 3));
        assert_eq!(r.time_ns, Some(500_000_000));
        let r = parse_candump_line("(1.000001) can0 7FF#R5").unwrap().unwrap();
        assert!(r.frame.remote && r.frame.len == 5);
        let r = parse_candump_line("(1.0) can0 20000004#0004000000000000").unwrap().unwrap();
        assert!(r.frame.error && !r.frame.extended && r.frame.id == 4);
        let r = parse_candump_line("(1.0) can0 123#").unwrap().unwrap();
        assert_eq!(r.frame.len, 0);
    }

    #[test]
    fn candump_screen_format() {
        let r = parse_candump_line("  can0  123   [4]  DE AD BE EF").unwrap().unwrap();
        assert_eq!((r.time_ns, r.frame.payload()), (None, &[0xDE, 0xAD, 0xBE, 0xEF][..]));
        let r = parse_candump_line(" (1600000000.123456)  can0  1FFFFFFF   [2]  01 02   '..'")
            .unwrap()
            .unwrap();
        assert_eq!((r.frame.id, r.frame.extended, r.frame.len), (0x1FFF_FFFF, true, 2));
        let r = parse_candump_line("  can0  123   [2]  remote request").unwrap().unwrap();
        assert!(r.frame.remote && r.frame.len == 2);
    }

    #[test]
    fn candump_bad_lines_say_what_is_wrong() {
        for (line, want) in [
            ("(1.0) can0 123##0112233", "CAN FD"),
            ("(1.0) can0 800#00", "exceeds 0x7FF"),
            ("(1.0) can0 123#ABC", "odd number"),
            ("(1.0) can0 123#001122334455667788", "at most 8"),
            ("(x.0) can0 123#00", "bad timestamp"),
            ("  can0  123   [4]  DE AD", "fewer data bytes"),
            ("can0", "missing CAN frame"),
            ("(1.0 can0 123#00", "without ')'"),
        ] {
            let e = parse_candump_line(line).unwrap_err();
            assert!(e.contains(want), "{line}: {e}");
        }
        assert_eq!(parse_candump_line("   ").unwrap(), None);
        assert_eq!(parse_candump_line("# comment").unwrap(), None);
    }

    #[test]
    fn candump_reader_numbers_lines_and_continues_after_errors() {
        let text = b"(1.0) can0 123#01\n\n(2.0) can0 123#zz\n(3.0) can0 124#02\n\xff\xfe\n(4.0) can0 125#03\n";
        let items: Vec<_> = CandumpReader::new(&text[..]).collect();
        assert_eq!(items.len(), 5);
        assert!(items[0].is_ok());
        assert!(items[1].as_ref().unwrap_err().to_string().contains("line 3"));
        assert_eq!(items[2].as_ref().unwrap().frame.id, 0x124);
        assert!(items[3].as_ref().unwrap_err().to_string().contains("line 5"));
        assert_eq!(items[4].as_ref().unwrap().frame.id, 0x125);
    }
}
