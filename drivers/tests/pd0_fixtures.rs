//! PD0 decoding of the real recordings in `../shared/fixtures/pd0`, checked
//! against the fixtures README counts, OOI's expected values (`.yml`) and
//! dolfyn's summary.

use seafuse_drivers::RxTime;
use seafuse_drivers::pd0::{Ensemble, decode_pd0, decode_pd0_summary, encode_ensemble};
use seafuse_fixtures::fixture;
use std::collections::BTreeMap;

fn load(rel: &str) -> Vec<u8> {
    let path = fixture(rel);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn check(rel: &str, valid: u64, bad: u64, bottom_track: u64) -> (Vec<u8>, Vec<Ensemble>) {
    let bytes = load(rel);
    let (ens, s) = decode_pd0(&bytes, RxTime::default());
    assert_eq!(s.format, "pd0");
    assert_eq!(s.bytes, bytes.len() as u64);
    assert_eq!(ens.len() as u64, valid, "{rel}");
    assert_eq!(s.bad_checksum, bad, "{rel}");
    let mut expected = BTreeMap::new();
    for k in [
        "ensemble",
        "fixed_leader",
        "variable_leader",
        "velocity",
        "correlation",
        "echo_intensity",
        "percent_good",
    ] {
        expected.insert(k.to_string(), valid);
    }
    if bottom_track > 0 {
        expected.insert("bottom_track".to_string(), bottom_track);
    }
    assert_eq!(s.records, expected, "{rel}");
    assert_eq!(decode_pd0_summary(&bytes), s, "{rel}: summary helper");
    // Re-encoding every ensemble gives back the recorded bytes exactly.
    for e in &ens {
        let wire = encode_ensemble(e).unwrap();
        let at = e.offset as usize;
        assert_eq!(
            &bytes[at..at + wire.len()],
            &wire[..],
            "{rel}: ensemble at {at} re-encodes differently"
        );
    }
    (bytes, ens)
}

#[test]
fn readme_counts_and_byte_exact_reencoding() {
    check("pd0/dolfyn/dolfyn_RDI_test01.000", 22, 0, 0);
    check("pd0/ooi-mooring-adcp/ADCP_data_20130702.000", 1, 0, 0);
    check("pd0/ooi-glider-dvl/LA101636.PD0", 264, 0, 59);
    check("pd0/ooi-glider-dvl/LB180210_50.PD0", 50, 0, 0);
    let (_, _) = check("pd0/ooi-glider-dvl/LB180210_3_corrupted.PD0", 2, 1, 0);
}

#[test]
fn corrupted_ensemble_is_reported_with_its_offset() {
    let bytes = load("pd0/ooi-glider-dvl/LB180210_3_corrupted.PD0");
    let (ens, s) = decode_pd0(&bytes, RxTime::default());
    let bad: Vec<_> = s.errors.iter().filter(|e| e.reason.contains("checksum")).collect();
    assert_eq!(bad.len(), 1, "{:?}", s.errors);
    // The damaged ensemble sits between or around the two good ones, never inside them.
    let off = bad[0].offset;
    for e in &ens {
        let len = encode_ensemble(e).unwrap().len() as u64;
        assert!(off < e.offset || off >= e.offset + len, "{off} inside ensemble at {}", e.offset);
    }
    assert!(s.skipped_bytes > 0);
}

/// A tiny reader for the OOI expected-value files: `- _index: n` starts a
/// particle, then `key: value` or `key: [a, b, …]` lines.
fn read_yml(rel: &str) -> Vec<BTreeMap<String, Vec<f64>>> {
    let text = String::from_utf8(load(rel)).unwrap();
    let mut out: Vec<BTreeMap<String, Vec<f64>>> = Vec::new();
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with("- _index:") {
            out.push(BTreeMap::new());
            continue;
        }
        let (Some(cur), Some((k, v))) = (out.last_mut(), t.split_once(':')) else { continue };
        let v = v.trim().trim_start_matches('[').trim_end_matches(']');
        let nums: Option<Vec<f64>> = v.split(',').map(|x| x.trim().parse::<f64>().ok()).collect();
        if let Some(nums) = nums {
            cur.insert(k.trim().to_string(), nums);
        }
    }
    out
}

/// Seconds between the NTP epoch (1900) and the Unix epoch.
const NTP_UNIX: f64 = 2_208_988_800.0;

fn compare_with_ooi(e: &Ensemble, exp: &BTreeMap<String, Vec<f64>>, what: &str) -> usize {
    let fl = e.fixed_leader.as_ref().unwrap();
    let vl = e.variable_leader.as_ref().unwrap();
    let vel = e.velocity.as_ref().unwrap();
    let f = |x: u64| vec![x as f64];
    let i = |x: i64| vec![x as f64];
    let mut ours: BTreeMap<&str, Vec<f64>> = BTreeMap::from([
        ("firmware_version", f(fl.firmware_version.into())),
        ("firmware_revision", f(fl.firmware_revision.into())),
        ("sysconfig_frequency", f(fl.frequency_khz().unwrap().into())),
        ("sysconfig_vertical_orientation", f(u64::from(fl.upward()))),
        ("sysconfig_beam_angle", f(u64::from(fl.system_config >> 8 & 0x3))),
        ("sysconfig_beam_config", f(u64::from(fl.system_config >> 12 & 0xf))),
        ("lag_length", f(fl.lag_length.into())),
        ("num_beams", f(fl.beams.into())),
        ("num_cells", f(fl.cells.into())),
        ("pings_per_ensemble", f(fl.pings_per_ensemble.into())),
        ("cell_length", f(fl.cell_length_cm.into())),
        ("blank_after_transmit", f(fl.blank_after_transmit_cm.into())),
        ("signal_processing_mode", f(fl.profiling_mode.into())),
        ("low_corr_threshold", f(fl.low_correlation_threshold.into())),
        ("num_code_repetitions", f(fl.code_repetitions.into())),
        ("percent_good_min", f(fl.percent_good_min.into())),
        ("error_vel_threshold", f(fl.error_velocity_max_mm_s.into())),
        ("time_per_ping_minutes", f(fl.time_per_ping[0].into())),
        ("coord_transform_type", f(fl.coordinate_system().into())),
        ("heading_alignment", i(fl.heading_alignment_cdeg.into())),
        ("heading_bias", i(fl.heading_bias_cdeg.into())),
        ("bin_1_distance", f(fl.bin1_distance_cm.into())),
        ("transmit_pulse_length", f(fl.transmit_pulse_length_cm.into())),
        ("reference_layer_start", f(fl.reference_layer[0].into())),
        ("reference_layer_stop", f(fl.reference_layer[1].into())),
        ("false_target_threshold", f(fl.false_target_threshold.into())),
        ("transmit_lag_distance", f(fl.transmit_lag_distance_cm.into())),
        ("system_bandwidth", f(fl.system_bandwidth.into())),
        ("serial_number", f(fl.serial_number.into())),
        ("ensemble_number", f(vl.ensemble_number.into())),
        ("real_time_clock", vl.rtc.iter().map(|&x| f64::from(x)).collect()),
        ("speed_of_sound", f(vl.sound_speed_m_s.into())),
        ("transducer_depth", f(vl.transducer_depth_dm.into())),
        ("heading", f(vl.heading_cdeg.into())),
        ("pitch", i(vl.pitch_cdeg.into())),
        ("roll", i(vl.roll_cdeg.into())),
        ("salinity", f(vl.salinity_ppt.into())),
        ("temperature", i(vl.temperature_cdeg_c.into())),
        ("mpt_minutes", f(vl.pre_ping_wait[0].into())),
        ("heading_stdev", f(vl.heading_sd_deg.into())),
        ("pitch_stdev", f(vl.pitch_sd.into())),
        ("roll_stdev", f(vl.roll_sd.into())),
        ("adc_transmit_current", f(vl.adc[0].into())),
        ("adc_transmit_voltage", f(vl.adc[1].into())),
        ("adc_contamination_sensor", f(vl.adc[7].into())),
        ("pressure", f(vl.pressure_dapa.into())),
        ("pressure_variance", f(vl.pressure_variance_dapa.into())),
        ("water_velocity_east", vel.beam(0).iter().map(|&v| f64::from(v)).collect()),
        ("water_velocity_north", vel.beam(1).iter().map(|&v| f64::from(v)).collect()),
        ("water_velocity_up", vel.beam(2).iter().map(|&v| f64::from(v)).collect()),
        ("error_velocity", vel.beam(3).iter().map(|&v| f64::from(v)).collect()),
    ]);
    let tpp = f64::from(fl.time_per_ping[1]) + f64::from(fl.time_per_ping[2]) / 100.0;
    ours.insert("time_per_ping_seconds", vec![tpp]);
    let mpt = f64::from(vl.pre_ping_wait[1]) + f64::from(vl.pre_ping_wait[2]) / 100.0;
    ours.insert("mpt_seconds", vec![mpt]);
    if let Some(angle) = fl.beam_angle_deg {
        ours.insert("beam_angle", f(angle.into()));
        ours.insert("system_power", f(fl.system_power.into()));
    }
    if let Some(y2k) = vl.rtc_y2k {
        ours.insert("real_time_clock_2", y2k.iter().map(|&x| f64::from(x)).collect());
    }
    let names = ["correlation_magnitude_beam", "echo_intensity_beam"];
    for (name, cells) in names.iter().zip([&e.correlation, &e.echo_intensity]) {
        for b in 0..4 {
            let key: &'static str = Box::leak(format!("{name}{}", b + 1).into_boxed_str());
            ours.insert(
                key,
                cells.as_ref().unwrap().beam(b).iter().map(|&v| f64::from(v)).collect(),
            );
        }
    }
    let pg = e.percent_good.as_ref().unwrap();
    for (b, key) in [
        "percent_good_3beam",
        "percent_transforms_reject",
        "percent_bad_beams",
        "percent_good_4beam",
    ]
    .into_iter()
    .enumerate()
    {
        ours.insert(key, pg.beam(b).iter().map(|&v| f64::from(v)).collect());
    }
    let mut compared = 0;
    for (k, v) in &ours {
        let Some(want) = exp.get(*k) else { continue };
        assert_eq!(want.len(), v.len(), "{what}: {k}");
        for (a, b) in want.iter().zip(v) {
            assert!((a - b).abs() < 1e-6, "{what}: {k}: expected {want:?}, decoded {v:?}");
        }
        compared += 1;
    }
    // The instrument clock as OOI reads it (NTP seconds).
    let t = e.sensor_time_ns().unwrap() as f64 / 1e9 + NTP_UNIX;
    let want = exp["internal_timestamp"][0];
    assert!((t - want).abs() < 1e-3, "{what}: time {t} vs {want}");
    compared + 1
}

#[test]
fn ooi_expected_values() {
    let (_, glider) = check("pd0/ooi-glider-dvl/LB180210_50.PD0", 50, 0, 0);
    let exp = read_yml("pd0/ooi-glider-dvl/LB180210_50.yml");
    assert_eq!(exp.len(), 50);
    for (n, (e, x)) in glider.iter().zip(&exp).enumerate() {
        let compared = compare_with_ooi(e, x, &format!("glider ensemble {n}"));
        assert!(compared >= 60, "only {compared} fields compared");
    }
    let (_, mooring) = check("pd0/ooi-mooring-adcp/ADCP_data_20130702.000", 1, 0, 0);
    let exp = read_yml("pd0/ooi-mooring-adcp/ADCP_data_20130702.yml");
    assert_eq!(exp.len(), 1);
    let compared = compare_with_ooi(&mooring[0], &exp[0], "mooring ensemble");
    assert!(compared >= 60, "only {compared} fields compared");
}

#[test]
fn dolfyn_summary() {
    // dolfyn: TRDI Workhorse, 10.50 seconds (started Feb 10, 2011 18:00),
    // beam-frame, 22 pings @ 2.0 Hz.
    let (_, ens) = check("pd0/dolfyn/dolfyn_RDI_test01.000", 22, 0, 0);
    let fl = ens[0].fixed_leader.as_ref().unwrap();
    assert_eq!(fl.coordinate_system(), 0, "beam frame");
    assert!(fl.beam_angle_deg.is_some(), "Workhorse 59-byte fixed leader");
    let t0 = ens[0].sensor_time_ns().unwrap();
    let t1 = ens[21].sensor_time_ns().unwrap();
    assert_eq!(t1 - t0, 10_500_000_000);
    let start = 1_297_360_800_000_000_000i64; // 2011-02-10T18:00:00Z
    assert!((start..start + 60_000_000_000).contains(&t0), "{t0}");
    for w in ens.windows(2) {
        assert_eq!(w[1].sensor_time_ns().unwrap() - w[0].sensor_time_ns().unwrap(), 500_000_000);
    }
}

#[test]
fn glider_bottom_track_ranges() {
    let (_, ens) = check("pd0/ooi-glider-dvl/LA101636.PD0", 264, 0, 59);
    let mut detections = 0;
    for e in ens.iter().filter_map(|e| e.bottom_track.as_ref()) {
        assert!(e.range_msb.is_some(), "ExplorerDVL 81-byte bottom track carries range MSBs");
        for b in 0..4 {
            let r = e.range_cm(b).unwrap();
            // A 600 kHz DVL sees the bottom to ~90 m.
            assert!(r < 10_000, "range {r} cm");
            if r > 0 {
                detections += 1;
                assert!(e.velocity_m_s(b).is_none_or(|v| v.abs() < 5.0));
            }
        }
    }
    assert!(detections > 0);
}
