//! Teledyne RDI PD0 binary ensembles (DVL); encoder for the simulator.
//!
//! An ensemble is `7F 7F`, a u16 byte count (checksum excluded), a spare
//! byte, the number of data types and one u16 offset per data type (from the
//! first `7F`), then the blocks, then a u16 byte-sum checksum. Block lengths
//! differ by instrument model (fixed leader 59 B on a Workhorse, 58 B on an
//! ExplorerDVL; bottom track 81 vs 85 B), so blocks are always sliced by the
//! offsets, never by assumed lengths.
//!
//! [`Pd0Decoder`] is a streaming decoder: it resynchronises on `7F 7F`,
//! counts checksum mismatches, reports a damaged ensemble with its byte
//! offset and keeps looking from the next byte, so a valid ensemble hidden
//! behind garbage is never lost.

mod decoder;
mod encode;
mod ensemble;
mod parse;

pub use decoder::{Pd0Decoder, Pd0Summariser, decode_pd0, decode_pd0_summary};
pub use encode::encode_ensemble;
pub use ensemble::{BottomTrack, Cells, Ensemble, FixedLeader, RawBlock, VariableLeader};
pub use parse::{
    BOTTOM_TRACK_MIN, FIXED_LEADER_MIN, VARIABLE_LEADER_MIN, block_ids, parse_ensemble,
};

/// Ensemble header id.
pub const SYNC: [u8; 2] = [0x7f, 0x7f];
/// Block ids.
pub const ID_FIXED_LEADER: u16 = 0x0000;
pub const ID_VARIABLE_LEADER: u16 = 0x0080;
pub const ID_VELOCITY: u16 = 0x0100;
pub const ID_CORRELATION: u16 = 0x0200;
pub const ID_ECHO_INTENSITY: u16 = 0x0300;
pub const ID_PERCENT_GOOD: u16 = 0x0400;
pub const ID_BOTTOM_TRACK: u16 = 0x0600;
/// Velocity value the instrument writes when it has none.
pub const BAD_VELOCITY: i16 = -32768;
/// More data types than any TRDI instrument writes; a header claiming more is garbage.
pub const MAX_DATA_TYPES: u8 = 32;

/// Why an ensemble (or one of its blocks) could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Pd0Error {
    #[error(
        "ensemble checksum mismatch: computed 0x{computed:04X}, stored 0x{stored:04X} ({len} bytes)"
    )]
    Checksum { computed: u16, stored: u16, len: usize },
    #[error("ensemble header is not valid: {0}")]
    Header(&'static str),
    #[error("ensemble truncated: {have} of {need} bytes")]
    Truncated { have: usize, need: usize },
    #[error("block 0x{id:04X} at ensemble byte {at}: {reason}")]
    Block { id: u16, at: usize, reason: String },
}

/// Block-level problems found in an ensemble whose checksum matched.
pub type BlockIssues = Vec<Pd0Error>;
