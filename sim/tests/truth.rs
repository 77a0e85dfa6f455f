//! Truth is consistent with the world and with the sensors' reports.

mod common;

use seafuse_sim::mission::{ned_to_enu, rotation_zyx};
use seafuse_sim::truth::read_true_soundings;
use seafuse_sim::world::{Surface, Vec3};
use seafuse_sim::{Outlier, Sample, Simulation};

fn mission_point(sim: &Simulation, utm: [f64; 3]) -> Vec3 {
    let [x, y] = sim.grid.from_utm(utm[0], utm[1]);
    Vec3::new(x, y, -utm[2])
}

#[test]
fn true_soundings_lie_on_the_surface_they_name() {
    let sim = Simulation::new(common::short(10.0)).unwrap();
    let (mut seabed, mut wreck) = (0, 0);
    for i in 0..sim.ping_count() {
        let (_, truth) = sim.ping(i).unwrap();
        for b in &truth.beams {
            let Some(surface) = b.surface else { continue };
            let p = mission_point(&sim, b.point_utm);
            let d = sim.world.distance_to(&p, surface);
            assert!(d < 1e-6, "ping {} beam {} {surface:?}: {d} m off", truth.ping, b.beam);
            if surface == Surface::Seabed { seabed += 1 } else { wreck += 1 }
        }
    }
    assert!(seabed > 10_000 && wreck > 1_000, "seabed {seabed} wreck {wreck}");
}

/// What a georeferencing stage would do with the documented conventions,
/// fed with the true pose: it must land on the true point.
#[test]
fn documented_conventions_reproduce_the_true_points() {
    let mut s = common::short(6.0);
    s.sonar.mount_rpy_deg = [1.5, -2.0, 0.7];
    s.sonar.lever_arm_m = [0.8, -0.1, 0.35];
    s.sonar.reported_sound_speed_mps = None;
    let sim = Simulation::new(s.clone()).unwrap();
    let t0 = sim.start_utc_ns;
    let mount = rotation_zyx(
        s.sonar.mount_rpy_deg[2].to_radians(),
        s.sonar.mount_rpy_deg[1].to_radians(),
        s.sonar.mount_rpy_deg[0].to_radians(),
    );
    let mut checked = 0;
    for i in (0..sim.ping_count()).step_by(7) {
        let (ping, truth) = sim.ping(i).unwrap();
        let st = sim.trajectory.at((ping.stamp.utc_ns - t0) as f64 * 1e-9);
        let r = st.body_to_ned();
        let sonar = st.pos + ned_to_enu(&(r * Vec3::from(s.sonar.lever_arm_m)));
        for (b, bt) in ping.beams.iter().zip(&truth.beams) {
            let (Some(sample), Outlier::None) = (b.detection_sample, bt.outlier) else { continue };
            let range = f64::from(sample) / ping.sample_rate * ping.sound_speed / 2.0;
            let theta = f64::from(b.rx_angle);
            let dir = ned_to_enu(&(r * mount * Vec3::new(0.0, theta.sin(), theta.cos())));
            let p = sonar + dir * range;
            let truth_p = mission_point(&sim, bt.point_utm);
            // Range noise is a few cm at most (1 sigma), plus f32 sample rounding.
            let err = (p - truth_p).norm();
            let tol = 6.0 * f64::from(b.uncertainty) + 1e-3;
            assert!(err < tol, "ping {} beam {}: {err} m (tol {tol})", ping.ping, b.beam);
            assert!(((p - sonar).norm() - range).abs() < 1e-9);
            checked += 1;
        }
    }
    assert!(checked > 5_000, "{checked}");
}

#[test]
fn injected_outlier_counts_match_the_rates() {
    let mut s = common::short(12.0);
    s.sonar.spike_rate = 0.01;
    s.sonar.water_column_rate = 0.005;
    s.sonar.nadir_rate = 0.3;
    let nadir_half = s.sonar.nadir_half_angle_deg.to_radians();
    let sim = Simulation::new(s.clone()).unwrap();
    let c = sim.counts();
    let check = |what: &str, n: u64, trials: u64, p: f64| {
        let mean = trials as f64 * p;
        let sd = (mean * (1.0 - p)).sqrt();
        assert!(
            (n as f64 - mean).abs() < 5.0 * sd,
            "{what}: {n} injected, expected {mean:.0} +- {sd:.0} of {trials}"
        );
    };
    assert!(c.nadir_hits > 1000);
    check("nadir", c.nadir, c.nadir_hits, s.sonar.nadir_rate);
    let others = c.hits - c.nadir;
    check("spike", c.spikes, others, s.sonar.spike_rate);
    check("water column", c.water_column, others, s.sonar.water_column_rate);
    // Nadir artefacts only near nadir, and every outlier's range really is off.
    for i in 0..sim.ping_count() {
        let (ping, truth) = sim.ping(i).unwrap();
        for (b, bt) in ping.beams.iter().zip(&truth.beams) {
            match bt.outlier {
                Outlier::Nadir => {
                    assert!(f64::from(b.rx_angle).abs() <= nadir_half + 1e-6);
                    assert!(bt.measured_range < bt.true_range * 0.93);
                }
                Outlier::Spike => {
                    let off = (bt.measured_range - bt.true_range).abs();
                    assert!(off >= 0.29 || bt.measured_range <= s.sonar.min_range_m + 1e-9);
                }
                Outlier::WaterColumn => assert!(
                    bt.measured_range < bt.true_range * 0.86,
                    "{} {}",
                    bt.measured_range,
                    bt.true_range
                ),
                Outlier::None => {}
            }
        }
    }
}

#[test]
fn nav_error_is_what_the_ins_reported_minus_the_truth() {
    let mut s = common::short(20.0);
    s.ins.current_bias_mps = [0.05, -0.02];
    let sim = Simulation::new(s).unwrap();
    let t0 = sim.start_utc_ns;
    for (ins, err) in sim.ins() {
        let st = sim.trajectory.at((ins.stamp.utc_ns - t0) as f64 * 1e-9);
        // Errors are true metres east / north (the mission frame), not grid.
        let [x, y] = sim.grid.from_utm(ins.easting, ins.northing);
        let (e, n) = (x - st.pos.x, y - st.pos.y);
        assert!((e - err.error_east).abs() < 1e-6 && (n - err.error_north).abs() < 1e-6);
        assert!((ins.depth + st.pos.z - err.error_depth).abs() < 1e-9);
        // lat/lon and easting/northing agree.
        let (e2, n2) = seafuse_sim::geo::to_utm(ins.lat_deg, ins.lon_deg, sim.utm_zone);
        assert!((e2 - ins.easting).abs() < 1e-4 && (n2 - ins.northing).abs() < 1e-4);
    }
    // The current bias dominates after 20 s: 1 m east, 0.4 m south.
    let (_, last) = sim.ins().last().unwrap();
    assert!((last.error_east - 1.0).abs() < 0.1, "{}", last.error_east);
    assert!((last.error_north + 0.4).abs() < 0.1, "{}", last.error_north);
}

#[test]
fn altitude_swings_over_the_wreck() {
    let sim = Simulation::new(common::short(25.0)).unwrap();
    let alt: Vec<f64> = sim.dvl().iter().filter_map(|d| d.altitude).collect();
    let (lo, hi) = alt.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    assert!(lo < 5.0 && hi > 6.5, "altitude {lo}..{hi}");
}

#[test]
fn truth_files_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Simulation::new(common::short(3.0)).unwrap();
    let summary = seafuse_sim::write_run(&sim, dir.path()).unwrap();
    let rows = read_true_soundings(&dir.path().join("soundings.bin")).unwrap();
    assert_eq!(rows.len() as u64, summary.counts.beams);
    assert_eq!(rows.len(), sim.ping_count() * 512);
    let outliers = rows.iter().filter(|r| r.outlier != Outlier::None).count();
    let listed =
        std::fs::read_to_string(dir.path().join("outliers.csv")).unwrap().lines().count() - 1;
    assert_eq!(outliers, listed);
    // The first ping in the file is the first the sonar delivered.
    let first = sim.samples().find_map(|s| match s {
        Sample::Sonar(p, t) => Some((p, t)),
        _ => None,
    });
    let (p, t) = first.unwrap();
    assert_eq!(rows[0].ping, p.ping);
    let b = t.beams.iter().find(|b| b.surface.is_some()).unwrap();
    let r = rows.iter().find(|r| r.beam == b.beam && r.ping == p.ping).unwrap();
    assert_eq!(r.easting, b.point_utm[0]);
    let ply = std::fs::read(dir.path().join("photogrammetry.ply")).unwrap();
    let header_end = ply.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    assert_eq!(ply.len() - header_end, summary.pg_points * 15);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(json["counts"]["pings"], sim.ping_count() as u64);
    let mut corrupt = std::fs::read(dir.path().join("soundings.bin")).unwrap();
    corrupt.truncate(corrupt.len() - 3);
    std::fs::write(dir.path().join("bad.bin"), corrupt).unwrap();
    let err = read_true_soundings(&dir.path().join("bad.bin")).unwrap_err().to_string();
    assert!(err.contains("bad.bin") && err.contains("truncated"), "{err}");
}
