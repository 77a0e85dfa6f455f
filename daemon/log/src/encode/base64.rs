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

/// The value of each base64 character; [`INVALID`] for every other byte.
const DECODE: [u8; 256] = {
    let mut t = [INVALID; 256];
    let mut i = 0;
    while i < 64 {
        t[B64[i] as usize] = i as u8;
        i += 1;
    }
    t
};
const INVALID: u8 = 0xff;

/// [`DECODE`] with each value already in its place in a quad's 24 bits, one
/// table per character of the quad, and every other byte all ones: a quad
/// is four lookups or'ed, and a bad character sets the top byte.
const fn placed(shift: u32) -> [u32; 256] {
    let mut t = [u32::MAX; 256];
    let mut i = 0;
    while i < 64 {
        t[B64[i] as usize] = (i as u32) << shift;
        i += 1;
    }
    t
}
static PLACED: [[u32; 256]; 4] = [placed(18), placed(12), placed(6), placed(0)];

/// Decodes whole quads of `text`, none of them padded, into `out`, as
/// many as both hold (a caller gives `4 * k` characters and `3 * k`
/// bytes). False when any character is not base64 ('=' included), `out`
/// then partly written: the caller decodes again with [`base64_decode_bytes`]
/// for the error.
///
/// Hand-written rather than a crate's: none is vendored, and the fixed
/// lengths a caller gives once inlined let the loop run without checks.
#[inline(always)]
pub(crate) fn base64_decode_quads(text: &[u8], out: &mut [u8]) -> bool {
    debug_assert!(text.len().is_multiple_of(4) && text.len() / 4 == out.len() / 3);
    let [t0, t1, t2, t3] = &PLACED;
    let mut bad = 0u32;
    for (q, o) in text.as_chunks::<4>().0.iter().zip(out.as_chunks_mut::<3>().0) {
        let [a, b, c, d] = *q;
        let v = t0[usize::from(a)] | t1[usize::from(b)] | t2[usize::from(c)] | t3[usize::from(d)];
        bad |= v;
        let [_, x, y, z] = v.to_be_bytes();
        *o = [x, y, z];
    }
    bad >> 24 == 0
}

pub(crate) fn base64_decode(text: &str, out: &mut Vec<u8>) -> Result<(), Base64Error> {
    base64_decode_bytes(text.as_bytes(), out)
}

/// [`base64_decode`] of text not known to be UTF-8: any byte that is not
/// a base64 character is one, wherever it is.
pub(crate) fn base64_decode_bytes(bytes: &[u8], out: &mut Vec<u8>) -> Result<(), Base64Error> {
    if !bytes.len().is_multiple_of(4) {
        return Err(Base64Error::Length(bytes.len()));
    }
    out.clear();
    let quads = bytes.len() / 4;
    // Every quad but the last has no padding: a table lookup per
    // character, the bad ones noticed once at the end (a swath's point
    // data is most of a log, so this loop is most of reading one).
    let head = quads.saturating_sub(1);
    out.resize(head * 3, 0);
    let mut bad = 0u8;
    for (q, o) in bytes.chunks_exact(4).take(head).zip(out.chunks_exact_mut(3)) {
        if let ([a, b, c, d], [x, y, z]) = (q, o) {
            let [a, b, c, d] = [a, b, c, d].map(|c| DECODE[*c as usize]);
            bad |= a | b | c | d;
            let v = u32::from(a) << 18 | u32::from(b) << 12 | u32::from(c) << 6 | u32::from(d);
            let [_, p, q, r] = v.to_be_bytes();
            (*x, *y, *z) = (p, q, r);
        }
    }
    if bad & 0x80 != 0 {
        let at = bytes.iter().take(head * 4).position(|c| DECODE[*c as usize] == INVALID);
        return Err(Base64Error::Character(at.unwrap_or(0)));
    }
    let Some(q) = bytes.chunks_exact(4).nth(head) else { return Ok(()) };
    let i = head;
    let pad = q.iter().rev().take_while(|&&c| c == b'=').count();
    if pad > 2 {
        return Err(Base64Error::Padding(i * 4));
    }
    let mut v = 0u32;
    for (j, &c) in q.iter().enumerate() {
        let d = if j >= 4 - pad { 0 } else { DECODE[c as usize] };
        if d == INVALID {
            return Err(Base64Error::Character(i * 4 + j));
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
    fn whole_quads_decode_as_the_general_decoder_does() {
        let data: Vec<u8> = (0..=255u8).cycle().take(3 * 200).collect();
        let mut text = String::new();
        base64_encode(&data, &mut text);
        let mut out = vec![0; data.len()];
        assert!(base64_decode_quads(text.as_bytes(), &mut out));
        assert_eq!(out, data);
        for bad in [b'=', b'*', b'"', 0x80, 0xff] {
            let mut t = text.clone().into_bytes();
            if let Some(c) = t.get_mut(401) {
                *c = bad;
            }
            assert!(!base64_decode_quads(&t, &mut out), "{bad}");
        }
    }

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
        assert_eq!(base64_decode("Zm=vYmFy", &mut out), Err(Base64Error::Character(2)));
        assert_eq!(base64_decode("Z!9vYmFy", &mut out), Err(Base64Error::Character(1)));
        assert_eq!(base64_decode("Zm9vY===", &mut out), Err(Base64Error::Padding(4)));
        assert_eq!(base64_decode("Zm9vYm==", &mut out), Ok(()));
        assert_eq!(out, b"foob");
        assert_eq!(base64_decode("Zm9v====", &mut out), Err(Base64Error::Padding(4)));
    }
}
