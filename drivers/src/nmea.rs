//! NMEA 0183: checksum-validated, talker-agnostic sentences; encoder for the simulator.
