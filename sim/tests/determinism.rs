//! Same seed, same bytes; a different seed, different noise.

mod common;

use seafuse_sim::Simulation;

#[test]
fn same_seed_gives_bit_identical_samples() {
    let a = Simulation::new(common::short(8.0)).unwrap();
    let b = Simulation::new(common::short(8.0)).unwrap();
    let (ha, na) = common::digest(&a);
    let (hb, nb) = common::digest(&b);
    assert!(na > 200, "only {na} samples");
    assert_eq!((ha, na), (hb, nb));
}

#[test]
fn another_seed_changes_the_noise_not_the_plan() {
    let a = Simulation::new(common::short(4.0)).unwrap();
    let mut s = common::short(4.0);
    s.seed += 1;
    let b = Simulation::new(s).unwrap();
    assert_eq!(a.ping_count(), b.ping_count());
    assert_ne!(common::digest(&a).0, common::digest(&b).0);
}

#[test]
fn a_fault_on_one_sensor_leaves_the_others_untouched() {
    let a = Simulation::new(common::short(6.0)).unwrap();
    let mut s = common::short(6.0);
    s.faults.push(seafuse_sim::Fault::Dropout {
        sensor: seafuse_sim::SensorId::Dvl,
        start_s: 1.0,
        duration_s: 2.0,
    });
    let b = Simulation::new(s).unwrap();
    assert_eq!(a.ins(), b.ins());
    // Truth holds NaN for beams without a hit, so compare what the sonar sent.
    assert_eq!(a.ping(10).map(|p| p.0), b.ping(10).map(|p| p.0));
    assert!(b.dvl().len() < a.dvl().len());
}

#[test]
fn samples_arrive_in_host_time_order() {
    let sim = Simulation::new(common::load("faults")).unwrap();
    let mut last = i64::MIN;
    let mut kinds = [0usize; 5];
    for s in sim.samples() {
        assert!(s.host_ns() >= last);
        last = s.host_ns();
        kinds[match s {
            seafuse_sim::Sample::Sonar(..) => 0,
            seafuse_sim::Sample::Ins(..) => 1,
            seafuse_sim::Sample::Dvl(_) => 2,
            seafuse_sim::Sample::Pps(_) => 3,
            seafuse_sim::Sample::Event(_) => 4,
        }] += 1;
    }
    assert_eq!(kinds[0], sim.ping_count());
    assert_eq!(kinds[1], sim.ins().len());
    assert_eq!(kinds[2], sim.dvl().len());
    assert_eq!(kinds[3], sim.pps().len());
    assert_eq!(kinds[4], sim.events().len());
}
