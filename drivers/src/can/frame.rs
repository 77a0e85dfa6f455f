//! The classic `struct can_frame`: wire form, candump log form.

use serde::Serialize;

/// Extended (29-bit) frame format flag in `can_id`.
pub const CAN_EFF_FLAG: u32 = 0x8000_0000;
/// Remote transmission request flag.
pub const CAN_RTR_FLAG: u32 = 0x4000_0000;
/// Error frame flag.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
pub const CAN_SFF_MASK: u32 = 0x0000_07FF;
pub const CAN_EFF_MASK: u32 = 0x1FFF_FFFF;
/// `sizeof(struct can_frame)`.
pub const CAN_FRAME_LEN: usize = 16;

/// One classic CAN frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct CanFrame {
    /// 11- or 29-bit identifier, flags stripped.
    pub id: u32,
    pub extended: bool,
    pub remote: bool,
    pub error: bool,
    /// Payload length, 0..=8.
    pub len: u8,
    pub data: [u8; 8],
}

/// Bytes that are not a classic `struct can_frame`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CanFrameError {
    #[error("CAN frame is {got} bytes, expected 16 (a CAN FD frame is 72)")]
    WrongSize { got: usize },
    #[error("CAN frame length {len} exceeds 8")]
    BadLength { len: u8 },
    #[error("CAN id {id:#x} does not fit in {bits} bits")]
    BadId { id: u32, bits: u8 },
}

impl CanFrame {
    /// A data frame with `payload` (at most 8 bytes).
    pub fn data_frame(id: u32, extended: bool, payload: &[u8]) -> Result<Self, CanFrameError> {
        let (mask, bits) = if extended { (CAN_EFF_MASK, 29) } else { (CAN_SFF_MASK, 11) };
        if id & !mask != 0 {
            return Err(CanFrameError::BadId { id, bits });
        }
        let len = u8::try_from(payload.len()).unwrap_or(u8::MAX);
        let mut data = [0u8; 8];
        data.get_mut(..payload.len())
            .ok_or(CanFrameError::BadLength { len })?
            .copy_from_slice(payload);
        Ok(Self { id, extended, remote: false, error: false, len, data })
    }

    /// Parses `struct can_frame` as a SocketCAN raw socket delivers it
    /// (`can_id` in host byte order, `len`, 3 pad bytes, 8 data bytes).
    pub fn from_wire(bytes: &[u8]) -> Result<Self, CanFrameError> {
        let wire: &[u8; CAN_FRAME_LEN] =
            bytes.try_into().map_err(|_| CanFrameError::WrongSize { got: bytes.len() })?;
        let [i0, i1, i2, i3, len, _, _, _, d @ ..] = *wire;
        let raw = u32::from_ne_bytes([i0, i1, i2, i3]);
        if len > 8 {
            return Err(CanFrameError::BadLength { len });
        }
        let extended = raw & CAN_EFF_FLAG != 0;
        Ok(Self {
            id: raw & if extended { CAN_EFF_MASK } else { CAN_SFF_MASK },
            extended,
            remote: raw & CAN_RTR_FLAG != 0,
            error: raw & CAN_ERR_FLAG != 0,
            len,
            data: d,
        })
    }

    /// The 16 wire bytes (host byte order, as a raw socket writes them).
    pub fn to_wire(&self) -> [u8; CAN_FRAME_LEN] {
        let mut raw = self.id;
        if self.extended {
            raw |= CAN_EFF_FLAG;
        }
        if self.remote {
            raw |= CAN_RTR_FLAG;
        }
        if self.error {
            raw |= CAN_ERR_FLAG;
        }
        let mut out = [0u8; CAN_FRAME_LEN];
        let (head, data) = out.split_at_mut(8);
        head[..4].copy_from_slice(&raw.to_ne_bytes());
        head[4] = self.len;
        data.copy_from_slice(&self.data);
        out
    }

    /// One line in candump's log format (`candump -l`/`-L`), the form
    /// [`parse_candump_line`](super::parse_candump_line) reads back: `(sec.usec) iface ID#DATA`.
    /// candump keeps microseconds, so `time_ns` is truncated to them.
    pub fn to_candump_log(&self, time_ns: i64, interface: &str) -> String {
        use std::fmt::Write;
        let sign = if time_ns < 0 { "-" } else { "" };
        let abs = time_ns.unsigned_abs();
        let mut line = format!(
            "({sign}{}.{:06}) {interface} ",
            abs / 1_000_000_000,
            abs % 1_000_000_000 / 1000
        );
        if self.extended || self.error {
            let flag = if self.error { CAN_ERR_FLAG } else { 0 };
            let _ = write!(line, "{:08X}#", self.id | flag);
        } else {
            let _ = write!(line, "{:03X}#", self.id);
        }
        if self.remote {
            line.push('R');
            if self.len > 0 {
                let _ = write!(line, "{}", self.len);
            }
        } else {
            for b in self.payload() {
                let _ = write!(line, "{b:02X}");
            }
        }
        line
    }

    /// The valid payload bytes.
    pub fn payload(&self) -> &[u8] {
        self.data.get(..usize::from(self.len)).unwrap_or(&self.data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_round_trip_keeps_flags_and_data() {
        let mut f = CanFrame::data_frame(0x1234_5678, true, &[1, 2, 3]).unwrap();
        f.remote = true;
        let back = CanFrame::from_wire(&f.to_wire()).unwrap();
        assert_eq!(back, f);
        assert_eq!(back.payload(), &[1, 2, 3]);
    }

    #[test]
    fn wire_rejects_wrong_size_and_length() {
        assert_eq!(CanFrame::from_wire(&[0; 15]), Err(CanFrameError::WrongSize { got: 15 }));
        let mut w = [0u8; 16];
        w[4] = 9;
        assert_eq!(CanFrame::from_wire(&w), Err(CanFrameError::BadLength { len: 9 }));
    }
}
