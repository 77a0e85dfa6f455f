//! Scenario files: the shipped ones load, mistakes are named.

mod common;

use seafuse_sim::{Fault, Scenario, SensorId, Simulation, StreamEvent};

#[test]
fn shipped_scenarios_load_and_say_what_they_promise() {
    let nominal = common::load("nominal");
    assert_eq!(nominal.sonar.beams, 512);
    assert_eq!(nominal.sonar.ping_period_s, 0.05);
    assert_eq!(nominal.utm_zone(), 33);
    let hard = common::load("hard");
    assert_eq!(hard.mission.skip_lines.len(), 4);
    assert_eq!(hard.photogrammetry.yaw_deg, 180.0);
    let faults = common::load("faults");
    for kind in ["dropout", "garbage", "clock_step", "pps_loss", "sonar_disconnect"] {
        assert!(
            faults.faults.iter().any(|f| serde_json::to_string(f).unwrap().contains(kind)),
            "{kind}"
        );
    }
}

#[test]
fn built_in_scenarios_are_the_shipped_files() {
    for name in ["nominal", "hard", "faults"] {
        assert_eq!(Scenario::builtin(name).unwrap(), common::load(name));
    }
    assert!(Scenario::builtin("nope").unwrap_err().to_string().contains("nominal"));
}

#[test]
fn unknown_keys_are_rejected_with_their_name() {
    let err = Scenario::from_toml("[sonar]\nbeemz = 3\n", "x.toml").unwrap_err().to_string();
    assert!(err.contains("x.toml") && err.contains("beemz"), "{err}");
    let err = Scenario::from_toml("[[faults]]\nkind = \"meteor\"\n", "x.toml").unwrap_err();
    assert!(err.to_string().contains("meteor"), "{err}");
}

#[test]
fn out_of_range_values_are_all_reported() {
    let err = Scenario::from_toml(
        "start_utc = \"yesterday\"\n[sonar]\nbeams = 0\nspike_rate = 2.0\n[mission]\nspeed_mps = -1.0\n",
        "bad.toml",
    )
    .unwrap_err()
    .to_string();
    for key in ["sonar.beams", "sonar.spike_rate", "mission.speed_mps", "start_utc"] {
        assert!(err.contains(key), "{key} missing from {err}");
    }
}

#[test]
fn hard_scenario_flies_half_the_lines() {
    let mut s = common::load("hard");
    s.max_duration_s = Some(1.0);
    let sim = Simulation::new(s).unwrap();
    assert_eq!(sim.flown_lines().into_iter().collect::<Vec<_>>(), [0, 2, 4, 6]);
}

#[test]
fn faults_show_up_where_they_were_asked_for() {
    let sim = Simulation::new(common::load("faults")).unwrap();
    let s = &sim.scenario;
    let t = |ns: i64| (ns - sim.start_utc_ns) as f64 * 1e-9;
    // Dropouts: no INS sample in 20.0..21.5 s, no DVL in 31..34 s.
    assert!(!sim.ins().iter().any(|(i, _)| (20.0..21.5).contains(&t(i.stamp.utc_ns))));
    assert!(sim.ins().iter().any(|(i, _)| (19.0..20.0).contains(&t(i.stamp.utc_ns))));
    assert!(!sim.dvl().iter().any(|d| (31.0..34.0).contains(&t(d.stamp.utc_ns))));
    // PPS loss: no edge marks a second in 50..62 s; sequence numbers jump across it.
    let edges = sim.pps();
    assert!(!edges.iter().any(|e| (50.0..62.0).contains(&t(e.utc_second * 1_000_000_000))));
    let gap = edges.windows(2).find(|w| w[1].sequence != w[0].sequence + 1).unwrap();
    assert_eq!(gap[1].sequence - gap[0].sequence, 13);
    // Clock steps: INS +1 s from 45 s, sonar -0.25 s from 60 s.
    let ins_err = |lo: f64, hi: f64| {
        sim.ins()
            .iter()
            .find(|(i, _)| (lo..hi).contains(&t(i.stamp.utc_ns)))
            .map(|(i, _)| (i.stamp.sensor_ns - i.stamp.utc_ns) as f64 * 1e-9)
            .unwrap()
    };
    assert!((ins_err(45.0, 46.0) - ins_err(44.0, 45.0) - 1.0).abs() < 1e-3);
    let ping_err = |lo: f64, hi: f64| {
        (0..sim.ping_count())
            .map(|i| sim.ping(i).unwrap().0.stamp)
            .find(|st| (lo..hi).contains(&t(st.utc_ns)))
            .map(|st| (st.sensor_ns - st.utc_ns) as f64 * 1e-9)
            .unwrap()
    };
    assert!((ping_err(60.0, 61.0) - ping_err(59.0, 60.0) + 0.25).abs() < 1e-3);
    // Sonar disconnect: 4 s of pings lost, ping numbers jump, events bracket it.
    assert_eq!(sim.pings_lost(), 80);
    let events = sim.events();
    assert!(events.iter().any(|e| matches!(e, StreamEvent::SonarDisconnect { .. })));
    assert!(events.iter().any(|e| matches!(e, StreamEvent::SonarReconnect { .. })));
    let garbage: usize = events
        .iter()
        .map(|e| match e {
            StreamEvent::Garbage { bytes, .. } => bytes.len(),
            _ => 0,
        })
        .sum();
    assert_eq!(garbage, 200 + 64 + 1024);
    assert!(s.faults.iter().any(|f| matches!(f, Fault::Garbage { sensor: SensorId::Sonar, .. })));
}
