//! Swaths as `foxglove.PointCloud`: one packed point per sounding, the
//! exact swath header beside Foxglove's fields.

use super::base64::{base64_decode_bytes, base64_decode_quads, base64_encode};
use super::error::DecodeError;
use super::exact::{ExactPose, Pose, Quaternion, Time, Vector3, finite_or_zero, utm_frame};
use seafuse_core::sounding::{Flags, Sounding, Swath, VehiclePose};
use serde::{Deserialize, Serialize};

/// Foxglove `NumericType`.
pub(crate) const UINT8: u8 = 1;
pub(crate) const UINT16: u8 = 3;
pub(crate) const UINT32: u8 = 5;
pub(crate) const FLOAT32: u8 = 7;
pub(crate) const FLOAT64: u8 = 8;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct PackedField<'a> {
    pub name: &'a str,
    pub offset: u32,
    #[serde(rename = "type")]
    pub kind: u8,
}

/// Bytes per sounding in a swath's point data.
pub const POINT_STRIDE: usize = 68;

/// The packed layout of one sounding. `x, y, z` are metres east, north and
/// up of the vehicle (f32, for display); `easting, northing, depth` are the
/// exact f64 values; the rest are the sounding's own fields.
pub(crate) const POINT_FIELDS: [PackedField<'static>; 15] = [
    PackedField { name: "x", offset: 0, kind: FLOAT32 },
    PackedField { name: "y", offset: 4, kind: FLOAT32 },
    PackedField { name: "z", offset: 8, kind: FLOAT32 },
    PackedField { name: "easting", offset: 12, kind: FLOAT64 },
    PackedField { name: "northing", offset: 20, kind: FLOAT64 },
    PackedField { name: "depth", offset: 28, kind: FLOAT64 },
    PackedField { name: "angle", offset: 36, kind: FLOAT32 },
    PackedField { name: "range", offset: 40, kind: FLOAT32 },
    PackedField { name: "across", offset: 44, kind: FLOAT32 },
    PackedField { name: "along", offset: 48, kind: FLOAT32 },
    PackedField { name: "below_sonar", offset: 52, kind: FLOAT32 },
    PackedField { name: "uncertainty", offset: 56, kind: FLOAT32 },
    PackedField { name: "quality", offset: 60, kind: UINT32 },
    PackedField { name: "beam", offset: 64, kind: UINT16 },
    PackedField { name: "flags", offset: 66, kind: UINT16 },
];

/// The exact swath header, beside Foxglove's fields.
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct SwathHeader {
    pub ping: u32,
    pub time_utc_ns: i64,
    pub utm_zone: i8,
    pub vehicle: ExactPose,
}

#[derive(Serialize)]
struct PointCloudOut<'a> {
    timestamp: Time,
    frame_id: &'a str,
    pose: Pose,
    point_stride: u32,
    fields: &'static [PackedField<'static>],
    data: &'a str,
    seafuse_swath: SwathHeader,
}

#[derive(Deserialize)]
struct PointCloudIn<'a> {
    point_stride: u32,
    #[serde(borrow)]
    fields: Vec<PackedField<'a>>,
    /// As bytes, not text: the base64 decoder checks every character, so
    /// the JSON reader need not check this, most of a log, as UTF-8 first.
    #[serde(borrow)]
    data: std::borrow::Cow<'a, [u8]>,
    seafuse_swath: SwathHeader,
}

/// Reusable buffers so a swath is encoded without fresh allocations once
/// they have grown to the largest ping.
#[derive(Debug, Default)]
pub(crate) struct SwathEncoder {
    points: Vec<u8>,
    base64: String,
    frame: String,
}

impl SwathEncoder {
    /// Appends the swath's JSON message to `out` (cleared first).
    pub fn encode(&mut self, swath: &Swath, out: &mut Vec<u8>) -> Result<(), serde_json::Error> {
        let p = &swath.pose;
        self.points.clear();
        self.points.reserve(swath.soundings.len() * POINT_STRIDE);
        for s in &swath.soundings {
            let x = (s.easting - p.easting) as f32;
            let y = (s.northing - p.northing) as f32;
            let z = (p.depth - s.depth) as f32;
            for v in [x, y, z] {
                self.points.extend_from_slice(&v.to_le_bytes());
            }
            for v in [s.easting, s.northing, s.depth] {
                self.points.extend_from_slice(&v.to_le_bytes());
            }
            for v in [s.angle, s.range, s.across, s.along, s.below_sonar, s.uncertainty] {
                self.points.extend_from_slice(&v.to_le_bytes());
            }
            self.points.extend_from_slice(&s.quality.to_le_bytes());
            self.points.extend_from_slice(&s.beam.to_le_bytes());
            self.points.extend_from_slice(&s.flags.0.to_le_bytes());
        }
        base64_encode(&self.points, &mut self.base64);
        utm_frame(swath.utm_zone, &mut self.frame);
        let msg = PointCloudOut {
            timestamp: Time::from_ns(swath.time_utc_ns),
            frame_id: &self.frame,
            pose: Pose {
                position: Vector3 {
                    x: finite_or_zero(p.easting),
                    y: finite_or_zero(p.northing),
                    z: finite_or_zero(-p.depth),
                },
                orientation: Quaternion::IDENTITY,
            },
            point_stride: POINT_STRIDE as u32,
            fields: &POINT_FIELDS,
            data: &self.base64,
            seafuse_swath: SwathHeader {
                ping: swath.ping,
                time_utc_ns: swath.time_utc_ns,
                utm_zone: swath.utm_zone,
                vehicle: ExactPose::from(p),
            },
        };
        out.clear();
        serde_json::to_writer(&mut *out, &msg)
    }
}

/// What a swath message says of itself without its points decoded: enough
/// to count a log's soundings and check its zone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SwathCount {
    pub ping: u32,
    pub time_utc_ns: i64,
    pub utm_zone: i8,
    pub soundings: usize,
}

/// A swath message's header and point count, its point data not decoded:
/// the count follows from the data's length. The layout and that length
/// are checked as [`decode_swath`] checks them; the characters are not,
/// not even as UTF-8 (the data is read as bytes): a control character in
/// the text is found by [`decode_swath`], as a bad base64 character.
pub fn swath_count(data: &[u8]) -> Result<SwathCount, DecodeError> {
    let msg: PointCloudIn<'_> = serde_json::from_slice(data)?;
    check_layout(&msg)?;
    let text = &*msg.data;
    if !text.len().is_multiple_of(4) {
        return Err(DecodeError::PointData(super::base64::Base64Error::Length(text.len())));
    }
    let len = point_bytes(text);
    if !len.is_multiple_of(POINT_STRIDE) {
        return Err(DecodeError::PointDataLength { bytes: len, stride: POINT_STRIDE });
    }
    let h = &msg.seafuse_swath;
    Ok(SwathCount {
        ping: h.ping,
        time_utc_ns: h.time_utc_ns,
        utm_zone: h.utm_zone,
        soundings: len / POINT_STRIDE,
    })
}

fn check_layout(msg: &PointCloudIn<'_>) -> Result<(), DecodeError> {
    if msg.point_stride as usize != POINT_STRIDE {
        return Err(DecodeError::PointStride { stride: msg.point_stride, expected: POINT_STRIDE });
    }
    if msg.fields[..] != POINT_FIELDS[..] {
        return Err(DecodeError::PointFields);
    }
    Ok(())
}

/// The bytes that base64 text of a length divisible by 4 decodes to.
fn point_bytes(text: &[u8]) -> usize {
    let pad = text.iter().rev().take_while(|&&c| c == b'=').count().min(2);
    (text.len() / 4 * 3).saturating_sub(pad)
}

/// Reads a swath message (`foxglove.PointCloud` JSON as seafuse writes it)
/// back into the exact [`Swath`] that was written.
pub fn decode_swath(data: &[u8]) -> Result<Swath, DecodeError> {
    let msg: PointCloudIn<'_> = serde_json::from_slice(data)?;
    check_layout(&msg)?;
    // The point count follows from the data's length, which is checked
    // whole before anything is decoded into a buffer of that size.
    let text = &*msg.data;
    let len = point_bytes(text);
    if text.len().is_multiple_of(4) && !len.is_multiple_of(POINT_STRIDE) {
        return Err(DecodeError::PointDataLength { bytes: len, stride: POINT_STRIDE });
    }
    let h = &msg.seafuse_swath;
    let soundings = match decode_points(h.ping, text, len) {
        Some(s) => s,
        None => decode_points_checked(h.ping, text)?,
    };
    Ok(Swath {
        ping: h.ping,
        time_utc_ns: h.time_utc_ns,
        pose: VehiclePose::from(&h.vehicle),
        utm_zone: h.utm_zone,
        soundings,
    })
}

/// Three points are 204 bytes, 68 whole base64 quads without padding.
const GROUP_POINTS: usize = 3;
const GROUP_BYTES: usize = GROUP_POINTS * POINT_STRIDE;
const GROUP_TEXT: usize = GROUP_BYTES / 3 * 4;

/// The points of well-formed base64 text of `len` bytes, decoded three at
/// a time through a buffer on the stack (the tail through
/// [`base64_decode_bytes`]); `None` at anything else, which
/// [`decode_points_checked`] then names exactly as it always has.
fn decode_points(ping: u32, text: &[u8], len: usize) -> Option<Vec<Sounding>> {
    // A length that is not whole quads is an error: named by the general path,
    // before anything is sized by it.
    if !text.len().is_multiple_of(4) {
        return None;
    }
    let (groups, tail) = text.as_chunks::<GROUP_TEXT>();
    let mut soundings = Vec::with_capacity(len / POINT_STRIDE);
    let mut buf = [0u8; GROUP_BYTES];
    for g in groups {
        if !base64_decode_quads(g, &mut buf) {
            return None;
        }
        soundings
            .extend(buf.as_chunks::<POINT_STRIDE>().0.iter().map(|b| decode_sounding(ping, b)));
    }
    let mut rest = Vec::new();
    // The tail is whole quads (the length is a multiple of 4), the last of
    // the text's among them when there is one, padding and all.
    base64_decode_bytes(tail, &mut rest).ok()?;
    let (points, partial) = rest.as_chunks::<POINT_STRIDE>();
    if !partial.is_empty() || soundings.len() + points.len() != len / POINT_STRIDE {
        return None;
    }
    soundings.extend(points.iter().map(|b| decode_sounding(ping, b)));
    Some(soundings)
}

/// The points of any text, or why they do not decode: the whole text
/// through [`base64_decode_bytes`], so an error's offset counts from its start.
fn decode_points_checked(ping: u32, text: &[u8]) -> Result<Vec<Sounding>, DecodeError> {
    let mut bytes = Vec::new();
    base64_decode_bytes(text, &mut bytes)?;
    if bytes.len() % POINT_STRIDE != 0 {
        return Err(DecodeError::PointDataLength { bytes: bytes.len(), stride: POINT_STRIDE });
    }
    // Whole points only (checked above), each a fixed-size array, so the
    // fields are read without a bounds check each.
    let (points, rest) = bytes.as_chunks::<POINT_STRIDE>();
    if !rest.is_empty() {
        return Err(DecodeError::TruncatedSounding);
    }
    Ok(points.iter().map(|b| decode_sounding(ping, b)).collect())
}

fn decode_sounding(ping: u32, b: &[u8; POINT_STRIDE]) -> Sounding {
    let f64_at = |o| f64::from_le_bytes(field(b, o));
    let f32_at = |o| f32::from_le_bytes(field(b, o));
    let u16_at = |o| u16::from_le_bytes(field(b, o));
    Sounding {
        ping,
        beam: u16_at(64),
        easting: f64_at(12),
        northing: f64_at(20),
        depth: f64_at(28),
        angle: f32_at(36),
        range: f32_at(40),
        across: f32_at(44),
        along: f32_at(48),
        below_sonar: f32_at(52),
        uncertainty: f32_at(56),
        quality: u32::from_le_bytes(field(b, 60)),
        flags: Flags(u16_at(66)),
    }
}

/// The `N` bytes at `offset` of a point. Every offset used is a constant
/// inside the point, so once inlined the check folds away.
#[inline(always)]
fn field<const N: usize>(b: &[u8; POINT_STRIDE], offset: usize) -> [u8; N] {
    b.get(offset..offset + N).and_then(|s| s.try_into().ok()).unwrap_or([0; N])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode::Base64Error;

    fn swath(n: usize) -> Swath {
        let soundings = (0..n)
            .map(|i| {
                let f = i as f64;
                Sounding {
                    ping: 9,
                    beam: i as u16,
                    easting: 500_000.0 + f * 0.37,
                    northing: 6_000_000.0 - f,
                    depth: 30.0 + f / 7.0,
                    angle: 0.01 * i as f32,
                    range: 20.0 + i as f32,
                    across: -(i as f32),
                    along: 0.5,
                    below_sonar: 19.0,
                    uncertainty: 0.05,
                    quality: i as u32 * 3,
                    flags: Flags(i as u16 & 7),
                }
            })
            .collect();
        Swath { ping: 9, time_utc_ns: 1, pose: VehiclePose::default(), utm_zone: 33, soundings }
    }

    /// The message with the point data's character `at` made `c`.
    fn with_data_char(msg: &[u8], at: usize, c: u8) -> Vec<u8> {
        let key = b"\"data\":\"";
        let start = msg.windows(key.len()).position(|w| w == key).unwrap() + key.len();
        let mut m = msg.to_vec();
        m[start + at] = c;
        m
    }

    #[test]
    fn every_count_of_points_and_every_bad_character_decodes_as_one_text() {
        let mut enc = SwathEncoder::default();
        for n in 0..3 * GROUP_POINTS + 3 {
            let s = swath(n);
            let mut msg = Vec::new();
            enc.encode(&s, &mut msg).unwrap();
            assert_eq!(decode_swath(&msg).unwrap(), s, "{n} points");
            // Well-formed text takes the fast path, not the general one.
            let text = msg.split(|&b| b == b'"').skip_while(|&f| f != b"data").nth(2).unwrap();
            assert!(decode_points(9, text, point_bytes(text)).is_some(), "{n} points");
            let chars = (n * POINT_STRIDE).div_ceil(3) * 4;
            // The first group's ends, the next's start, and the quad
            // before the last (never padding).
            for at in [0, GROUP_TEXT - 1, GROUP_TEXT, chars.saturating_sub(5)] {
                if at >= chars {
                    continue;
                }
                let e = decode_swath(&with_data_char(&msg, at, b'*')).unwrap_err();
                assert!(
                    matches!(e, DecodeError::PointData(Base64Error::Character(c)) if c == at),
                    "{n} points, at {at}: {e}"
                );
            }
        }
    }
}
