//! Frames to named signals through the config's table (pure, no I/O).

use super::{CAN_EFF_MASK, CAN_FRAME_LEN, CAN_SFF_MASK, CanFrame};
use seafuse_config::{CanConfig, CanSignalConfig, Endianness};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;

/// A decoded vehicle signal.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CanSignalValue {
    #[serde(serialize_with = "as_str")]
    pub name: Arc<str>,
    pub value: f64,
    #[serde(serialize_with = "as_str")]
    pub unit: Arc<str>,
    /// The frame it came from.
    pub id: u32,
}

fn as_str<S: serde::Serializer>(s: &Arc<str>, ser: S) -> Result<S::Ok, S::Error> {
    ser.serialize_str(s)
}

#[derive(Debug, Clone)]
struct Signal {
    name: Arc<str>,
    unit: Arc<str>,
    start: usize,
    length: usize,
    scale: f64,
    offset: f64,
    signed: bool,
    big_endian: bool,
}

impl Signal {
    fn decode(&self, payload: &[u8]) -> Option<f64> {
        let bytes = payload.get(self.start..self.start.checked_add(self.length)?)?;
        let mut raw: u64 = 0;
        if self.big_endian {
            for &b in bytes {
                raw = (raw << 8) | u64::from(b);
            }
        } else {
            for &b in bytes.iter().rev() {
                raw = (raw << 8) | u64::from(b);
            }
        }
        let bits = u32::try_from(self.length * 8).ok()?;
        let value = if self.signed {
            // Sign-extend from `bits` by shifting the sign bit to bit 63.
            let shift = 64 - bits;
            (((raw << shift) as i64) >> shift) as f64
        } else {
            raw as f64
        };
        Some(value * self.scale + self.offset)
    }
}

/// The config's signal table is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CanTableError {
    #[error("sensors.can.signals[{index}] ({name}): {reason}")]
    Signal { index: usize, name: String, reason: String },
}

/// Why a frame produced no values.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CanDecodeError {
    #[error("no signals configured for CAN id {id:#x}{}", if *.extended { " (extended)" } else { "" })]
    UnknownId { id: u32, extended: bool },
    #[error("CAN id {id:#x}: remote frame carries no data")]
    Remote { id: u32 },
    #[error("CAN error frame (class {id:#x})")]
    ErrorFrame { id: u32 },
    #[error("CAN id {id:#x}: signal {signal} needs bytes {start}..{end} but the frame has {len}")]
    Short { id: u32, signal: String, start: usize, end: usize, len: u8 },
}

/// id -> signals, built once from [`CanConfig`]; decoding is pure.
#[derive(Debug, Clone, Default)]
pub struct CanSignalTable {
    // BTreeMap: decoded values come out in a deterministic order.
    by_id: BTreeMap<(bool, u32), Vec<Signal>>,
}

impl CanSignalTable {
    pub fn from_config(config: &CanConfig) -> Result<Self, CanTableError> {
        let mut by_id: BTreeMap<(bool, u32), Vec<Signal>> = BTreeMap::new();
        for (index, s) in config.signals.iter().enumerate() {
            let signal = Self::signal(s).map_err(|reason| CanTableError::Signal {
                index,
                name: s.name.clone(),
                reason,
            })?;
            by_id.entry((s.extended, s.id)).or_default().push(signal);
        }
        Ok(Self { by_id })
    }

    fn signal(s: &CanSignalConfig) -> Result<Signal, String> {
        let mask = if s.extended { CAN_EFF_MASK } else { CAN_SFF_MASK };
        if s.id & !mask != 0 {
            return Err(format!(
                "id {:#x} does not fit in {} bits",
                s.id,
                if s.extended { 29 } else { 11 }
            ));
        }
        if !matches!(s.length, 1 | 2 | 4 | 8) {
            return Err(format!("length {} is not 1, 2, 4 or 8", s.length));
        }
        if usize::from(s.start_byte) + usize::from(s.length) > 8 {
            return Err(format!(
                "bytes {}..{} run past the 8-byte payload",
                s.start_byte,
                s.start_byte + s.length
            ));
        }
        if !(s.scale.is_finite() && s.scale != 0.0 && s.offset.is_finite()) {
            return Err(format!(
                "scale {} / offset {} must be finite, scale non-zero",
                s.scale, s.offset
            ));
        }
        Ok(Signal {
            name: s.name.as_str().into(),
            unit: s.unit.as_str().into(),
            start: usize::from(s.start_byte),
            length: usize::from(s.length),
            scale: s.scale,
            offset: s.offset,
            signed: s.signed,
            big_endian: s.endianness == Endianness::Big,
        })
    }

    /// Number of configured ids.
    pub fn ids(&self) -> usize {
        self.by_id.len()
    }

    /// All signals of `frame`, in config order. A frame too short for any
    /// configured signal is rejected whole: a length mismatch means the
    /// table and the bus disagree, and half a frame's values would mislead.
    pub fn decode(&self, frame: &CanFrame) -> Result<Vec<CanSignalValue>, CanDecodeError> {
        let mut out = Vec::new();
        self.decode_into(frame, &mut out)?;
        Ok(out)
    }

    /// [`Self::decode`] appending to `out` (no allocation per frame); on
    /// error nothing is appended. Returns the number of values.
    pub fn decode_into(
        &self,
        frame: &CanFrame,
        out: &mut Vec<CanSignalValue>,
    ) -> Result<usize, CanDecodeError> {
        if frame.error {
            return Err(CanDecodeError::ErrorFrame { id: frame.id });
        }
        let signals = self
            .by_id
            .get(&(frame.extended, frame.id))
            .ok_or(CanDecodeError::UnknownId { id: frame.id, extended: frame.extended })?;
        if frame.remote {
            return Err(CanDecodeError::Remote { id: frame.id });
        }
        let payload = frame.payload();
        if let Some(s) = signals.iter().find(|s| s.start + s.length > payload.len()) {
            return Err(CanDecodeError::Short {
                id: frame.id,
                signal: s.name.to_string(),
                start: s.start,
                end: s.start + s.length,
                len: frame.len,
            });
        }
        let before = out.len();
        out.extend(signals.iter().filter_map(|s| {
            Some(CanSignalValue {
                name: s.name.clone(),
                value: s.decode(payload)?,
                unit: s.unit.clone(),
                id: frame.id,
            })
        }));
        Ok(out.len() - before)
    }
}

/// What a [`CanDecoder`] has seen, for health.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct CanDecodeCounts {
    pub frames: u64,
    pub decoded_frames: u64,
    pub values: u64,
    pub unknown_id: u64,
    pub short: u64,
    pub remote: u64,
    pub error_frames: u64,
    /// Trailing bytes of a raw chunk that were not a whole 16-byte frame.
    pub skipped_bytes: u64,
}

/// A [`CanSignalTable`] plus counters: what the pipeline runs on raw CAN chunks.
#[derive(Debug, Clone)]
pub struct CanDecoder {
    table: CanSignalTable,
    counts: CanDecodeCounts,
}

impl CanDecoder {
    pub fn new(table: CanSignalTable) -> Self {
        Self { table, counts: CanDecodeCounts::default() }
    }

    pub fn counts(&self) -> CanDecodeCounts {
        self.counts
    }

    /// Decodes one frame; failures are counted, not returned.
    pub fn decode_frame(&mut self, frame: &CanFrame, out: &mut Vec<CanSignalValue>) {
        self.counts.frames += 1;
        match self.table.decode_into(frame, out) {
            Ok(n) => {
                self.counts.decoded_frames += 1;
                self.counts.values += n as u64;
            }
            Err(CanDecodeError::UnknownId { .. }) => self.counts.unknown_id += 1,
            Err(CanDecodeError::Short { .. }) => self.counts.short += 1,
            Err(CanDecodeError::Remote { .. }) => self.counts.remote += 1,
            Err(CanDecodeError::ErrorFrame { .. }) => self.counts.error_frames += 1,
        }
    }

    /// Decodes a raw chunk from [`CanSource`](super::CanSource) (whole 16-byte frames).
    pub fn decode_chunk(&mut self, bytes: &[u8], out: &mut Vec<CanSignalValue>) {
        let mut frames = bytes.chunks_exact(CAN_FRAME_LEN);
        for wire in frames.by_ref() {
            match CanFrame::from_wire(wire) {
                Ok(frame) => self.decode_frame(&frame, out),
                Err(_) => self.counts.skipped_bytes += CAN_FRAME_LEN as u64,
            }
        }
        self.counts.skipped_bytes += frames.remainder().len() as u64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signal(name: &str, id: u32, start: u8, length: u8) -> CanSignalConfig {
        CanSignalConfig {
            name: name.into(),
            id,
            extended: false,
            start_byte: start,
            length,
            scale: 1.0,
            offset: 0.0,
            unit: String::new(),
            signed: false,
            endianness: Endianness::Little,
        }
    }

    fn table(signals: Vec<CanSignalConfig>) -> CanSignalTable {
        CanSignalTable::from_config(&CanConfig { signals, ..CanConfig::default() }).unwrap()
    }

    #[test]
    fn depth_in_centimetres_little_endian_unsigned() {
        let mut depth = signal("depth", 0x120, 0, 2);
        depth.scale = 0.01;
        depth.unit = "m".into();
        let t = table(vec![depth]);
        let f = CanFrame::data_frame(0x120, false, &[0x39, 0x30]).unwrap(); // 12345
        let v = t.decode(&f).unwrap();
        assert_eq!(v.len(), 1);
        assert!((v[0].value - 123.45).abs() < 1e-9);
        assert_eq!(&*v[0].unit, "m");
    }

    #[test]
    fn signed_big_endian_with_offset() {
        let mut pitch = signal("pitch", 0x200, 2, 2);
        pitch.signed = true;
        pitch.endianness = Endianness::Big;
        pitch.scale = 0.1;
        pitch.offset = 1.0;
        let t = table(vec![pitch]);
        // 0xFF38 = -200 big-endian at bytes 2..4.
        let f = CanFrame::data_frame(0x200, false, &[0, 0, 0xFF, 0x38]).unwrap();
        assert!((t.decode(&f).unwrap()[0].value - (-19.0)).abs() < 1e-9);
    }

    #[test]
    fn eight_byte_signed_and_one_byte_signed_extremes() {
        let mut a = signal("a", 0x10, 0, 8);
        a.signed = true;
        let mut b = signal("b", 0x11, 0, 1);
        b.signed = true;
        let t = table(vec![a, b]);
        let f = CanFrame::data_frame(0x10, false, &[0xFF; 8]).unwrap();
        assert_eq!(t.decode(&f).unwrap()[0].value, -1.0);
        let f = CanFrame::data_frame(0x11, false, &[0x80]).unwrap();
        assert_eq!(t.decode(&f).unwrap()[0].value, -128.0);
    }

    #[test]
    fn standard_and_extended_ids_are_different_frames() {
        let mut ext = signal("ext", 0x120, 0, 1);
        ext.extended = true;
        let t = table(vec![signal("std", 0x120, 0, 1), ext]);
        let s = CanFrame::data_frame(0x120, false, &[1]).unwrap();
        let e = CanFrame::data_frame(0x120, true, &[2]).unwrap();
        assert_eq!(&*t.decode(&s).unwrap()[0].name, "std");
        assert_eq!(&*t.decode(&e).unwrap()[0].name, "ext");
    }

    #[test]
    fn short_unknown_remote_and_error_frames_are_rejected_and_counted() {
        let t = table(vec![signal("alt", 0x130, 2, 2)]);
        let short = CanFrame::data_frame(0x130, false, &[1, 2, 3]).unwrap();
        assert!(matches!(t.decode(&short), Err(CanDecodeError::Short { end: 4, len: 3, .. })));
        let mut d = CanDecoder::new(t);
        let mut out = Vec::new();
        d.decode_frame(&short, &mut out);
        d.decode_frame(&CanFrame::data_frame(0x131, false, &[0; 8]).unwrap(), &mut out);
        let mut remote = CanFrame::data_frame(0x130, false, &[]).unwrap();
        remote.remote = true;
        d.decode_frame(&remote, &mut out);
        let mut err = CanFrame::data_frame(0x4, true, &[0; 8]).unwrap();
        err.error = true;
        d.decode_frame(&err, &mut out);
        d.decode_frame(&CanFrame::data_frame(0x130, false, &[0, 0, 5, 0]).unwrap(), &mut out);
        let c = d.counts();
        assert_eq!(
            (c.frames, c.decoded_frames, c.short, c.unknown_id, c.remote, c.error_frames),
            (5, 1, 1, 1, 1, 1)
        );
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].value, 5.0);
    }

    #[test]
    fn decode_chunk_counts_a_torn_tail() {
        let mut d = CanDecoder::new(table(vec![signal("x", 0x1, 0, 1)]));
        let mut bytes = CanFrame::data_frame(0x1, false, &[7]).unwrap().to_wire().to_vec();
        bytes.extend_from_slice(&[0; 5]);
        let mut out = Vec::new();
        d.decode_chunk(&bytes, &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(d.counts().skipped_bytes, 5);
    }

    #[test]
    fn table_rejects_signal_past_payload_naming_it() {
        let cfg = CanConfig { signals: vec![signal("depth", 0x1, 6, 4)], ..CanConfig::default() };
        let e = CanSignalTable::from_config(&cfg).unwrap_err().to_string();
        assert!(e.contains("signals[0]") && e.contains("depth"), "{e}");
    }
}
