//! Analytic georeferencing checks: flat seabeds seen with known attitude,
//! mounting and lever arms; one sign convention per test.

use seafuse_config::{GeorefConfig, InsMountingConfig, SonarMountingConfig, UncertaintyConfig};
use seafuse_core::geodesy::{LocalFrame, UTM_K0, Utm, UtmZone};
use seafuse_core::georef::*;
use seafuse_core::pose::{Attitude, NavBuffer, NavPose};
use seafuse_core::sounding::Flags;

const C: f64 = 1500.0;
const T0: i64 = 1_797_062_400_000_000_000;
/// On the central meridian of zone 33: convergence 0, scale exactly k0.
const E_CM: f64 = 500_000.0;
const N0: f64 = 3_975_000.0;

fn zone33() -> UtmZone {
    UtmZone::new(33, true).unwrap()
}

fn nav(
    easting: f64,
    northing: f64,
    depth: f64,
    roll_deg: f64,
    pitch_deg: f64,
    heading_deg: f64,
) -> NavPose {
    NavPose {
        time_utc_ns: T0,
        zone: zone33(),
        easting,
        northing,
        depth,
        attitude: Attitude::from_euler(
            roll_deg.to_radians(),
            pitch_deg.to_radians(),
            heading_deg.to_radians(),
        ),
        altitude: 6.0,
        velocity: None,
    }
}

fn mounted(lever: [f64; 3], rpy_deg: [f64; 3], ins: [f64; 3]) -> GeorefConfig {
    GeorefConfig {
        utm_zone: 33,
        sonar: SonarMountingConfig {
            lever_arm_m: lever,
            roll_deg: rpy_deg[0],
            pitch_deg: rpy_deg[1],
            yaw_deg: rpy_deg[2],
            roll_stabilised: false,
        },
        ins: InsMountingConfig { lever_arm_m: ins },
        ..GeorefConfig::default()
    }
}

fn beam(beam: u16, angle_deg: f64, along_deg: f64, range: BeamRange) -> BeamObservation {
    BeamObservation {
        beam,
        angle_rad: angle_deg.to_radians(),
        along_angle_rad: along_deg.to_radians(),
        range,
        quality: 3,
        detected: true,
    }
}

fn ping(beams: Vec<BeamObservation>) -> PingObservation {
    PingObservation {
        ping: 7,
        time_utc_ns: T0,
        sound_speed_mps: C,
        sample_rate_hz: 0.0,
        beams,
        ..PingObservation::default()
    }
}

fn mm(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-3
}

#[test]
fn flat_seabed_with_roll_heading_and_lever_arms_gives_exact_positions() {
    // Vehicle at 100 m heading east (090°), rolled 10° starboard down, no
    // pitch; sonar 0.5 m forward, 0.2 m starboard, 0.3 m below the
    // reference point; INS at the reference point. Seabed flat at 106.5 m.
    let (roll, seabed, depth) = (10f64.to_radians(), 106.5, 100.0);
    let g = Georeferencer::new(&mounted([0.5, 0.2, 0.3], [0.0; 3], [0.0; 3]));
    let n = nav(E_CM, N0, depth, 10.0, 0.0, 90.0);
    // Sonar in NED worked out by hand: roll about x, then heading east
    // turns forward into east and starboard into south.
    let (sr, cr) = roll.sin_cos();
    let y_rolled = 0.2 * cr - 0.3 * sr;
    let z_rolled = 0.2 * sr + 0.3 * cr;
    let (sonar_n, sonar_e, sonar_d) = (-y_rolled, 0.5, depth + z_rolled);
    let h = seabed - sonar_d;
    let mut beams = Vec::new();
    let mut want = Vec::new();
    for (i, a) in [-60.0f64, -30.0, -10.0, 0.0, 10.0, 30.0, 60.0].iter().enumerate() {
        // In the vertical across-track plane the beam leaves at a - roll
        // from the vertical, towards starboard (south) when positive.
        let off = (a.to_radians() - roll).tan() * h;
        let slant = h / (a.to_radians() - roll).cos();
        beams.push(beam(i as u16, *a, 0.0, BeamRange::TwoWayTravelTime(2.0 * slant / C)));
        want.push((sonar_e, sonar_n - off, off, slant));
    }
    let swath = g.georeference(&ping(beams), &n).unwrap();
    assert_eq!(swath.utm_zone, 33);
    assert_eq!(swath.soundings.len(), 7);
    for (s, (e, nn, across, slant)) in swath.soundings.iter().zip(want) {
        assert!(
            mm(s.easting, E_CM + UTM_K0 * e),
            "beam {}: easting {} vs {}",
            s.beam,
            s.easting,
            E_CM + UTM_K0 * e
        );
        assert!(
            mm(s.northing, N0 + UTM_K0 * nn),
            "beam {}: northing {} vs {}",
            s.beam,
            s.northing,
            N0 + UTM_K0 * nn
        );
        assert!(mm(s.depth, seabed), "beam {}: depth {}", s.beam, s.depth);
        assert!(
            mm(f64::from(s.across), across) && f64::from(s.along).abs() < 1e-3,
            "beam {}",
            s.beam
        );
        assert!(mm(f64::from(s.below_sonar), h) && mm(f64::from(s.range), slant));
        assert_eq!(s.flags, Flags::default());
        assert_eq!(s.quality, 3);
    }
    // The swath pose is the vehicle reference point (here the INS point).
    assert_eq!(swath.pose.easting, E_CM);
    assert!((swath.pose.heading.to_degrees() - 90.0).abs() < 1e-9);
}

#[test]
fn flat_seabed_with_pitch_heading_mounting_and_ins_lever_arm() {
    // Heading 030°, pitch 5° bow up, sonar mounted pitched -5° (so its
    // nadir beam is vertical again), sonar 1 m forward, INS 0.4 m aft and
    // 0.1 m up of the reference point. The nadir beam lands vertically
    // below the sonar, whose position follows from the lever arms.
    let g = Georeferencer::new(&mounted([1.0, 0.0, 0.0], [0.0, -5.0, 0.0], [-0.4, 0.0, -0.1]));
    let n = nav(E_CM, N0, 50.0, 0.0, 5.0, 30.0);
    let p = 5f64.to_radians();
    // Lever from INS to sonar in the vehicle frame: (1.4, 0, 0.1); pitched
    // bow up it rises: forward 1.4 cos p + 0.1 sin p, down -1.4 sin p + 0.1 cos p.
    let fwd = 1.4 * p.cos() + 0.1 * p.sin();
    let down = -1.4 * p.sin() + 0.1 * p.cos();
    let h = 6.0;
    let s =
        g.georeference(&ping(vec![beam(0, 0.0, 0.0, BeamRange::Slant(h))]), &n).unwrap().soundings
            [0];
    let c = 30f64.to_radians();
    assert!(mm(s.easting, E_CM + UTM_K0 * fwd * c.sin()), "{}", s.easting - E_CM);
    assert!(mm(s.northing, N0 + UTM_K0 * fwd * c.cos()), "{}", s.northing - N0);
    assert!(mm(s.depth, 50.0 + down + h));
    assert!(f64::from(s.along).abs() < 1e-6 && f64::from(s.across).abs() < 1e-6);
}

#[test]
fn positive_rotations_and_steering_move_the_nadir_beam_the_documented_way() {
    let n = nav(E_CM, N0, 20.0, 0.0, 0.0, 0.0); // heading north: forward = north
    let nadir = |cfg: GeorefConfig, along_deg: f64, nav: &NavPose| {
        Georeferencer::new(&cfg)
            .georeference(&ping(vec![beam(0, 0.0, along_deg, BeamRange::Slant(10.0))]), nav)
            .unwrap()
            .soundings[0]
    };
    let t = 10f64.to_radians();
    // Sonar pitched up: the nadir beam points forward.
    let s = nadir(mounted([0.0; 3], [0.0, 10.0, 0.0], [0.0; 3]), 0.0, &n);
    assert!(mm(f64::from(s.along), 10.0 * t.sin()) && mm(s.northing - N0, UTM_K0 * 10.0 * t.sin()));
    // Sonar rolled starboard down: the nadir beam points to port (west).
    let s = nadir(mounted([0.0; 3], [10.0, 0.0, 0.0], [0.0; 3]), 0.0, &n);
    assert!(
        mm(f64::from(s.across), -10.0 * t.sin()) && mm(s.easting - E_CM, -UTM_K0 * 10.0 * t.sin())
    );
    // Forward steering: forward.
    let s = nadir(mounted([0.0; 3], [0.0; 3], [0.0; 3]), 10.0, &n);
    assert!(mm(f64::from(s.along), 10.0 * t.sin()));
    // Vehicle pitched bow up: forward, like the mounting.
    let s = nadir(mounted([0.0; 3], [0.0; 3], [0.0; 3]), 0.0, &nav(E_CM, N0, 20.0, 0.0, 10.0, 0.0));
    assert!(mm(f64::from(s.along), 10.0 * t.sin()) && mm(s.depth, 20.0 + 10.0 * t.cos()));
    // Sonar yawed 90° clockwise: its starboard beams point aft.
    let g = Georeferencer::new(&mounted([0.0; 3], [0.0, 0.0, 90.0], [0.0; 3]));
    let s = g
        .georeference(&ping(vec![beam(0, 30.0, 0.0, BeamRange::Slant(10.0))]), &n)
        .unwrap()
        .soundings[0];
    assert!(mm(f64::from(s.along), -5.0) && f64::from(s.across).abs() < 1e-3);
    assert!(mm(s.northing - N0, -UTM_K0 * 5.0));
}

#[test]
fn convergence_is_applied_off_the_central_meridian() {
    // Malta, 0.5° west of the zone 33 central meridian: the exact answer
    // comes from stepping the ground offset on the ellipsoid and projecting.
    let utm = Utm::new(zone33());
    let (lat, lon) = (35.9, 14.5);
    let p = utm.forward(lat, lon).unwrap();
    assert!(p.convergence.to_degrees().abs() > 0.25);
    let g = Georeferencer::new(&mounted([0.0; 3], [0.0; 3], [0.0; 3]));
    let n = nav(p.easting, p.northing, 60.0, 0.0, 0.0, 45.0);
    let s = g
        .georeference(&ping(vec![beam(0, 60.0, 0.0, BeamRange::Slant(10.0))]), &n)
        .unwrap()
        .soundings[0];
    // 60° to starboard of a 045° heading: 8.66 m horizontally towards 135°.
    let d = 10.0 * 60f64.to_radians().sin();
    let b = 135f64.to_radians();
    let (la, lo, _) =
        LocalFrame::new(lat, lon, 0.0).unwrap().to_geodetic([d * b.sin(), d * b.cos(), 0.0]);
    let want = utm.forward(la, lo).unwrap();
    assert!(
        mm(s.easting, want.easting) && mm(s.northing, want.northing),
        "{} {}",
        s.easting - want.easting,
        s.northing - want.northing
    );
}

#[test]
fn ranges_come_from_travel_time_samples_or_slant_and_sound_speed() {
    let mut cfg = mounted([0.0; 3], [0.0; 3], [0.0; 3]);
    let n = nav(E_CM, N0, 10.0, 0.0, 0.0, 0.0);
    let mut p = ping(vec![
        beam(0, 0.0, 0.0, BeamRange::TwoWayTravelTime(0.01)),
        beam(1, 0.0, 0.0, BeamRange::DetectionSample(1000.0)),
        beam(2, 0.0, 0.0, BeamRange::Slant(7.5)),
    ]);
    p.sample_rate_hz = 100_000.0;
    let s = Georeferencer::new(&cfg).georeference(&p, &n).unwrap();
    for x in &s.soundings {
        assert!(mm(f64::from(x.range), 7.5) && mm(x.depth, 17.5), "beam {}", x.beam);
    }
    cfg.sound_speed_override_mps = 1480.0;
    let s = Georeferencer::new(&cfg).georeference(&p, &n).unwrap();
    assert!(mm(f64::from(s.soundings[0].range), 7.4) && mm(f64::from(s.soundings[2].range), 7.5));
    p.sample_rate_hz = 0.0;
    assert!(matches!(
        Georeferencer::new(&cfg).georeference(&p, &n),
        Err(GeorefError::SampleRate { beam: 1, .. })
    ));
    let mut bad = ping(vec![beam(0, 0.0, 0.0, BeamRange::Slant(1.0))]);
    bad.sound_speed_mps = 0.0;
    let g = Georeferencer::new(&mounted([0.0; 3], [0.0; 3], [0.0; 3]));
    assert!(matches!(g.georeference(&bad, &n), Err(GeorefError::SoundSpeed { ping: 7, .. })));
}

#[test]
fn beams_without_detection_are_kept_and_flagged() {
    let g = Georeferencer::new(&mounted([0.5, 0.0, 0.2], [0.0; 3], [0.0; 3]));
    let n = nav(E_CM, N0, 10.0, 0.0, 0.0, 0.0);
    let mut missing = beam(1, 20.0, 0.0, BeamRange::TwoWayTravelTime(0.0));
    missing.detected = false;
    let nan = beam(2, f64::NAN, 0.0, BeamRange::Slant(3.0));
    let s = g
        .georeference(&ping(vec![beam(0, 0.0, 0.0, BeamRange::Slant(5.0)), missing, nan]), &n)
        .unwrap();
    assert_eq!(s.soundings.len(), 3);
    assert!(s.soundings[0].flags.accepted());
    for x in &s.soundings[1..] {
        assert!(x.flags.contains(Flags::NO_DETECTION));
        assert_eq!(x.range, 0.0);
        assert!(x.easting.is_finite() && mm(x.depth, 10.2));
    }
    assert_eq!(s.accepted().count(), 1);
}

#[test]
fn uncertainty_grows_towards_the_outer_beams_and_matches_the_model() {
    let mut cfg = mounted([0.0; 3], [0.0; 3], [0.0; 3]);
    cfg.uncertainty = UncertaintyConfig {
        range_resolution_m: 0.006,
        beam_width_deg: 1.0,
        position_sigma_m: 0.5,
        depth_sigma_m: 0.02,
        roll_sigma_deg: 0.05,
        pitch_sigma_deg: 0.05,
        heading_sigma_deg: 0.1,
    };
    let g = Georeferencer::new(&cfg);
    let n = nav(E_CM, N0, 10.0, 0.0, 0.0, 0.0);
    let h = 6.0;
    let beams: Vec<_> = [0.0f64, 30.0, 60.0]
        .iter()
        .enumerate()
        .map(|(i, a)| beam(i as u16, *a, 0.0, BeamRange::Slant(h / a.to_radians().cos())))
        .collect();
    let s = g.georeference(&ping(beams), &n).unwrap().soundings;
    let nadir = (0.02f64.powi(2) + 0.006f64.powi(2)).sqrt();
    assert!((f64::from(s[0].uncertainty) - nadir).abs() < 1e-6, "{}", s[0].uncertainty);
    // 60°: r = 12, across 10.39: footprint 12 × 0.5° × sin 60°, roll 0.05° × 10.39.
    let a = 60f64.to_radians();
    let r = h / a.cos();
    let want = (0.02f64.powi(2)
        + (0.006 * a.cos()).powi(2)
        + (r * 0.5f64.to_radians() * a.sin()).powi(2)
        + (0.05f64.to_radians() * r * a.sin()).powi(2))
    .sqrt();
    assert!((f64::from(s[2].uncertainty) - want).abs() < 1e-6, "{} vs {want}", s[2].uncertainty);
    assert!(s[0].uncertainty < s[1].uncertainty && s[1].uncertainty < s[2].uncertainty);
    let hz = g.horizontal_uncertainty(&s[0]);
    assert!((0.5..0.51).contains(&hz), "{hz}");
}

#[test]
fn a_ping_between_two_fixes_at_1_5_m_per_s_is_georeferenced_where_it_should() {
    // Heading north at 1.5 m/s; the ping 0.4 s after the first fix sees a
    // seabed 6 m below; the sounding lies 0.6 m north of the first fix
    // (on the grid, times k0) plus the sonar's 0.5 m lever arm.
    let cfg = mounted([0.5, 0.0, 0.0], [0.0; 3], [0.0; 3]);
    let mut buf = NavBuffer::new(&cfg).unwrap();
    for (i, dn) in [(0i64, 0.0), (1, 1.5)] {
        let t = T0 + i * 1_000_000_000;
        buf.push_grid_fix(t, E_CM, N0 + dn).unwrap();
        buf.push_depth(t, 30.0).unwrap();
        buf.push_attitude(t, 0.0, 0.0, 0.0).unwrap();
    }
    let mut p = ping(vec![beam(0, 0.0, 0.0, BeamRange::TwoWayTravelTime(2.0 * 6.0 / C))]);
    p.time_utc_ns = T0 + 400_000_000;
    let pose = buf.pose_at(p.time_utc_ns).unwrap();
    let s = Georeferencer::new(&cfg).georeference(&p, &pose).unwrap();
    let x = s.soundings[0];
    assert!(mm(x.northing, N0 + 0.6 + UTM_K0 * 0.5) && mm(x.easting, E_CM) && mm(x.depth, 36.0));
    assert_eq!(s.time_utc_ns, T0 + 400_000_000);
}

mod flat_seabed_property {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};
    use proptest::prelude::*;

    proptest! {
        /// Any attitude, mounting, lever arms and beam: a flat seabed at a
        /// known depth comes out at that depth and at the horizontal place
        /// an independent rotation library (nalgebra's roll-pitch-yaw)
        /// puts it.
        #[test]
        fn lands_on_the_plane_where_nalgebra_puts_it(
            roll in -20.0f64..20.0, pitch in -20.0f64..20.0, heading in 0.0f64..360.0,
            m_roll in -5.0f64..5.0, m_pitch in -5.0f64..5.0, m_yaw in -180.0f64..180.0,
            lever in proptest::array::uniform3(-1.0f64..1.0), ins in proptest::array::uniform3(-1.0f64..1.0),
            angle in -60.0f64..60.0, along in -5.0f64..5.0,
        ) {
            let depth = 80.0;
            let seabed = 87.0;
            let r_nb = UnitQuaternion::from_euler_angles(roll.to_radians(), pitch.to_radians(), heading.to_radians());
            let r_vs = UnitQuaternion::from_euler_angles(m_roll.to_radians(), m_pitch.to_radians(), m_yaw.to_radians());
            let (a, s) = (angle.to_radians(), along.to_radians());
            let u = Vector3::new(s.sin(), s.cos() * a.sin(), s.cos() * a.cos());
            let dir = r_nb * (r_vs * u);
            prop_assume!(dir.z > 0.3);
            let sonar = r_nb * (Vector3::from(lever) - Vector3::from(ins));
            let range = (seabed - depth - sonar.z) / dir.z;
            prop_assume!(range > 0.5);
            let hit = sonar + dir * range;

            let g = Georeferencer::new(&mounted(lever, [m_roll, m_pitch, m_yaw], ins));
            let n = nav(E_CM, N0, depth, roll, pitch, heading);
            let x = g.georeference(&ping(vec![beam(0, angle, along, BeamRange::Slant(range))]), &n).unwrap().soundings[0];
            prop_assert!(mm(x.depth, seabed), "depth {}", x.depth);
            prop_assert!(mm(x.northing, N0 + UTM_K0 * hit.x), "northing {} vs {}", x.northing - N0, UTM_K0 * hit.x);
            prop_assert!(mm(x.easting, E_CM + UTM_K0 * hit.y), "easting {} vs {}", x.easting - E_CM, UTM_K0 * hit.y);
            // Level-frame distances: the horizontal hit rotated by -heading.
            let (sh, ch) = heading.to_radians().sin_cos();
            let rel = hit - sonar;
            prop_assert!((f64::from(x.along) - (ch * rel.x + sh * rel.y)).abs() < 1e-4);
            prop_assert!((f64::from(x.across) - (-sh * rel.x + ch * rel.y)).abs() < 1e-4);
            prop_assert!((f64::from(x.below_sonar) - rel.z).abs() < 1e-4);
        }
    }
}

#[test]
fn roll_stabilised_7027_angles_are_turned_back_into_the_sonar_frame() {
    use seafuse_core::pipeline::unstabilise;
    // Vehicle rolled 5° starboard down, sonar mounted with a further 2° of
    // roll, flat seabed 6 m below a sonar at the vehicle reference point.
    let depth = 50.0;
    let seabed = depth + 6.0;
    let g = Georeferencer::new(&mounted([0.0; 3], [2.0, 0.0, 0.0], [0.0; 3]));
    let pose = nav(E_CM, N0, depth, 5.0, 0.0, 0.0);
    let sonar_roll = 7f64.to_radians();
    // A stabilised sonar steers its beams to fixed angles from the vertical.
    let earth_angles = [-60.0, -30.0, 0.0, 30.0, 60.0];
    let slant = |deg: f64| 6.0 / f64::to_radians(deg).cos();
    let stabilised = || {
        ping(
            earth_angles
                .iter()
                .enumerate()
                .map(|(i, &a)| beam(i as u16, a, 0.0, BeamRange::Slant(slant(a))))
                .collect(),
        )
    };
    let mut obs = stabilised();
    unstabilise(&mut obs, 0.0, sonar_roll);
    let swath = g.georeference(&obs, &pose).unwrap();
    for (s, &a) in swath.soundings.iter().zip(&earth_angles) {
        let across = 6.0 * f64::to_radians(a).tan();
        assert!(mm(s.depth, seabed), "beam at {a}°: depth {}", s.depth);
        // Heading north: across track is east.
        assert!(mm(s.easting, E_CM + across * UTM_K0), "beam at {a}°: easting {}", s.easting);
        assert!(mm(s.northing, N0), "beam at {a}°: northing {}", s.northing);
    }
    // Taken as sonar-frame angles instead, every beam lands 7° to port:
    // the error a stabilised sonar makes when this is not handled.
    let raw = g.georeference(&stabilised(), &pose).unwrap();
    let nadir = &raw.soundings[2];
    assert!((nadir.easting - (E_CM - 6.0 * sonar_roll.tan() * UTM_K0)).abs() < 0.05, "{nadir:?}");
    // A ping whose applied roll is non-zero was not stabilised: untouched.
    let mut obs = stabilised();
    unstabilise(&mut obs, 0.01, sonar_roll);
    assert_eq!(obs, stabilised());
}

#[test]
fn a_ping_timed_on_host_receive_time_carries_its_timing_uncertainty() {
    let g = Georeferencer::new(&mounted([0.0; 3], [0.0; 3], [0.0; 3]));
    let n = nav(E_CM, N0, 10.0, 0.0, 0.0, 0.0);
    let beams = || {
        vec![
            beam(0, 0.0, 0.0, BeamRange::Slant(6.0)),
            beam(1, 45.0, 0.0, BeamRange::Slant(6.0 * 2f64.sqrt())),
        ]
    };
    let pps = g.georeference(&ping(beams()), &n).unwrap().soundings;
    // 10 ms of timing sigma while rolling at 0.1 rad/s and sinking at 0.2 m/s.
    let host = PingObservation { time_sigma_s: 0.01, motion: [0.1, 0.0, 0.2], ..ping(beams()) };
    let host = g.georeference(&host, &n).unwrap().soundings;
    for (p, h) in pps.iter().zip(&host) {
        let timing = 0.01 * (0.2 + f64::from(p.across) * 0.1);
        let want = (f64::from(p.uncertainty).powi(2) + timing * timing).sqrt();
        assert!((f64::from(h.uncertainty) - want).abs() < 1e-6, "{} vs {want}", h.uncertainty);
        assert!(h.uncertainty > p.uncertainty);
        assert_eq!((h.easting, h.northing, h.depth), (p.easting, p.northing, p.depth));
    }
}
