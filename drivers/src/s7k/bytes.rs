//! Little-endian cursor over a record body that never panics, and its writer twin.

use super::S7kError;
use super::time::SevenKTime;

pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    record_type: u32,
}

impl<'a> Reader<'a> {
    pub fn new(record_type: u32, buf: &'a [u8]) -> Self {
        Self { buf, pos: 0, record_type }
    }

    pub fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    pub fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], S7kError> {
        let end =
            self.pos.checked_add(n).filter(|&e| e <= self.buf.len()).ok_or(S7kError::Short {
                record_type: self.record_type,
                field,
                offset: self.pos,
                need: n,
                have: self.remaining(),
            })?;
        let s = self.buf.get(self.pos..end).unwrap_or_default();
        self.pos = end;
        Ok(s)
    }

    pub fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], S7kError> {
        let s = self.take(N, field)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    pub fn u8(&mut self, f: &'static str) -> Result<u8, S7kError> {
        Ok(self.array::<1>(f)?[0])
    }
    pub fn u16(&mut self, f: &'static str) -> Result<u16, S7kError> {
        Ok(u16::from_le_bytes(self.array(f)?))
    }
    pub fn u32(&mut self, f: &'static str) -> Result<u32, S7kError> {
        Ok(u32::from_le_bytes(self.array(f)?))
    }
    pub fn u64(&mut self, f: &'static str) -> Result<u64, S7kError> {
        Ok(u64::from_le_bytes(self.array(f)?))
    }
    pub fn f32(&mut self, f: &'static str) -> Result<f32, S7kError> {
        Ok(f32::from_le_bytes(self.array(f)?))
    }
    pub fn f64(&mut self, f: &'static str) -> Result<f64, S7kError> {
        Ok(f64::from_le_bytes(self.array(f)?))
    }
    pub fn time(&mut self, f: &'static str) -> Result<SevenKTime, S7kError> {
        Ok(SevenKTime::from_bytes(&self.array(f)?))
    }
    /// A NUL-padded fixed-width string.
    pub fn string(&mut self, n: usize, f: &'static str) -> Result<String, S7kError> {
        let s = self.take(n, f)?;
        let end = memchr::memchr(0, s).unwrap_or(s.len());
        Ok(String::from_utf8_lossy(s.get(..end).unwrap_or_default()).into_owned())
    }

    /// `count` elements of `elem_size` bytes, refusing counts the body cannot hold
    /// before anything is allocated.
    pub fn check_count(
        &self,
        count: u64,
        elem_size: usize,
        field: &'static str,
    ) -> Result<usize, S7kError> {
        let need = count.checked_mul(elem_size as u64);
        match need {
            Some(n) if n <= self.remaining() as u64 => Ok(count as usize),
            _ => Err(S7kError::Short {
                record_type: self.record_type,
                field,
                offset: self.pos,
                need: need.map_or(usize::MAX, |n| usize::try_from(n).unwrap_or(usize::MAX)),
                have: self.remaining(),
            }),
        }
    }

    pub fn f32_array(&mut self, n: usize, f: &'static str) -> Result<Vec<f32>, S7kError> {
        let s = self.take(n.saturating_mul(4), f)?;
        Ok(s.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }
}

#[derive(Default)]
pub(crate) struct Writer(pub Vec<u8>);

impl Writer {
    pub fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    pub fn u16(&mut self, v: u16) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f32(&mut self, v: f32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub fn bytes(&mut self, b: &[u8]) {
        self.0.extend_from_slice(b);
    }
    pub fn time(&mut self, t: &SevenKTime) {
        self.0.extend_from_slice(&t.to_bytes());
    }
    /// NUL-padded to `n` bytes; longer strings are cut at a character boundary.
    pub fn string(&mut self, s: &str, n: usize) {
        let mut end = s.len().min(n);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        self.0.extend_from_slice(s.as_bytes().get(..end).unwrap_or_default());
        self.0.resize(self.0.len() + (n - end), 0);
    }
}
