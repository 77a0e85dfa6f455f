//! base64 (RFC 4648, padded), as Foxglove's JSON `bytes` fields use.

/// Why base64 text does not decode; offsets count characters.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Base64Error {
    #[error("base64 length {0} is not a multiple of 4")]
    Length(usize),
    #[error("bad base64 padding at {0}")]
    Padding(usize),
    #[error("bad base64 character at {0}")]
    Character(usize),
}

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

pub(crate) fn base64_encode(data: &[u8], out: &mut String) {
    let mut bytes = std::mem::take(out).into_bytes();
    base64_encode_bytes(data, &mut bytes);
    // Only ASCII from the table went in, so this never fails; the check is
    // a fast scan and keeps the crate free of `unsafe`.
    *out = String::from_utf8(bytes).unwrap_or_default();
}

fn base64_encode_bytes(data: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.reserve(data.len().div_ceil(3) * 4);
    let sym = |v: u32| B64[(v & 63) as usize];
    let mut chunks = data.chunks_exact(3);
    for c in &mut chunks {
        if let [a, b, c] = *c {
            let v = u32::from(a) << 16 | u32::from(b) << 8 | u32::from(c);
            out.extend_from_slice(&[sym(v >> 18), sym(v >> 12), sym(v >> 6), sym(v)]);
        }
    }
    match *chunks.remainder() {
        [a] => {
            let v = u32::from(a) << 16;
            out.extend_from_slice(&[sym(v >> 18), sym(v >> 12), b'=', b'=']);
        }
        [a, b] => {
            let v = u32::from(a) << 16 | u32::from(b) << 8;
            out.extend_from_slice(&[sym(v >> 18), sym(v >> 12), sym(v >> 6), b'=']);
        }
        _ => {}
    }
}

pub(crate) fn base64_decode(text: &str, out: &mut Vec<u8>) -> Result<(), Base64Error> {
    fn val(c: u8) -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    }
    let bytes = text.as_bytes();
    if !bytes.len().is_multiple_of(4) {
        return Err(Base64Error::Length(bytes.len()));
    }
    out.clear();
    out.reserve(bytes.len() / 4 * 3);
    let quads = bytes.len() / 4;
    for (i, q) in bytes.chunks_exact(4).enumerate() {
        let last = i + 1 == quads;
        let pad = if last { q.iter().rev().take_while(|&&c| c == b'=').count() } else { 0 };
        if pad > 2 {
            return Err(Base64Error::Padding(i * 4));
        }
        let mut v = 0u32;
        for (j, &c) in q.iter().enumerate() {
            let d =
                if j >= 4 - pad { 0 } else { val(c).ok_or(Base64Error::Character(i * 4 + j))? };
            v = v << 6 | d;
        }
        let [_, a, b, c] = v.to_be_bytes();
        out.extend_from_slice(&[a, b, c][..3 - pad]);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips_every_length() {
        let data: Vec<u8> = (0..=255u8).collect();
        for n in 0..40 {
            let mut s = String::new();
            base64_encode(&data[..n], &mut s);
            let mut back = Vec::new();
            base64_decode(&s, &mut back).unwrap();
            assert_eq!(back, &data[..n]);
        }
        let mut s = String::new();
        base64_encode(b"foobar", &mut s);
        assert_eq!(s, "Zm9vYmFy");
        base64_encode(b"fo", &mut s);
        assert_eq!(s, "Zm8=");
        let mut out = Vec::new();
        assert_eq!(base64_decode("Zm8*", &mut out), Err(Base64Error::Character(3)));
        assert_eq!(base64_decode("Zm8", &mut out), Err(Base64Error::Length(3)));
    }
}
