//! CAN bus: raw `struct can_frame`s to named vehicle signals (depth,
//! altitude, time tags, vehicle state) through a table from config; the
//! SocketCAN transport; and candump log files as recorded input.
//!
//! The split: [`CanFrame`] parses the 16 bytes a SocketCAN raw socket
//! gives, [`CanSignalTable`] / [`CanDecoder`] turn frames into
//! [`CanSignalValue`]s (pure, no I/O), `CanSource` (feature `io`) moves frames from a
//! socket into the raw [`SourceMessage`](crate::transport::SourceMessage)
//! stream (each chunk a whole number of 16-byte frames, logged before
//! decoding), and [`CandumpReader`] reads `candump` output.

mod candump;
mod frame;
mod signal;
#[cfg(feature = "io")]
mod socket;

pub use candump::{CandumpError, CandumpReader, CandumpRecord, parse_candump_line};
pub use frame::{
    CAN_EFF_FLAG, CAN_EFF_MASK, CAN_ERR_FLAG, CAN_FRAME_LEN, CAN_RTR_FLAG, CAN_SFF_MASK, CanFrame,
    CanFrameError,
};
pub use signal::{
    CanDecodeCounts, CanDecodeError, CanDecoder, CanSignalTable, CanSignalValue, CanTableError,
};
#[cfg(feature = "io")]
pub use socket::{CanFrameSocket, CanOpener, CanRead, CanSource};
