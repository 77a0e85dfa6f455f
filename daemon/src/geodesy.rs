//! WGS84, UTM and local east-north-up frames.
