//! PD0 encoder/decoder round trips and resynchronisation properties.

use proptest::prelude::*;
use seafuse_drivers::RxTime;
use seafuse_drivers::pd0::*;

fn fixed_leader(cells: u8, beams: u8) -> impl Strategy<Value = FixedLeader> {
    (
        any::<[u8; 16]>(),
        any::<[u16; 8]>(),
        any::<u32>(),
        proptest::option::of(any::<u8>()),
        any::<[u8; 8]>(),
    )
        .prop_map(move |(b, w, serial, beam_angle_deg, cpu)| FixedLeader {
            firmware_version: b[0],
            firmware_revision: b[1],
            system_config: w[0],
            real_sim_flag: b[2],
            lag_length: b[3],
            beams,
            cells,
            pings_per_ensemble: w[1],
            cell_length_cm: w[2],
            blank_after_transmit_cm: w[3],
            profiling_mode: b[4],
            low_correlation_threshold: b[5],
            code_repetitions: b[6],
            percent_good_min: b[7],
            error_velocity_max_mm_s: w[4],
            time_per_ping: [b[8], b[9], b[10]],
            coord_transform: b[11],
            heading_alignment_cdeg: w[5] as i16,
            heading_bias_cdeg: w[6] as i16,
            sensor_source: b[12],
            sensors_available: b[13],
            bin1_distance_cm: w[7],
            transmit_pulse_length_cm: w[0].rotate_left(3),
            reference_layer: [b[14], b[15]],
            false_target_threshold: b[0] ^ 0x55,
            spare: 0,
            transmit_lag_distance_cm: w[1].rotate_left(5),
            cpu_board_serial: cpu,
            system_bandwidth: w[2].rotate_left(7),
            system_power: b[3] ^ 0xaa,
            spare2: 0,
            serial_number: serial,
            beam_angle_deg,
            extra: Vec::new(),
        })
}

fn variable_leader() -> impl Strategy<Value = VariableLeader> {
    (
        any::<[u8; 24]>(),
        any::<[u16; 8]>(),
        any::<[u32; 4]>(),
        proptest::option::of(any::<[u8; 8]>()),
    )
        .prop_map(|(b, w, d, rtc_y2k)| VariableLeader {
            ensemble_number: d[0] & 0x00ff_ffff,
            rtc: [b[0], b[1], b[2], b[3], b[4], b[5], b[6]],
            bit_result: w[0],
            sound_speed_m_s: w[1],
            transducer_depth_dm: w[2],
            heading_cdeg: w[3],
            pitch_cdeg: w[4] as i16,
            roll_cdeg: w[5] as i16,
            salinity_ppt: w[6],
            temperature_cdeg_c: w[7] as i16,
            pre_ping_wait: [b[7], b[8], b[9]],
            heading_sd_deg: b[10],
            pitch_sd: b[11],
            roll_sd: b[12],
            adc: [b[13], b[14], b[15], b[16], b[17], b[18], b[19], b[20]],
            error_status: d[1],
            spare: 0,
            pressure_dapa: d[2],
            pressure_variance_dapa: d[3],
            spare2: if rtc_y2k.is_some() { b[21] } else { 0 },
            rtc_y2k,
            extra: Vec::new(),
        })
}

fn bottom_track() -> impl Strategy<Value = BottomTrack> {
    (
        any::<[u8; 32]>(),
        any::<[u16; 12]>(),
        any::<[i16; 8]>(),
        proptest::option::of(any::<[u8; 4]>()),
    )
        .prop_map(|(b, w, v, range_msb)| BottomTrack {
            pings_per_ensemble: w[0],
            delay_before_reacquire: w[1],
            correlation_min: b[0],
            amplitude_min: b[1],
            percent_good_min: b[2],
            mode: b[3],
            error_velocity_max_mm_s: w[2],
            reserved: [0; 4],
            range_lsw_cm: [w[3], w[4], w[5], w[6]],
            velocity_mm_s: [v[0], v[1], v[2], v[3]],
            correlation: [b[4], b[5], b[6], b[7]],
            evaluation_amplitude: [b[8], b[9], b[10], b[11]],
            percent_good: [b[12], b[13], b[14], b[15]],
            ref_layer_min_dm: w[7],
            ref_layer_near_dm: w[8],
            ref_layer_far_dm: w[9],
            ref_velocity_mm_s: [v[4], v[5], v[6], v[7]],
            ref_correlation: [b[16], b[17], b[18], b[19]],
            ref_intensity: [b[20], b[21], b[22], b[23]],
            ref_percent_good: [b[24], b[25], b[26], b[27]],
            max_depth_dm: w[10],
            rssi_amplitude: [b[28], b[29], b[30], b[31]],
            gain: w[11] as u8,
            range_msb,
            extra: Vec::new(),
        })
}

fn ensemble() -> impl Strategy<Value = Ensemble> {
    (1u8..12, 1u8..5).prop_flat_map(|(cells, beams)| {
        let n = usize::from(cells) * usize::from(beams);
        let b = usize::from(beams);
        let cells_u8 = move || {
            proptest::option::of(
                proptest::collection::vec(any::<u8>(), n).prop_map(move |values| Cells {
                    beams: b,
                    values,
                    extra: Vec::new(),
                }),
            )
        };
        (
            fixed_leader(cells, beams),
            proptest::option::of(variable_leader()),
            proptest::option::of(
                proptest::collection::vec(any::<i16>(), n).prop_map(move |values| Cells {
                    beams: b,
                    values,
                    extra: Vec::new(),
                }),
            ),
            (cells_u8(), cells_u8(), cells_u8()),
            proptest::option::of(bottom_track()),
            proptest::collection::vec(
                (0x3000u16..0x4000, proptest::collection::vec(any::<u8>(), 0..20))
                    .prop_map(|(id, data)| RawBlock { id, data }),
                0..3,
            ),
        )
            .prop_map(
                |(
                    fl,
                    variable_leader,
                    velocity,
                    (correlation, echo_intensity, percent_good),
                    bottom_track,
                    other_blocks,
                )| Ensemble {
                    fixed_leader: Some(fl),
                    variable_leader,
                    velocity,
                    correlation,
                    echo_intensity,
                    percent_good,
                    bottom_track,
                    other_blocks,
                    ..Ensemble::default()
                },
            )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn ensembles_round_trip(e in ensemble()) {
        let wire = encode_ensemble(&e).unwrap();
        let (back, len, issues) = parse_ensemble(&wire).unwrap();
        prop_assert_eq!(len, wire.len());
        prop_assert!(issues.is_empty(), "{:?}", issues);
        prop_assert_eq!(back, e);
    }

    /// Random garbage between ensembles, and arbitrary chunking, never loses one.
    #[test]
    fn garbage_between_ensembles_loses_nothing(
        items in proptest::collection::vec((ensemble(), proptest::collection::vec(any::<u8>(), 0..200), any::<bool>()), 1..8),
        cut in 1usize..300,
    ) {
        let mut stream = Vec::new();
        let mut wanted = Vec::new();
        for (e, mut garbage, fake_header) in items {
            if fake_header && garbage.len() > 8 {
                // A plausible-looking header inside garbage, claiming a long ensemble.
                garbage[..8].copy_from_slice(&[0x7f, 0x7f, 0xff, 0x0f, 0, 1, 8, 0]);
            }
            stream.extend_from_slice(&garbage);
            wanted.push((stream.len() as u64, e.clone()));
            stream.extend_from_slice(&encode_ensemble(&e).unwrap());
        }
        let mut dec = Pd0Decoder::new();
        let mut out = Vec::new();
        for c in stream.chunks(cut) { dec.feed(c, RxTime::default(), &mut out); }
        dec.finish(&mut out);
        for (offset, e) in &wanted {
            let found = out.iter().find(|r| r.offset == *offset);
            prop_assert!(found.is_some(), "lost ensemble at {}", offset);
            let found = found.unwrap();
            let mut e = e.clone();
            e.offset = *offset;
            prop_assert_eq!(found, &e);
        }
        prop_assert_eq!(dec.summary().bytes, stream.len() as u64);
    }
}

#[test]
fn ensembles_carry_the_receive_time_of_their_first_byte() {
    let bytes =
        std::fs::read(seafuse_fixtures::fixture("pd0/ooi-glider-dvl/LB180210_50.PD0")).unwrap();
    let (all, _) = decode_pd0(&bytes, RxTime::default());
    let second = all[1].offset as usize;
    let a = RxTime { mono_ns: 1, utc_ns: 10 };
    let b = RxTime { mono_ns: 2, utc_ns: 20 };
    let mut dec = Pd0Decoder::new();
    let mut out = Vec::new();
    // Chunk a ends 5 bytes into the second ensemble.
    dec.feed(&bytes[..second + 5], a, &mut out);
    dec.feed(&bytes[second + 5..], b, &mut out);
    dec.finish(&mut out);
    assert_eq!(out.len(), 50);
    assert_eq!(out[0].rx, a);
    assert_eq!(out[1].rx, a);
    assert_eq!(out[2].rx, b);
    assert_eq!(out[1].sensor_time_ns(), all[1].sensor_time_ns());
}
