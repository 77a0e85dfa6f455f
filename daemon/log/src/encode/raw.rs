//! Raw bytes as protobuf `seafuse.RawBytes { bytes data = 1; uint64
//! rx_mono_ns = 2; }`: the sensor bytes sit contiguous and untouched after
//! a 2-6 byte prefix.

use std::sync::LazyLock;

/// Why a `seafuse.RawBytes` message does not decode. Offsets count bytes
/// from the message's start.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RawError {
    #[error("truncated protobuf key at byte {at}")]
    Key { at: usize },
    #[error("field {field}: truncated length at byte {at}")]
    Length { field: u64, at: usize },
    #[error("field 1 (data) claims {len} bytes at byte {at}, but only {remaining} follow")]
    DataPastEnd { at: usize, len: u64, remaining: usize },
    #[error("field 2 (rx_mono_ns): truncated varint at byte {at}")]
    RxMono { at: usize },
    #[error("field {field}: truncated varint at byte {at}")]
    Varint { field: u64, at: usize },
    #[error("field {field} claims {len} bytes at byte {at}, but only {remaining} follow")]
    FieldPastEnd { field: u64, at: usize, len: u64, remaining: usize },
    /// A fixed-width (8 or 4 byte) field the message ends inside.
    #[error("field {field}: truncated fixed-width value at byte {at}")]
    Fixed { field: u64, at: usize },
    #[error("protobuf field {field} with wire type {wire_type}")]
    WireType { field: u64, wire_type: u64 },
}

/// Appends a protobuf varint.
fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// Reads a protobuf varint at `*pos`, advancing it.
fn get_varint(data: &[u8], pos: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let b = *data.get(*pos)?;
        *pos += 1;
        v |= u64::from(b & 0x7f) << shift;
        if b & 0x80 == 0 {
            return Some(v);
        }
    }
    None
}

fn put_len_field(out: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    put_varint(out, u64::from(field << 3 | 2));
    put_varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

fn put_varint_field(out: &mut Vec<u8>, field: u32, v: u64) {
    put_varint(out, u64::from(field << 3));
    put_varint(out, v);
}

/// The protobuf prefix written before the raw bytes (tag and length of
/// field 1); the suffix (field 2) follows them.
pub(crate) fn raw_prefix(len: usize, out: &mut Vec<u8>) {
    out.clear();
    put_varint(out, 1 << 3 | 2);
    put_varint(out, len as u64);
}

pub(crate) fn raw_suffix(rx_mono_ns: Option<u64>, out: &mut Vec<u8>) {
    if let Some(m) = rx_mono_ns.filter(|&m| m != 0) {
        put_varint_field(out, 2, m);
    }
}

/// Splits a `seafuse.RawBytes` message into the sensor bytes and the
/// monotonic receive time. Unknown fields are skipped, as protobuf allows.
/// Every length is checked against what is left of `data`; nothing is
/// allocated (the bytes are borrowed).
pub fn decode_raw(data: &[u8]) -> Result<(&[u8], Option<u64>), RawError> {
    let mut pos = 0;
    let mut bytes: &[u8] = &[];
    let mut mono = None;
    // The end of a length-delimited field at `pos` claiming `len` bytes.
    let past = |pos: usize, len: u64| {
        usize::try_from(len).ok().and_then(|l| pos.checked_add(l)).filter(|&e| e <= data.len())
    };
    while pos < data.len() {
        let at = pos;
        let key = get_varint(data, &mut pos).ok_or(RawError::Key { at })?;
        let (field, wire_type) = (key >> 3, key & 7);
        match (field, wire_type) {
            (1, 2) => {
                let len = get_varint(data, &mut pos).ok_or(RawError::Length { field, at })?;
                let remaining = data.len().saturating_sub(pos);
                let end = past(pos, len).ok_or(RawError::DataPastEnd { at, len, remaining })?;
                bytes = data.get(pos..end).ok_or(RawError::DataPastEnd { at, len, remaining })?;
                pos = end;
            }
            (2, 0) => mono = Some(get_varint(data, &mut pos).ok_or(RawError::RxMono { at })?),
            (_, 0) => {
                get_varint(data, &mut pos).ok_or(RawError::Varint { field, at })?;
            }
            (_, 2) => {
                let len = get_varint(data, &mut pos).ok_or(RawError::Length { field, at })?;
                let remaining = data.len().saturating_sub(pos);
                pos = past(pos, len).ok_or(RawError::FieldPastEnd { field, at, len, remaining })?;
            }
            (_, 1) => pos = past(pos, 8).ok_or(RawError::Fixed { field, at })?,
            (_, 5) => pos = past(pos, 4).ok_or(RawError::Fixed { field, at })?,
            _ => return Err(RawError::WireType { field, wire_type }),
        }
    }
    Ok((bytes, mono))
}

/// The raw channels' schema, built once.
pub(crate) static RAW_SCHEMA: LazyLock<Vec<u8>> = LazyLock::new(raw_schema);

/// `FileDescriptorSet` for `seafuse/raw.proto`:
/// `syntax = "proto3"; package seafuse; message RawBytes { bytes data = 1; uint64 rx_mono_ns = 2; }`
fn raw_schema() -> Vec<u8> {
    const LABEL_OPTIONAL: u64 = 1;
    const TYPE_UINT64: u64 = 4;
    const TYPE_BYTES: u64 = 12;
    let field = |name: &str, number: u64, kind: u64, json: &str| {
        let mut f = Vec::new();
        put_len_field(&mut f, 1, name.as_bytes());
        put_varint_field(&mut f, 3, number);
        put_varint_field(&mut f, 4, LABEL_OPTIONAL);
        put_varint_field(&mut f, 5, kind);
        put_len_field(&mut f, 10, json.as_bytes());
        f
    };
    let mut message = Vec::new();
    put_len_field(&mut message, 1, b"RawBytes");
    put_len_field(&mut message, 2, &field("data", 1, TYPE_BYTES, "data"));
    put_len_field(&mut message, 2, &field("rx_mono_ns", 2, TYPE_UINT64, "rxMonoNs"));
    let mut file = Vec::new();
    put_len_field(&mut file, 1, b"seafuse/raw.proto");
    put_len_field(&mut file, 2, b"seafuse");
    put_len_field(&mut file, 4, &message);
    put_len_field(&mut file, 12, b"proto3");
    let mut set = Vec::new();
    put_len_field(&mut set, 1, &file);
    set
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_framing_round_trips() {
        let payload = vec![7u8; 300];
        let mut msg = Vec::new();
        raw_prefix(payload.len(), &mut msg);
        msg.extend_from_slice(&payload);
        raw_suffix(Some(123_456_789), &mut msg);
        let (bytes, mono) = decode_raw(&msg).unwrap();
        assert_eq!(bytes, &payload[..]);
        assert_eq!(mono, Some(123_456_789));
        // Truncated inside the bytes: an error, not a panic.
        assert_eq!(
            decode_raw(&msg[..100]),
            Err(RawError::DataPastEnd { at: 0, len: 300, remaining: 97 })
        );
    }
}
