#![no_main]
//! Arbitrary bytes as SocketCAN frames through a signal table, and as
//! candump text: never panics.

use libfuzzer_sys::fuzz_target;
use seafuse_config::{CanConfig, CanSignalConfig, Endianness};
use seafuse_drivers::can::{CanDecoder, CanFrame, CanSignalTable, parse_candump_line};

fn table() -> CanSignalTable {
    let signal = |name: &str, id, start_byte, length, signed, endianness| CanSignalConfig {
        name: name.into(),
        id,
        start_byte,
        length,
        scale: 0.01,
        offset: -1.0,
        unit: "m".into(),
        signed,
        endianness,
        extended: false,
    };
    let config = CanConfig {
        signals: vec![
            signal("depth", 0x101, 0, 4, false, Endianness::Little),
            signal("altitude", 0x101, 4, 2, true, Endianness::Big),
            signal("time", 0x102, 0, 8, false, Endianness::Big),
        ],
        ..CanConfig::default()
    };
    CanSignalTable::from_config(&config).expect("valid fuzz table")
}

fuzz_target!(|data: &[u8]| {
    let mut decoder = CanDecoder::new(table());
    let mut out = Vec::new();
    decoder.decode_chunk(data, &mut out);
    for frame in data.chunks(16) {
        if let Ok(f) = CanFrame::from_wire(frame) {
            let _ = f.to_candump_log(0, "can0");
        }
    }
    if let Ok(text) = std::str::from_utf8(data) {
        for line in text.lines() {
            let _ = parse_candump_line(line);
        }
    }
});
