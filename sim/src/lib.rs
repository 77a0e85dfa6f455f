//! Simulated Gavia surveys over a wreck: raw sensor bytes in the real
//! formats, written by the drivers' encoders, with ground truth.
