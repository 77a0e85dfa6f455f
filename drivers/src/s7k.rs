//! Teledyne 7k records (incl. the BlueView flavour): frames, records, pings; encoder for the simulator.
