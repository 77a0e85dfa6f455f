//! Beam to sounding: sonar frame, mounting, vehicle pose, projection.
