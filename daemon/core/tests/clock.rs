//! The clock model driven by simulated PPS edges on a drifting, jittery
//! sensor clock (seeded, so every run is the same).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use seafuse_config::TimeConfig;
use seafuse_core::clock::*;

const S: i64 = 1_000_000_000;
/// 2026-12-12T08:00:00Z.
const T0_UTC_S: i64 = 1_797_062_400;

/// A sensor clock that started at boot (offset of about -T0) and gains
/// `drift` seconds per second, with Gaussian jitter on each PPS stamp.
struct SimClock {
    offset_ns: i64,
    drift: f64,
    rng: ChaCha8Rng,
    jitter: Normal<f64>,
}

impl SimClock {
    fn new(seed: u64, offset_ns: i64, drift: f64, jitter_s: f64) -> Self {
        Self {
            offset_ns,
            drift,
            rng: ChaCha8Rng::seed_from_u64(seed),
            jitter: Normal::new(0.0, jitter_s).unwrap(),
        }
    }
    /// The sensor time at UTC `utc_ns`, exactly.
    fn sensor_at(&self, utc_ns: i64) -> i64 {
        let since = (utc_ns - T0_UTC_S * S) as f64;
        utc_ns + self.offset_ns + (self.drift * since).round() as i64
    }
    /// The sensor's stamp of the PPS edge at UTC second `s`.
    fn pps(&mut self, s: i64) -> i64 {
        let j = self.jitter.sample(&mut self.rng);
        self.sensor_at(s * S) + (j * 1e9).round() as i64
    }
}

fn sonar_clock(seed: u64) -> SimClock {
    // 7k time counting from boot 7 h ago, running 25 ppm fast, 20 µs jitter.
    SimClock::new(seed, -(T0_UTC_S * S) + 7 * 3600 * S + 123_456_789, 25e-6, 20e-6)
}

fn feed(clock: &mut SensorClock, sim: &mut SimClock, seconds: std::ops::Range<i64>) {
    for s in seconds {
        let edge = sim.pps(T0_UTC_S + s);
        assert_eq!(clock.add_pps(edge, T0_UTC_S + s).unwrap(), PpsOutcome::Accepted, "second {s}");
    }
}

fn max_error_s(clock: &SensorClock, sim: &SimClock, from_s: f64, to_s: f64) -> f64 {
    let mut worst = 0.0f64;
    for i in 0..=200 {
        let t = from_s + (to_s - from_s) * f64::from(i) / 200.0;
        let utc = T0_UTC_S * S + (t * 1e9) as i64;
        let got = clock.to_utc(sim.sensor_at(utc)).unwrap();
        worst = worst.max(((got.utc_ns - utc) as f64 / 1e9).abs());
    }
    worst
}

#[test]
fn offset_and_drift_are_recovered_well_under_100_microseconds() {
    let cfg = TimeConfig::default();
    let mut sim = sonar_clock(1);
    let mut clock = SensorClock::new(&cfg);
    assert_eq!(clock.state(0), ClockState::Unlocked);
    assert_eq!(clock.to_utc(0), Err(ClockError::Unlocked));
    feed(&mut clock, &mut sim, 0..3);
    assert_eq!(clock.state(sim.sensor_at((T0_UTC_S + 2) * S)), ClockState::Locking);
    feed(&mut clock, &mut sim, 3..90);
    let now = sim.sensor_at((T0_UTC_S + 90) * S);
    assert_eq!(clock.state(now), ClockState::Locked);
    let err = max_error_s(&clock, &sim, 30.0, 90.5);
    assert!(err < 20e-6, "worst error {err}");
    let drift = clock.drift().unwrap();
    assert!((drift - 25e-6).abs() < 1e-6, "drift {drift}");
    let t = clock.to_utc(now).unwrap();
    assert_eq!(t.quality, TimeQuality::Pps);
    assert!(t.sigma_s > 0.0 && t.sigma_s < 100e-6, "sigma {}", t.sigma_s);
}

#[test]
fn pps_loss_goes_to_holdover_with_growing_uncertainty_then_unlocks() {
    let cfg = TimeConfig::default();
    let mut sim = sonar_clock(2);
    let mut clock = SensorClock::new(&cfg);
    feed(&mut clock, &mut sim, 0..60);
    let at = |s: f64| sim.sensor_at(T0_UTC_S * S + (s * 1e9) as i64);
    assert_eq!(clock.state(at(61.0)), ClockState::Locked);
    assert_eq!(clock.state(at(65.0)), ClockState::Holdover);
    let a = clock.to_utc(at(65.0)).unwrap();
    let b = clock.to_utc(at(300.0)).unwrap();
    assert_eq!(a.quality, TimeQuality::PpsHoldover);
    assert!(b.sigma_s > a.sigma_s * 10.0, "{} then {}", a.sigma_s, b.sigma_s);
    // 2 ppm × 240 s ≈ 0.5 ms reported; the fitted drift keeps the real error small.
    assert!(b.sigma_s > 400e-6, "{}", b.sigma_s);
    assert!(max_error_s(&clock, &sim, 60.0, 300.0) < 100e-6);
    assert_eq!(clock.state(at(59.0 + 601.0)), ClockState::Unlocked);
    assert_eq!(clock.to_utc(at(59.0 + 601.0)), Err(ClockError::Unlocked));
}

#[test]
fn pps_returning_after_a_gap_is_accepted_and_relocks() {
    let cfg = TimeConfig::default();
    let mut sim = sonar_clock(3);
    let mut clock = SensorClock::new(&cfg);
    feed(&mut clock, &mut sim, 0..40);
    feed(&mut clock, &mut sim, 100..110);
    assert_eq!(clock.state(sim.sensor_at((T0_UTC_S + 110) * S)), ClockState::Locked);
    assert!(max_error_s(&clock, &sim, 100.0, 110.0) < 30e-6);
}

#[test]
fn a_wrong_second_label_is_detected_and_kept_out_of_the_fit() {
    let cfg = TimeConfig::default();
    let mut sim = sonar_clock(4);
    let mut clock = SensorClock::new(&cfg);
    feed(&mut clock, &mut sim, 0..30);
    let before = max_error_s(&clock, &sim, 10.0, 30.0);
    // The serial sentence after this edge names the next second.
    let edge = sim.pps(T0_UTC_S + 30);
    assert_eq!(clock.add_pps(edge, T0_UTC_S + 31).unwrap(), PpsOutcome::WrongLabel { seconds: 1 });
    let edge = sim.pps(T0_UTC_S + 31);
    assert_eq!(clock.add_pps(edge, T0_UTC_S + 29).unwrap(), PpsOutcome::WrongLabel { seconds: -2 });
    assert!(max_error_s(&clock, &sim, 10.0, 30.0) <= before + 1e-9);
    feed(&mut clock, &mut sim, 32..40);
    assert_eq!(clock.counters().wrong_labels, 2);
    assert!(max_error_s(&clock, &sim, 20.0, 40.0) < 30e-6);
}

#[test]
fn an_outlying_edge_is_rejected() {
    let cfg = TimeConfig::default();
    let mut sim = sonar_clock(5);
    let mut clock = SensorClock::new(&cfg);
    feed(&mut clock, &mut sim, 0..20);
    // Stamped 30 ms late (a busy interrupt handler).
    let edge = sim.pps(T0_UTC_S + 20) + 30_000_000;
    match clock.add_pps(edge, T0_UTC_S + 20).unwrap() {
        PpsOutcome::Outlier { residual_s } => assert!((residual_s + 0.030).abs() < 1e-3),
        other => panic!("{other:?}"),
    }
    feed(&mut clock, &mut sim, 21..30);
    assert_eq!(clock.counters().outliers, 1);
    assert!(max_error_s(&clock, &sim, 10.0, 30.0) < 30e-6);
}

#[test]
fn a_sensor_reboot_is_a_step_that_relocks_without_smearing() {
    let cfg = TimeConfig::default();
    let mut sim = sonar_clock(6);
    let mut clock = SensorClock::new(&cfg);
    feed(&mut clock, &mut sim, 0..60);
    // The sonar reboots: its time base restarts near zero.
    sim.offset_ns = -(T0_UTC_S * S) - 60 * S + 2_500_000_000;
    let mut outcomes = Vec::new();
    for s in 60..63 {
        let edge = sim.pps(T0_UTC_S + s);
        outcomes.push(clock.add_pps(edge, T0_UTC_S + s).unwrap());
    }
    assert!(matches!(outcomes[0], PpsOutcome::Outlier { .. }), "{outcomes:?}");
    assert!(matches!(outcomes[1], PpsOutcome::Outlier { .. }), "{outcomes:?}");
    assert!(matches!(outcomes[2], PpsOutcome::Step { .. }), "{outcomes:?}");
    assert_eq!(clock.counters().steps, 1);
    let now = sim.sensor_at((T0_UTC_S + 62) * S);
    assert_eq!(clock.state(now), ClockState::Locking);
    // Already right from the three post-step pairs: nothing of the old fit remains.
    assert!(max_error_s(&clock, &sim, 60.0, 62.0) < 100e-6);
    feed(&mut clock, &mut sim, 63..80);
    assert_eq!(clock.state(sim.sensor_at((T0_UTC_S + 80) * S)), ClockState::Locked);
    assert!(max_error_s(&clock, &sim, 60.0, 80.0) < 30e-6);
}

#[test]
fn a_persistent_whole_second_shift_is_a_step() {
    let cfg = TimeConfig::default();
    let mut sim = sonar_clock(7);
    let mut clock = SensorClock::new(&cfg);
    feed(&mut clock, &mut sim, 0..30);
    // From now on the labels are one second late for good (a receiver
    // applying a leap second): after three pairs that is the new truth.
    let mut last = None;
    for s in 30..33 {
        let edge = sim.pps(T0_UTC_S + s);
        last = Some(clock.add_pps(edge, T0_UTC_S + s + 1).unwrap());
    }
    match last.unwrap() {
        PpsOutcome::Step { offset_change_s } => assert!((offset_change_s - 1.0).abs() < 1e-3),
        other => panic!("{other:?}"),
    }
}

#[test]
fn without_pps_the_host_receive_time_is_used_at_lower_quality() {
    let cfg = TimeConfig { default_latency_s: 0.015, ..TimeConfig::default() };
    let mut clock = Clock::new(&cfg);
    let t = clock.to_utc(123, T0_UTC_S * S);
    assert_eq!(t.quality, TimeQuality::HostLatency);
    assert_eq!(t.utc_ns, T0_UTC_S * S - 15_000_000);
    assert_eq!(t.sigma_s, cfg.host_latency_sigma_s);
    // Once PPS locks the fit takes over.
    let mut sim = sonar_clock(8);
    for s in 0..20 {
        let edge = sim.pps(T0_UTC_S + s);
        clock.add_pps(edge, T0_UTC_S + s).unwrap().unwrap();
    }
    let utc = (T0_UTC_S + 19) * S + 400_000_000;
    let t = clock.to_utc(sim.sensor_at(utc), utc + 20_000_000);
    assert_eq!(t.quality, TimeQuality::Pps);
    assert!((t.utc_ns - utc).abs() < 100_000);
    // PPS disabled in the config: always host time.
    assert_eq!(clock.state(sim.sensor_at(utc)), ClockState::Locked);
    let mut off = Clock::new(&TimeConfig { use_pps: false, ..cfg });
    assert_eq!(off.state(0), ClockState::Unlocked);
    assert!(off.add_pps(0, T0_UTC_S).is_none());
    assert_eq!(off.to_utc(0, 1_000).quality, TimeQuality::HostLatency);
}

#[test]
fn a_bad_label_is_an_error_not_a_panic() {
    let mut clock = SensorClock::new(&TimeConfig::default());
    assert_eq!(clock.add_pps(0, i64::MAX), Err(ClockError::Label(i64::MAX)));
}

#[test]
fn pps_edges_are_paired_with_the_second_the_next_message_names() {
    let mut p = PpsPairer::new(LabelOrder::MessageFollowsEdge, 0.95);
    let host = 5_000 * S; // host clock at the edge of T0
    assert_eq!(p.push_edge(host), None);
    // ZDA for T0 arrives 120 ms after its edge.
    assert_eq!(p.push_label(T0_UTC_S * S, host + 120_000_000), Some((host, T0_UTC_S)));
    // A second message for the same second pairs nothing more.
    assert_eq!(p.push_label(T0_UTC_S * S, host + 130_000_000), None);
    // A 10 Hz fix at .1 labels nothing; a message too long after the edge neither.
    p.push_edge(host + S);
    assert_eq!(p.push_label((T0_UTC_S + 1) * S + 100_000_000, host + S + 150_000_000), None);
    assert_eq!(p.push_label((T0_UTC_S + 1) * S, host + 2 * S + 10), None);
    // Announcing receivers: the message comes first.
    let mut q = PpsPairer::new(LabelOrder::MessagePrecedesEdge, 0.95);
    assert_eq!(q.push_label((T0_UTC_S + 2) * S, host + S + 600_000_000), None);
    assert_eq!(q.push_edge(host + 2 * S), Some((host + 2 * S, T0_UTC_S + 2)));
    assert_eq!(q.push_edge(host + 3 * S), None);
}

#[test]
fn paired_host_pps_drives_the_host_clock_fit() {
    // Host monotonic clock 12 ppm slow, booted an hour ago; ZDA 80-300 ms
    // after each edge. Pairs feed the host clock's fit end to end.
    let cfg = TimeConfig::default();
    let mut sim = SimClock::new(9, -(T0_UTC_S * S) + 3600 * S, -12e-6, 5e-6);
    let mut pairer = PpsPairer::new(LabelOrder::MessageFollowsEdge, 0.95);
    let mut clock = SensorClock::new(&cfg);
    for s in 0..30 {
        let edge = sim.pps(T0_UTC_S + s);
        pairer.push_edge(edge);
        let lag = 80_000_000 + (s % 7) * 30_000_000;
        let (e, label) = pairer.push_label((T0_UTC_S + s) * S, edge + lag).unwrap();
        assert_eq!(clock.add_pps(e, label).unwrap(), PpsOutcome::Accepted);
    }
    assert!(max_error_s(&clock, &sim, 5.0, 30.0) < 20e-6);
}
