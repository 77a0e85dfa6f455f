//! An mcap error as a reason for the operator.

use mcap::McapError;
use std::fmt;

/// Displays an mcap error with its I/O cause spelled out ("No space left on
/// device") rather than wrapped.
pub(crate) struct McapReason<'a>(pub &'a McapError);

impl fmt::Display for McapReason<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            McapError::Io(io) => fmt::Display::fmt(io, f),
            other => fmt::Display::fmt(other, f),
        }
    }
}
