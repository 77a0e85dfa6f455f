//! The daemon's own geodesy and georeferencing, fed with the simulator's
//! true pose, land the simulator's beams on its true points: the two agree
//! on every frame, sign and projection convention.

mod common;

use seafuse_config::GeorefConfig;
use seafuse_core::geodesy::{Utm, UtmZone};
use seafuse_core::georef::{BeamObservation, BeamRange, Georeferencer, PingObservation};
use seafuse_core::pose::{Attitude, NavPose};
use seafuse_sim::{Outlier, Simulation};

/// The projection is the daemon's own; what the simulator adds is the
/// mission frame's linear map onto the grid, which must carry the same
/// convergence and scale as the projection at the origin.
#[test]
fn grid_map_agrees_with_seafuse_geodesy() {
    let utm = Utm::new(UtmZone::new(33, true).unwrap());
    let g = seafuse_sim::geo::GridMap::new(35.821, 14.575, 33);
    let at = utm.forward(35.821, 14.575).unwrap();
    assert!(
        (g.convergence() - at.convergence).abs() < 1e-7,
        "{} {}",
        g.convergence(),
        at.convergence
    );
    assert!((g.scale() - at.scale).abs() < 1e-7);
}

#[test]
fn daemon_georeferencing_of_simulated_pings_hits_the_true_points() {
    let mut s = common::short(6.0);
    s.sonar.mount_rpy_deg = [1.5, -2.0, 0.7];
    s.sonar.lever_arm_m = [0.8, -0.1, 0.35];
    let sim = Simulation::new(s.clone()).unwrap();
    let mut cfg = GeorefConfig { utm_zone: 33, ..GeorefConfig::default() };
    cfg.sonar.lever_arm_m = s.sonar.lever_arm_m;
    cfg.sonar.roll_deg = s.sonar.mount_rpy_deg[0];
    cfg.sonar.pitch_deg = s.sonar.mount_rpy_deg[1];
    cfg.sonar.yaw_deg = s.sonar.mount_rpy_deg[2];
    cfg.ins.lever_arm_m = [0.0, 0.0, 0.0];
    let georef = Georeferencer::new(&cfg);
    let zone = UtmZone::new(33, true).unwrap();
    let mut worst: f64 = 0.0;
    let mut n = 0;
    for i in (0..sim.ping_count()).step_by(5) {
        let (ping, truth) = sim.ping(i).unwrap();
        let t = (ping.stamp.utc_ns - sim.start_utc_ns) as f64 * 1e-9;
        let st = sim.trajectory.at(t);
        let [easting, northing] = sim.grid.to_utm(st.pos.x, st.pos.y);
        let nav = NavPose {
            time_utc_ns: ping.stamp.utc_ns,
            zone,
            easting,
            northing,
            depth: -st.pos.z,
            attitude: Attitude::from_euler(st.roll, st.pitch, st.heading),
            altitude: f64::NAN,
            velocity: None,
        };
        let obs = PingObservation {
            ping: ping.ping,
            time_utc_ns: ping.stamp.utc_ns,
            sound_speed_mps: ping.sound_speed,
            sample_rate_hz: ping.sample_rate,
            beams: ping
                .beams
                .iter()
                .map(|b| BeamObservation {
                    beam: b.beam,
                    angle_rad: f64::from(b.rx_angle),
                    along_angle_rad: 0.0,
                    range: BeamRange::DetectionSample(f64::from(b.detection_sample.unwrap_or(0.0))),
                    quality: b.quality,
                    detected: b.detection_sample.is_some(),
                })
                .collect(),
            ..PingObservation::default()
        };
        let swath = georef.georeference(&obs, &nav).unwrap();
        for (snd, (b, bt)) in swath.soundings.iter().zip(ping.beams.iter().zip(&truth.beams)) {
            if b.detection_sample.is_none() || bt.outlier != Outlier::None {
                continue;
            }
            assert_eq!(snd.beam, b.beam);
            let d = ((snd.easting - bt.point_utm[0]).powi(2)
                + (snd.northing - bt.point_utm[1]).powi(2)
                + (snd.depth - bt.point_utm[2]).powi(2))
            .sqrt();
            // The range noise (one sigma in `uncertainty`) is all that separates them.
            let tol = 6.0 * f64::from(b.uncertainty) + 2e-3;
            assert!(d < tol, "ping {} beam {}: {d:.4} m (tol {tol:.4})", ping.ping, b.beam);
            worst = worst.max(d / f64::from(b.uncertainty).max(1e-3));
            n += 1;
        }
    }
    assert!(n > 5_000, "{n}");
    eprintln!("{n} soundings, worst {worst:.2} sigma");
}
