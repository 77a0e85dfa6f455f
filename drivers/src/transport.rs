//! Transports: serial, TCP (sonar, with reconnect), UDP, files.
