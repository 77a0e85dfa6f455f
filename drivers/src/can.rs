//! CAN bus: frames to named vehicle signals (depth, altitude, time tags) from a config table; SocketCAN and candump logs.
