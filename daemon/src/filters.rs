//! Streaming swath filters that flag, never delete.
