//! The crash-safe MCAP log.
