//! OMG CDR, little-endian, as rosbag2 stores ROS 2 messages: a 4-byte
//! encapsulation header, then each primitive aligned to its own size
//! counted from the end of that header.

/// One message being serialised.
#[derive(Debug)]
pub(crate) struct Cdr {
    buf: Vec<u8>,
}

/// The encapsulation header: CDR_LE, no options.
const HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

impl Cdr {
    pub fn new() -> Self {
        Self { buf: HEADER.to_vec() }
    }

    pub fn finish(self) -> Vec<u8> {
        self.buf
    }

    fn align(&mut self, n: usize) {
        while !(self.buf.len() - HEADER.len()).is_multiple_of(n) {
            self.buf.push(0);
        }
    }

    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    pub fn i8(&mut self, v: i8) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    pub fn u16(&mut self, v: u16) {
        self.align(2);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A sequence's element count (saturating: no message seafuse writes
    /// comes near 2³² elements).
    pub fn len(&mut self, n: usize) {
        self.u32(u32::try_from(n).unwrap_or(u32::MAX));
    }

    /// A string: its length with the terminating NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.len(s.len() + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A `uint8[]`.
    pub fn bytes(&mut self, b: &[u8]) {
        self.len(b.len());
        self.buf.extend_from_slice(b);
    }

    /// `builtin_interfaces/Time` from UTC nanoseconds (seconds saturate
    /// at the i32 range ROS 2 has).
    pub fn time(&mut self, ns: i64) {
        let sec = ns.div_euclid(1_000_000_000);
        self.i32(i32::try_from(sec).unwrap_or(if sec < 0 { i32::MIN } else { i32::MAX }));
        self.u32(ns.rem_euclid(1_000_000_000) as u32);
    }

    /// `std_msgs/Header`.
    pub fn header(&mut self, ns: i64, frame_id: &str) {
        self.time(ns);
        self.string(frame_id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aligns_after_the_encapsulation_header() {
        let mut c = Cdr::new();
        c.u8(1);
        c.f64(2.0);
        c.string("ab");
        let b = c.finish();
        assert_eq!(&b[..4], &HEADER);
        // u8 at 0, 7 bytes of padding, f64 at 8, string length at 16.
        assert_eq!(b[4], 1);
        assert_eq!(&b[12..20], &2.0f64.to_le_bytes());
        assert_eq!(&b[20..24], &3u32.to_le_bytes());
        assert_eq!(&b[24..], b"ab\0");
    }
}
