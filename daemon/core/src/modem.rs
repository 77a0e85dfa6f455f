//! The compact status summary for the acoustic modem link: 48 bytes, every
//! field fixed-point in a fixed place, so a topside decoder needs no schema.
//!
//! Byte layout (little-endian; "unknown" is the value given):
//!
//! | Offset | Type | Field | Unit | Unknown |
//! |---:|---|---|---|---|
//! | 0 | u8 | magic `0x5A` | | |
//! | 1 | u8 | layout version (1) | | |
//! | 2 | u32 | time of the summary | s since the Unix epoch (UTC) | 0 |
//! | 6 | u8 | health flags, see below | | |
//! | 7 | u8 | registration state: 0 none, 1 searching, 2 tracking, 3 lost | | 0 |
//! | 8 | u32 | pings processed | count | |
//! | 12 | u32 | accepted soundings | count | |
//! | 16 | u16 | accepted / all soundings | ‰ | 0xFFFF |
//! | 18 | u16 | model footprint covered at ≥ N soundings per cell | ‰ | 0xFFFF |
//! | 20 | u16 | largest uncovered patch, area | 0.1 m² | 0xFFFF |
//! | 22 | i16 | its centre, x (model frame) | dm | i16::MIN |
//! | 24 | i16 | its centre, y (model frame) | dm | i16::MIN |
//! | 26 | u16 | registration fitness | ‰ | 0xFFFF |
//! | 28 | u16 | registration inlier RMSE | mm | 0xFFFF |
//! | 30 | i16 ×3 | navigation correction translation x, y, z | mm | i16::MIN |
//! | 36 | u16 | age of the last accepted correction | s | 0xFFFF |
//! | 38 | i16 | mean signed distance of soundings to the model | mm | i16::MIN |
//! | 40 | u16 | cells changed since the photogrammetry survey | count | 0xFFFF |
//! | 42 | u16 | vehicle depth | dm | 0xFFFF |
//! | 44 | u16 | free space for the log | 100 MB | 0xFFFF |
//! | 46 | u16 | CRC-16/CCITT-FALSE of bytes 0..46 | | |
//!
//! Health flags (byte 6): bit 0 logging, bit 1 sonar data arriving, bit 2
//! navigation arriving, bit 3 health degraded, bit 4 health failed, bit 5
//! log files rotated or disk low, bits 6–7 zero.
//!
//! Values out of range saturate at the nearest representable value (not
//! the unknown marker), so a large number still reads as large.

use serde::Serialize;

pub const SIZE: usize = 48;
pub const MAGIC: u8 = 0x5A;
pub const VERSION: u8 = 1;

pub const FLAG_LOGGING: u8 = 1 << 0;
pub const FLAG_SONAR: u8 = 1 << 1;
pub const FLAG_NAV: u8 = 1 << 2;
pub const FLAG_DEGRADED: u8 = 1 << 3;
pub const FLAG_FAILED: u8 = 1 << 4;
pub const FLAG_DISK: u8 = 1 << 5;

/// The summary in wire units (see the module doc); encode/decode are exact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ModemStatus {
    pub time_s: u32,
    pub flags: u8,
    pub registration_state: u8,
    pub pings: u32,
    pub accepted: u32,
    pub accepted_permille: u16,
    pub covered_permille: u16,
    pub gap_area_dm2x10: u16,
    pub gap_centre_dm: [i16; 2],
    pub fitness_permille: u16,
    pub inlier_rmse_mm: u16,
    pub correction_mm: [i16; 3],
    pub correction_age_s: u16,
    pub mean_distance_mm: i16,
    pub changed_cells: u16,
    pub depth_dm: u16,
    pub free_100mb: u16,
}

#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum ModemError {
    #[error("modem status: {0} bytes, expected {SIZE}")]
    Length(usize),
    #[error("modem status: byte 0 is {0:#04x}, not the magic {MAGIC:#04x}")]
    Magic(u8),
    #[error("modem status: layout version {0}, this reader knows {VERSION}")]
    Version(u8),
    #[error("modem status: CRC {got:#06x} at byte 46, computed {want:#06x}")]
    Crc { got: u16, want: u16 },
}

pub const U16_UNKNOWN: u16 = u16::MAX;
pub const I16_UNKNOWN: i16 = i16::MIN;

/// Fixed-point helpers: `None` or NaN is the unknown marker, the rest saturates.
pub fn u16_of(v: Option<f64>, unit: f64) -> u16 {
    match v {
        Some(x) if x.is_finite() => (x / unit).round().clamp(0.0, f64::from(u16::MAX - 1)) as u16,
        _ => U16_UNKNOWN,
    }
}

pub fn i16_of(v: Option<f64>, unit: f64) -> i16 {
    match v {
        Some(x) if x.is_finite() => {
            (x / unit).round().clamp(f64::from(i16::MIN + 1), f64::from(i16::MAX)) as i16
        }
        _ => I16_UNKNOWN,
    }
}

/// Back from wire units; `None` for the unknown marker.
pub fn from_u16(v: u16, unit: f64) -> Option<f64> {
    (v != U16_UNKNOWN).then(|| f64::from(v) * unit)
}

pub fn from_i16(v: i16, unit: f64) -> Option<f64> {
    (v != I16_UNKNOWN).then(|| f64::from(v) * unit)
}

/// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF), what most modem stacks use.
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 { (crc << 1) ^ 0x1021 } else { crc << 1 };
        }
    }
    crc
}

impl ModemStatus {
    /// Every field unknown / zero.
    pub fn unknown(time_s: u32) -> Self {
        ModemStatus {
            time_s,
            flags: 0,
            registration_state: 0,
            pings: 0,
            accepted: 0,
            accepted_permille: U16_UNKNOWN,
            covered_permille: U16_UNKNOWN,
            gap_area_dm2x10: U16_UNKNOWN,
            gap_centre_dm: [I16_UNKNOWN; 2],
            fitness_permille: U16_UNKNOWN,
            inlier_rmse_mm: U16_UNKNOWN,
            correction_mm: [I16_UNKNOWN; 3],
            correction_age_s: U16_UNKNOWN,
            mean_distance_mm: I16_UNKNOWN,
            changed_cells: U16_UNKNOWN,
            depth_dm: U16_UNKNOWN,
            free_100mb: U16_UNKNOWN,
        }
    }

    /// Fills the coverage fields from a summary.
    pub fn set_coverage(&mut self, c: &crate::coverage::CoverageSummary) {
        self.covered_permille = u16_of(Some(c.covered_fraction), 1e-3);
        match &c.largest_gap {
            Some(g) => {
                self.gap_area_dm2x10 = u16_of(Some(g.area_m2), 0.1);
                self.gap_centre_dm =
                    [i16_of(Some(g.centre[0]), 0.1), i16_of(Some(g.centre[1]), 0.1)];
            }
            None => {
                self.gap_area_dm2x10 = 0;
                self.gap_centre_dm = [I16_UNKNOWN; 2];
            }
        }
    }

    /// Fills the change fields; unknown until a fused sounding has been counted.
    pub fn set_change(&mut self, c: &crate::change::ChangeView) {
        self.mean_distance_mm = i16_of(c.mean_distance_m, 1e-3);
        self.changed_cells = u16_of(c.summary.as_ref().map(|s| s.changed_cells as f64), 1.0);
    }

    pub fn encode(&self) -> [u8; SIZE] {
        let mut b = [0u8; SIZE];
        let mut at = 0usize;
        let mut put = |bytes: &[u8]| {
            if let Some(dst) = b.get_mut(at..at + bytes.len()) {
                dst.copy_from_slice(bytes);
            }
            at += bytes.len();
        };
        put(&[MAGIC, VERSION]);
        put(&self.time_s.to_le_bytes());
        put(&[self.flags, self.registration_state]);
        put(&self.pings.to_le_bytes());
        put(&self.accepted.to_le_bytes());
        for v in [self.accepted_permille, self.covered_permille, self.gap_area_dm2x10] {
            put(&v.to_le_bytes());
        }
        for v in self.gap_centre_dm {
            put(&v.to_le_bytes());
        }
        put(&self.fitness_permille.to_le_bytes());
        put(&self.inlier_rmse_mm.to_le_bytes());
        for v in self.correction_mm {
            put(&v.to_le_bytes());
        }
        put(&self.correction_age_s.to_le_bytes());
        put(&self.mean_distance_mm.to_le_bytes());
        for v in [self.changed_cells, self.depth_dm, self.free_100mb] {
            put(&v.to_le_bytes());
        }
        let crc = crc16(b.get(..SIZE - 2).unwrap_or(&[]));
        if let Some(dst) = b.get_mut(SIZE - 2..) {
            dst.copy_from_slice(&crc.to_le_bytes());
        }
        b
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, ModemError> {
        if bytes.len() != SIZE {
            return Err(ModemError::Length(bytes.len()));
        }
        let u8_at = |o: usize| bytes.get(o).copied().unwrap_or(0);
        let u16_at = |o: usize| u16::from_le_bytes([u8_at(o), u8_at(o + 1)]);
        let i16_at = |o: usize| i16::from_le_bytes([u8_at(o), u8_at(o + 1)]);
        let u32_at =
            |o: usize| u32::from_le_bytes([u8_at(o), u8_at(o + 1), u8_at(o + 2), u8_at(o + 3)]);
        if u8_at(0) != MAGIC {
            return Err(ModemError::Magic(u8_at(0)));
        }
        if u8_at(1) != VERSION {
            return Err(ModemError::Version(u8_at(1)));
        }
        let want = crc16(bytes.get(..SIZE - 2).unwrap_or(&[]));
        let got = u16_at(SIZE - 2);
        if got != want {
            return Err(ModemError::Crc { got, want });
        }
        Ok(ModemStatus {
            time_s: u32_at(2),
            flags: u8_at(6),
            registration_state: u8_at(7),
            pings: u32_at(8),
            accepted: u32_at(12),
            accepted_permille: u16_at(16),
            covered_permille: u16_at(18),
            gap_area_dm2x10: u16_at(20),
            gap_centre_dm: [i16_at(22), i16_at(24)],
            fitness_permille: u16_at(26),
            inlier_rmse_mm: u16_at(28),
            correction_mm: [i16_at(30), i16_at(32), i16_at(34)],
            correction_age_s: u16_at(36),
            mean_distance_mm: i16_at(38),
            changed_cells: u16_at(40),
            depth_dm: u16_at(42),
            free_100mb: u16_at(44),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn arb_status() -> impl Strategy<Value = ModemStatus> {
        (
            (any::<u32>(), any::<u8>(), any::<u8>(), any::<u32>(), any::<u32>()),
            (any::<u16>(), any::<u16>(), any::<u16>(), any::<[i16; 2]>()),
            (any::<u16>(), any::<u16>(), any::<[i16; 3]>(), any::<u16>(), any::<i16>()),
            (any::<u16>(), any::<u16>(), any::<u16>()),
        )
            .prop_map(|(a, b, c, d)| ModemStatus {
                time_s: a.0,
                flags: a.1,
                registration_state: a.2,
                pings: a.3,
                accepted: a.4,
                accepted_permille: b.0,
                covered_permille: b.1,
                gap_area_dm2x10: b.2,
                gap_centre_dm: b.3,
                fitness_permille: c.0,
                inlier_rmse_mm: c.1,
                correction_mm: c.2,
                correction_age_s: c.3,
                mean_distance_mm: c.4,
                changed_cells: d.0,
                depth_dm: d.1,
                free_100mb: d.2,
            })
    }

    proptest! {
        #[test]
        fn round_trip(s in arb_status()) {
            let bytes = s.encode();
            prop_assert_eq!(ModemStatus::decode(&bytes).unwrap(), s);
        }

        #[test]
        fn any_flipped_bit_is_caught(s in arb_status(), bit in 0usize..SIZE * 8) {
            let mut bytes = s.encode();
            bytes[bit / 8] ^= 1 << (bit % 8);
            prop_assert!(ModemStatus::decode(&bytes).is_err());
        }
    }

    #[test]
    fn fits_a_modem_frame() {
        const { assert!(SIZE <= 64) };
        let bytes = ModemStatus::unknown(0).encode();
        assert!(bytes.len() <= 64);
        assert_eq!(bytes.len(), 48);
    }

    #[test]
    fn layout_is_as_documented() {
        let mut s = ModemStatus::unknown(0x0102_0304);
        s.pings = 6238;
        s.covered_permille = u16_of(Some(0.8734), 1e-3);
        s.gap_centre_dm = [i16_of(Some(-3.26), 0.1), i16_of(Some(12.0), 0.1)];
        s.correction_mm[2] = i16_of(Some(-0.251), 1e-3);
        s.depth_dm = u16_of(Some(51.04), 0.1);
        let b = s.encode();
        assert_eq!(&b[0..6], &[0x5A, 1, 4, 3, 2, 1]);
        assert_eq!(&b[8..12], &6238u32.to_le_bytes());
        assert_eq!(u16::from_le_bytes([b[18], b[19]]), 873);
        assert_eq!(i16::from_le_bytes([b[22], b[23]]), -33);
        assert_eq!(i16::from_le_bytes([b[24], b[25]]), 120);
        assert_eq!(i16::from_le_bytes([b[34], b[35]]), -251);
        assert_eq!(u16::from_le_bytes([b[26], b[27]]), U16_UNKNOWN);
        assert_eq!(u16::from_le_bytes([b[42], b[43]]), 510);
        assert_eq!(u16::from_le_bytes([b[46], b[47]]), crc16(&b[..46]));
        // The standard check value of CRC-16/CCITT-FALSE.
        assert_eq!(crc16(b"123456789"), 0x29B1);
    }

    #[test]
    fn saturates_and_marks_unknown() {
        assert_eq!(u16_of(Some(1e9), 1.0), u16::MAX - 1);
        assert_eq!(u16_of(Some(-5.0), 1.0), 0);
        assert_eq!(u16_of(None, 1.0), U16_UNKNOWN);
        assert_eq!(u16_of(Some(f64::NAN), 1.0), U16_UNKNOWN);
        assert_eq!(i16_of(Some(-1e9), 1.0), i16::MIN + 1);
        assert_eq!(from_i16(I16_UNKNOWN, 1.0), None);
        assert_eq!(from_u16(873, 1e-3), Some(0.873));
        assert!(matches!(ModemStatus::decode(&[0; 10]), Err(ModemError::Length(10))));
        let mut b = ModemStatus::unknown(1).encode();
        b[1] = 2;
        assert!(matches!(ModemStatus::decode(&b), Err(ModemError::Version(2))));
    }
}
