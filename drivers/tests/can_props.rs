//! Property tests: signal decoding against an independent encoder, candump
//! round trips, and no panics on arbitrary bytes or text.

use proptest::prelude::*;
use seafuse_config::{CanConfig, CanSignalConfig, Endianness};
use seafuse_drivers::can::{CanFrame, CanSignalTable, parse_candump_line};

fn frame_strategy() -> impl Strategy<Value = CanFrame> {
    (any::<bool>(), any::<u32>(), prop::collection::vec(any::<u8>(), 0..=8), any::<bool>(), 0u8..=8)
        .prop_map(|(extended, id, data, remote, rlen)| {
            let id = if extended { id & 0x1FFF_FFFF } else { id & 0x7FF };
            let mut f =
                CanFrame::data_frame(id, extended, if remote { &[] } else { &data }).unwrap();
            if remote {
                f.remote = true;
                f.len = rlen;
            }
            f
        })
}

proptest! {
    #[test]
    fn signal_decode_matches_an_independent_encoder(
        len_pow in 0u32..4,
        start_seed in 0u8..8,
        raw in any::<u64>(),
        signed in any::<bool>(),
        big in any::<bool>(),
        scale in prop_oneof![Just(1.0), Just(0.01), Just(-0.5), Just(1e-6)],
        offset in -1000.0f64..1000.0,
        filler in any::<[u8; 8]>(),
    ) {
        let length = 1u8 << len_pow;
        let start = start_seed % (9 - length);
        let bits = u32::from(length) * 8;
        let raw = if bits == 64 { raw } else { raw & ((1u64 << bits) - 1) };
        // The expected value, computed without the decoder's bit tricks.
        let expect_raw: f64 = if signed && bits < 64 && raw >= 1u64 << (bits - 1) {
            raw as f64 - (1u64 << bits) as f64
        } else if signed && bits == 64 {
            raw as i64 as f64
        } else {
            raw as f64
        };
        let mut payload = filler;
        let le = raw.to_le_bytes();
        for i in 0..usize::from(length) {
            let b = if big { le[usize::from(length) - 1 - i] } else { le[i] };
            payload[usize::from(start) + i] = b;
        }
        let cfg = CanConfig {
            signals: vec![CanSignalConfig {
                name: "s".into(),
                id: 0x100,
                extended: false,
                start_byte: start,
                length,
                scale,
                offset,
                unit: "u".into(),
                signed,
                endianness: if big { Endianness::Big } else { Endianness::Little },
            }],
            ..CanConfig::default()
        };
        let table = CanSignalTable::from_config(&cfg).unwrap();
        let frame = CanFrame::data_frame(0x100, false, &payload).unwrap();
        let values = table.decode(&frame).unwrap();
        prop_assert_eq!(values.len(), 1);
        prop_assert_eq!(values[0].value, expect_raw * scale + offset);
    }

    #[test]
    fn candump_log_lines_round_trip(frame in frame_strategy(), usec in 0i64..4_000_000_000_000_000) {
        let time_ns = usec * 1000;
        let line = frame.to_candump_log(time_ns, "can0");
        let record = parse_candump_line(&line).unwrap().unwrap();
        prop_assert_eq!(record.frame, frame);
        prop_assert_eq!(record.time_ns, Some(time_ns));
        prop_assert_eq!(record.interface, "can0");
    }

    #[test]
    fn wire_round_trip(frame in frame_strategy()) {
        prop_assert_eq!(CanFrame::from_wire(&frame.to_wire()).unwrap(), frame);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..40)) {
        let _ = CanFrame::from_wire(&bytes);
    }

    #[test]
    fn arbitrary_text_never_panics(line in "\\PC{0,60}") {
        let _ = parse_candump_line(&line);
    }

    #[test]
    fn candumpish_text_never_panics(line in "\\(?[0-9.-]{0,12}\\)? ?[a-z0-9]{0,5} [0-9A-Fa-f#R.\\[\\] ]{0,30}") {
        let _ = parse_candump_line(&line);
    }
}

#[test]
fn negative_and_error_frame_times_round_trip() {
    let mut f = CanFrame::data_frame(0x4, false, &[0, 4, 0, 0, 0, 0, 0, 0]).unwrap();
    f.error = true;
    let line = f.to_candump_log(-1_500_000_000, "can1");
    assert_eq!(line, "(-1.500000) can1 20000004#0004000000000000");
    let r = parse_candump_line(&line).unwrap().unwrap();
    assert_eq!((r.frame, r.time_ns), (f, Some(-1_500_000_000)));
}
