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

/// Each character's 6-bit value; [`INVALID`] for characters outside the alphabet.
const DECODE: [u8; 256] = {
    let mut t = [INVALID; 256];
    let mut i = 0;
    while i < 64 {
        t[B64[i] as usize] = i as u8;
        i += 1;
    }
    t
};
const INVALID: u8 = 0xFF;

pub(crate) fn base64_decode(text: &str, out: &mut Vec<u8>) -> Result<(), Base64Error> {
    let bytes = text.as_bytes();
    if !bytes.len().is_multiple_of(4) {
        return Err(Base64Error::Length(bytes.len()));
    }
    out.clear();
    out.reserve(bytes.len() / 4 * 3);
    // Every quad but the last has no padding: a table look-up per
    // character and one check per quad (an invalid character's 0xFF sets
    // the high bit of the OR). Swaths are megabytes of base64 in the log,
    // so this loop is most of the time a log takes to read.
    let (body, last) = bytes.split_at(bytes.len().saturating_sub(4));
    for (i, q) in body.chunks_exact(4).enumerate() {
        let &[q0, q1, q2, q3] = q else { continue };
        let d = [q0, q1, q2, q3].map(|c| DECODE[c as usize]);
        if (d[0] | d[1] | d[2] | d[3]) & 0x80 != 0 {
            let j = d.iter().position(|&v| v == INVALID).unwrap_or(0);
            return Err(Base64Error::Character(i * 4 + j));
        }
        let v =
            u32::from(d[0]) << 18 | u32::from(d[1]) << 12 | u32::from(d[2]) << 6 | u32::from(d[3]);
        let [_, a, b, c] = v.to_be_bytes();
        out.extend_from_slice(&[a, b, c]);
    }
    if last.is_empty() {
        return Ok(());
    }
    let at = body.len();
    let pad = last.iter().rev().take_while(|&&c| c == b'=').count();
    if pad > 2 {
        return Err(Base64Error::Padding(at));
    }
    let mut v = 0u32;
    for (j, &c) in last.iter().enumerate() {
        let d = if j >= 4 - pad { 0 } else { DECODE[c as usize] };
        if d == INVALID {
            return Err(Base64Error::Character(at + j));
        }
        v = v << 6 | u32::from(d);
    }
    let [_, a, b, c] = v.to_be_bytes();
    out.extend_from_slice(&[a, b, c][..3 - pad]);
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
        assert_eq!(base64_decode("Z!9vYmFy", &mut out), Err(Base64Error::Character(1)));
        assert_eq!(base64_decode("Zm9vY===", &mut out), Err(Base64Error::Padding(4)));
        assert_eq!(base64_decode("Zm=vYmFy", &mut out), Err(Base64Error::Character(2)));
    }
}
