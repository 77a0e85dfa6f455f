//! The clock model inside the pipeline, driven by the simulator's bytes:
//! a sonar clock 0.35 s fast and 20 ppm off, INS and DVL clocks off by
//! milliseconds, transport latency jitter on every line, and PPS edges
//! stamped by a host clock that is itself off and drifting.
//!
//! The same bytes go through the processor three ways: with the clock
//! model; taking sensor time stamps as UTC (what the pipeline did before);
//! and, as the reference, a copy of the scenario whose clocks are all
//! perfect. With the model the soundings land where perfect clocks put
//! them; without it they are off by the sonar's 0.35 s of vehicle motion.
//! Print the figures with
//! `cargo test -p seafuse-core --release --test time_pipeline -- --nocapture`.

use seafuse_config::{Config, StreamFormat};
use seafuse_core::pipeline::{Input, Output, Processor};
use seafuse_core::sounding::Swath;
use seafuse_drivers::RxTime;
use seafuse_sim::scenario::ClockConfig;
use seafuse_sim::wire::{self, Wire};
use seafuse_sim::{Fault, Sample, Scenario, SensorId, Simulation};
use std::collections::BTreeMap;

fn scenario() -> Scenario {
    let mut s = Scenario::builtin("nominal").unwrap();
    s.mission.lines_per_direction = 1;
    s
}

fn config_for(sim: &Simulation, trust: bool) -> Config {
    let mut c = Config::default();
    c.georef.utm_zone = sim.utm_zone;
    c.georef.utm_south = !sim.north;
    let s = &sim.scenario.sonar;
    c.georef.sonar.lever_arm_m = s.lever_arm_m;
    [c.georef.sonar.roll_deg, c.georef.sonar.pitch_deg, c.georef.sonar.yaw_deg] = s.mount_rpy_deg;
    c.georef.ins.lever_arm_m = [0.0; 3];
    let clocks = &sim.scenario.clocks;
    for (name, clock) in [("sonar", &clocks.sonar), ("ins", &clocks.ins), ("dvl", &clocks.dvl)] {
        c.time.latency_s.insert(name.into(), clock.latency_s);
    }
    c.time.trust_sensor_clocks = trust;
    c
}

fn index(sensor: SensorId) -> usize {
    match sensor {
        SensorId::Sonar => 0,
        SensorId::Ins => 1,
        SensorId::Dvl => 2,
        SensorId::Pps => 3,
    }
}

/// Feeds every sample's bytes, as the log would hold them, into a processor.
fn run(sim: &Simulation, config: &Config) -> (Processor, Vec<Swath>) {
    let (p, swaths, _) = run_all(sim, config);
    (p, swaths)
}

/// As [`run`], also returning the pings refused for lack of navigation.
fn run_all(sim: &Simulation, config: &Config) -> (Processor, Vec<Swath>, Vec<u32>) {
    let inputs = vec![
        Input { name: "sonar".into(), format: StreamFormat::S7k, network: true },
        Input { name: "ins".into(), format: StreamFormat::Nmea, network: false },
        Input { name: "dvl".into(), format: StreamFormat::Pd0, network: false },
        Input { name: "pps".into(), format: StreamFormat::Nmea, network: false },
    ];
    let mut p = Processor::new(config, inputs).unwrap();
    let mut wire = Wire::new();
    let mut out = Vec::new();
    let mut swaths = Vec::new();
    let mut no_nav = Vec::new();
    let mut take = |out: &mut Vec<Output>| {
        for o in out.drain(..) {
            match o {
                Output::Swath(s) => swaths.push(s),
                Output::NoNav { ping, .. } => no_nav.push(ping),
                Output::Nav { .. } => {}
            }
        }
    };
    for sample in sim.samples() {
        if let Sample::Pps(e) = &sample {
            let edge = wire::pps_edge(e);
            p.push(index(SensorId::Pps), edge.received, &edge.to_record(), &mut out);
        } else if let Some(chunk) = wire.encode(&sample) {
            let rx = RxTime { mono_ns: chunk.host_mono_ns, utc_ns: chunk.host_ns };
            p.push(index(chunk.sensor), rx, &chunk.bytes, &mut out);
        }
        take(&mut out);
    }
    p.finish(&mut out);
    take(&mut out);
    (p, swaths, no_nav)
}

fn perfect_clocks(mut s: Scenario) -> Scenario {
    for c in [&mut s.clocks.sonar, &mut s.clocks.ins, &mut s.clocks.dvl, &mut s.clocks.host] {
        *c = ClockConfig { offset_s: 0.0, drift_ppm: 0.0, ..*c };
    }
    s
}

/// Per-sounding 3D distance between two runs over the same pings and beams.
fn differences(a: &[Swath], b: &[Swath]) -> Vec<f64> {
    let reference: BTreeMap<(u32, u16), [f64; 3]> = b
        .iter()
        .flat_map(|s| s.soundings.iter())
        .filter(|s| s.range > 0.0)
        .map(|s| ((s.ping, s.beam), [s.easting, s.northing, s.depth]))
        .collect();
    let mut d: Vec<f64> = a
        .iter()
        .flat_map(|s| s.soundings.iter())
        .filter(|s| s.range > 0.0)
        .filter_map(|s| {
            let r = reference.get(&(s.ping, s.beam))?;
            Some(
                ((s.easting - r[0]).powi(2)
                    + (s.northing - r[1]).powi(2)
                    + (s.depth - r[2]).powi(2))
                .sqrt(),
            )
        })
        .collect();
    d.sort_by(f64::total_cmp);
    d
}

fn pct(d: &[f64], q: f64) -> f64 {
    d[((d.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn the_clock_model_puts_soundings_where_perfect_clocks_would() {
    let sim = Simulation::new(scenario()).unwrap();
    let perfect = Simulation::new(perfect_clocks(scenario())).unwrap();
    let (model, with_model) = run(&sim, &config_for(&sim, false));
    let (_, without_model) = run(&sim, &config_for(&sim, true));
    let (_, reference) = run(&perfect, &config_for(&perfect, true));

    let d_model = differences(&with_model, &reference);
    let d_raw = differences(&without_model, &reference);
    println!(
        "soundings vs perfect clocks: with the model median {:.2} mm p99 {:.2} mm max {:.2} mm; \
         sensor time as UTC median {:.3} m ({} soundings)",
        1e3 * pct(&d_model, 0.5),
        1e3 * pct(&d_model, 0.99),
        1e3 * pct(&d_model, 1.0),
        pct(&d_raw, 0.5),
        d_model.len()
    );
    assert!(d_model.len() > 100_000, "{}", d_model.len());
    assert!(pct(&d_model, 0.5) < 0.002, "median {}", pct(&d_model, 0.5));
    assert!(pct(&d_model, 0.99) < 0.01, "p99 {}", pct(&d_model, 0.99));
    assert!(pct(&d_raw, 0.5) > 0.3, "without the model: median {}", pct(&d_raw, 0.5));

    // Offsets recovered: UTC minus each sensor's stamp, against the truth.
    let counters = model.counters();
    println!("ping time quality: {:?}", counters.ping_time);
    assert!(counters.ping_time.pps as f64 > 0.9 * counters.pings as f64, "{counters:?}");
    let sonar = index(SensorId::Sonar);
    let mut worst: f64 = 0.0;
    for i in 0..sim.ping_count() {
        let Some((ping, _)) = sim.ping(i) else { continue };
        if (ping.stamp.utc_ns - sim.start_utc_ns) < 20_000_000_000 {
            continue;
        }
        let truth = (ping.stamp.utc_ns - ping.stamp.sensor_ns) as f64 / 1e9;
        let est = model.time_model().offset_s(sonar, ping.stamp.sensor_ns).unwrap();
        worst = worst.max((est - truth).abs());
    }
    let snapshot = model.time_snapshot();
    println!("{}", serde_json::to_string_pretty(&snapshot).unwrap());
    println!("sonar offset (truth ~ -0.35 s): worst error after 20 s {:.1} µs", worst * 1e6);
    assert!(worst < 100e-6, "sonar offset error {worst} s");
    assert_eq!(snapshot.pps.state, "locked");
    let sensor = |name: &str| snapshot.sensors.iter().find(|s| s.sensor == name).unwrap();
    let s = sensor("sonar");
    assert_eq!(s.state, "locked");
    assert!((s.drift_ppm.unwrap() - 20.0).abs() < 2.0, "{s:?}");
    assert!(s.uncertainty_s.unwrap() < 100e-6, "{s:?}");
    let ins = &sim.ins().last().unwrap().0;
    let truth = (ins.stamp.utc_ns - ins.stamp.sensor_ns) as f64 / 1e9;
    let est = sensor("ins").offset_s.unwrap();
    assert!((est - truth).abs() < 100e-6, "ins offset {est} vs {truth}");
    let host = sim.scenario.clocks.host;
    let host_err = snapshot.pps.host_offset_s.unwrap() + host.offset_s;
    assert!(host_err.abs() < 0.01, "host offset {:?}", snapshot.pps);
}

#[test]
fn steps_and_pps_loss_are_ridden_through() {
    let mut s = scenario();
    s.faults = vec![
        Fault::ClockStep { sensor: SensorId::Sonar, at_s: 40.0, step_s: -0.25 },
        Fault::PpsLoss { start_s: 50.0, duration_s: 15.0 },
    ];
    let sim = Simulation::new(s.clone()).unwrap();
    let mut perfect = perfect_clocks(s);
    perfect.faults.clear();
    let perfect = Simulation::new(perfect).unwrap();
    let (model, with_model) = run(&sim, &config_for(&sim, false));
    let (_, reference) = run(&perfect, &config_for(&perfect, true));
    let d = differences(&with_model, &reference);
    println!(
        "with a sonar clock step and 15 s without PPS: median {:.2} mm p99.9 {:.2} mm max {:.1} mm",
        1e3 * pct(&d, 0.5),
        1e3 * pct(&d, 0.999),
        1e3 * pct(&d, 1.0)
    );
    assert!(pct(&d, 0.999) < 0.02, "p99.9 {}", pct(&d, 0.999));
    let snapshot = model.time_snapshot();
    let sonar = snapshot.sensors.iter().find(|s| s.sensor == "sonar").unwrap();
    assert_eq!(sonar.counters.steps, 1, "{sonar:?}");
    let q = model.counters().ping_time;
    assert!(q.pps_holdover > 200, "{q:?}");
}

#[test]
fn pings_beyond_the_extrapolation_limit_are_no_nav_never_guessed() {
    // The INS goes silent for 3 s: pings up to 200 ms (the default
    // `georef.max_extrapolation_s`) past its last fix are carried on, later
    // ones are refused, counted and kept raw (no swath), until it returns.
    let mut s = scenario();
    let (start, duration) = (30.0, 3.0);
    s.faults = vec![Fault::Dropout { sensor: SensorId::Ins, start_s: start, duration_s: duration }];
    let sim = Simulation::new(s).unwrap();
    let (p, swaths, no_nav) = run_all(&sim, &config_for(&sim, false));
    let t0 = sim.start_utc_ns;
    let times: BTreeMap<u32, f64> = (0..sim.ping_count())
        .filter_map(|i| sim.ping(i))
        .map(|(x, _)| (x.ping, (x.stamp.utc_ns - t0) as f64 / 1e9))
        .collect();
    let mission_s = |ping: u32| times[&ping];
    let ins_period = 1.0 / sim.scenario.ins.rate_hz;
    let last_fix = (start / ins_period).ceil() * ins_period - ins_period;
    for &ping in &no_nav {
        let t = mission_s(ping);
        assert!(t > last_fix + 0.2 - 1e-3 && t < start + duration, "ping {ping} at {t:.3} s");
    }
    let swath_pings: std::collections::BTreeSet<u32> = swaths.iter().map(|s| s.ping).collect();
    let mut refused_window = 0;
    for (&ping, &t) in &times {
        if t > last_fix + 0.21 && t < start + duration - 0.01 {
            refused_window += 1;
            assert!(no_nav.contains(&ping), "ping {ping} at {t:.3} s was posed");
            assert!(!swath_pings.contains(&ping));
        }
    }
    println!("{} pings refused (no_nav) in the {duration} s INS gap", no_nav.len());
    assert!(refused_window > 40, "{refused_window}");
    assert_eq!(p.counters().no_nav, no_nav.len() as u64);
}
