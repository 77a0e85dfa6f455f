//! Navigation interpolation at ping time.

use proptest::prelude::*;
use seafuse_config::GeorefConfig;
use seafuse_core::geodesy::{LocalFrame, Utm, UtmZone};
use seafuse_core::pose::*;
use std::f64::consts::PI;

const S: i64 = 1_000_000_000;
const T0: i64 = 1_797_062_400 * S;

fn cfg33() -> GeorefConfig {
    GeorefConfig { utm_zone: 33, ..GeorefConfig::default() }
}

fn level(buf: &mut NavBuffer, t: i64, heading: f64) {
    buf.push_attitude(t, 0.0, 0.0, heading).unwrap();
    buf.push_depth(t, 100.0).unwrap();
}

#[test]
fn heading_359_to_1_interpolates_through_north() {
    let mut buf = NavBuffer::new(&cfg33()).unwrap();
    buf.push_grid_fix(T0, 500_000.0, 4_000_000.0).unwrap();
    buf.push_grid_fix(T0 + S, 500_000.0, 4_000_000.0).unwrap();
    level(&mut buf, T0, 359f64.to_radians());
    level(&mut buf, T0 + S, 1f64.to_radians());
    let h = |t: i64| buf.pose_at(t).unwrap().vehicle_pose().heading.to_degrees();
    let mid = h(T0 + S / 2);
    assert!(mid < 1e-9 || (360.0 - mid) < 1e-9, "{mid}");
    assert!((h(T0 + S / 4) - 359.5).abs() < 1e-9, "{}", h(T0 + S / 4));
    assert!((h(T0 + 3 * S / 4) - 0.5).abs() < 1e-9, "{}", h(T0 + 3 * S / 4));
}

#[test]
fn a_ping_between_two_fixes_at_1_5_m_per_s_lands_where_it_should() {
    // Course 060°, 1.5 m/s, fixes one second apart.
    let mut buf = NavBuffer::new(&cfg33()).unwrap();
    let (e0, n0) = (456_789.0, 3_978_123.0);
    let c = 60f64.to_radians();
    buf.push_grid_fix(T0, e0, n0).unwrap();
    buf.push_grid_fix(T0 + S, e0 + 1.5 * c.sin(), n0 + 1.5 * c.cos()).unwrap();
    level(&mut buf, T0, c);
    level(&mut buf, T0 + S, c);
    let p = buf.pose_at(T0 + 370_000_000).unwrap();
    assert!((p.easting - (e0 + 0.555 * c.sin())).abs() < 1e-6);
    assert!((p.northing - (n0 + 0.555 * c.cos())).abs() < 1e-6);
    // Within the extrapolation limit past the last fix: carried on linearly.
    let p = buf.pose_at(T0 + S + 150_000_000).unwrap();
    assert!((p.northing - (n0 + 1.725 * c.cos())).abs() < 1e-6);
    // Beyond it: refused, never guessed.
    match buf.pose_at(T0 + S + 250_000_000) {
        Err(NoNav::PastLast { stream: NavStream::Position, by_s, .. }) => {
            assert!((by_s - 0.25).abs() < 1e-9)
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(buf.pose_at(T0 - 300_000_000), Err(NoNav::BeforeFirst { .. })));
}

#[test]
fn geographic_fixes_interpolate_in_the_grid() {
    // Fixes 1.5 m apart to the north-east, computed exactly on the ellipsoid.
    let cfg = GeorefConfig::default(); // zone from the first fix
    let mut buf = NavBuffer::new(&cfg).unwrap();
    let frame = LocalFrame::new(35.9, 14.4, 0.0).unwrap();
    let (la1, lo1, _) = frame.to_geodetic([1.5 * 0.6, 1.5 * 0.8, 0.0]);
    buf.push_fix(T0, 35.9, 14.4).unwrap();
    buf.push_fix(T0 + S, la1, lo1).unwrap();
    level(&mut buf, T0, 0.0);
    level(&mut buf, T0 + S, 0.0);
    assert_eq!(buf.utm().unwrap().zone(), UtmZone::new(33, true).unwrap());
    let p = buf.pose_at(T0 + S / 2).unwrap();
    let (la, lo, _) = frame.to_geodetic([0.75 * 0.6, 0.75 * 0.8, 0.0]);
    let want = Utm::new(p.zone).forward(la, lo).unwrap();
    assert!((p.easting - want.easting).abs() < 1e-4 && (p.northing - want.northing).abs() < 1e-4);
}

#[test]
fn streams_at_different_rates_are_interpolated_each_on_its_own() {
    let mut buf = NavBuffer::new(&cfg33()).unwrap();
    // Position 1 Hz, depth 5 Hz (a 0.2 m/s descent), attitude 50 Hz with a
    // roll rate of 10°/s, altitude 5 Hz, velocity 2 Hz.
    for i in 0..=3 {
        buf.push_grid_fix(T0 + i * S, 500_000.0 + i as f64, 4_000_000.0).unwrap();
    }
    for i in 0..=15 {
        let t = T0 + i * S / 5;
        buf.push_depth(t, 50.0 + 0.2 * i as f64 / 5.0).unwrap();
        buf.push_altitude(t, 6.0 - 0.1 * i as f64 / 5.0).unwrap();
    }
    for i in 0..=150 {
        buf.push_attitude(T0 + i * S / 50, (10.0 * i as f64 / 50.0).to_radians(), 0.0, 0.0)
            .unwrap();
    }
    for i in 0..=6 {
        buf.push_velocity(T0 + i * S / 2, [1.5, 0.0, 0.1 * i as f64]).unwrap();
    }
    let t = T0 + 1_234_000_000;
    let p = buf.pose_at(t).unwrap();
    assert!((p.easting - 500_001.234).abs() < 1e-6);
    assert!((p.depth - (50.0 + 0.2 * 1.234)).abs() < 1e-9);
    assert!((p.altitude - (6.0 - 0.1 * 1.234)).abs() < 1e-9);
    assert!((p.vehicle_pose().roll.to_degrees() - 12.34).abs() < 1e-6);
    let v = p.velocity.unwrap();
    assert!((v[2] - 0.2 * 1.234).abs() < 1e-9 && (v[0] - 1.5).abs() < 1e-12);
}

#[test]
fn optional_streams_may_be_missing_required_ones_may_not() {
    let mut buf = NavBuffer::new(&cfg33()).unwrap();
    assert_eq!(buf.pose_at(T0), Err(NoNav::Empty(NavStream::Position)));
    buf.push_grid_fix(T0, 500_000.0, 4_000_000.0).unwrap();
    assert_eq!(buf.pose_at(T0), Err(NoNav::Empty(NavStream::Depth)));
    buf.push_depth(T0, 10.0).unwrap();
    assert_eq!(buf.pose_at(T0), Err(NoNav::Empty(NavStream::Attitude)));
    buf.push_attitude(T0, 0.0, 0.0, 0.0).unwrap();
    let p = buf.pose_at(T0 + 100_000_000).unwrap();
    assert!(p.altitude.is_nan() && p.velocity.is_none());
    // Automatic zone: a grid fix cannot be placed before the zone is known.
    let mut auto = NavBuffer::new(&GeorefConfig::default()).unwrap();
    assert_eq!(auto.push_grid_fix(T0, 1.0, 2.0), Err(PoseError::NoZone));
    assert!(matches!(auto.push_depth(T0, f64::NAN), Err(PoseError::NotFinite { .. })));
}

#[test]
fn a_gap_in_a_stream_is_refused() {
    let mut buf = NavBuffer::new(&cfg33()).unwrap();
    buf.push_grid_fix(T0, 500_000.0, 4_000_000.0).unwrap();
    buf.push_grid_fix(T0 + 5 * S, 500_010.0, 4_000_000.0).unwrap();
    for i in 0..=5 {
        level(&mut buf, T0 + i * S, 0.0);
    }
    match buf.pose_at(T0 + 2 * S) {
        Err(NoNav::Gap { stream: NavStream::Position, gap_s, .. }) => assert_eq!(gap_s, 5.0),
        other => panic!("{other:?}"),
    }
    // A fix exactly at the ping needs no interpolation.
    assert_eq!(buf.pose_at(T0 + 5 * S).unwrap().easting, 500_010.0);
}

#[test]
fn late_samples_are_put_in_order_and_history_is_bounded() {
    let mut buf = NavBuffer::new(&cfg33()).unwrap();
    buf.push_grid_fix(T0, 500_000.0, 4_000_000.0).unwrap();
    buf.push_grid_fix(T0 + 2 * S, 500_002.0, 4_000_000.0).unwrap();
    buf.push_grid_fix(T0 + S, 500_001.5, 4_000_000.0).unwrap(); // late
    for i in 0..=2 {
        level(&mut buf, T0 + i * S, 0.0);
    }
    assert!((buf.pose_at(T0 + S / 2).unwrap().easting - 500_000.75).abs() < 1e-9);
    assert!((buf.pose_at(T0 + 3 * S / 2).unwrap().easting - 500_001.75).abs() < 1e-9);
    // An hour at 10 Hz: only nav_history_s (30 s) is kept.
    for i in 0..36_000 {
        let t = T0 + 10 * S + i * S / 10;
        buf.push_grid_fix(t, 500_000.0, 4_000_000.0).unwrap();
        level(&mut buf, t, 0.0);
    }
    assert!(matches!(buf.pose_at(T0 + 3000 * S), Err(NoNav::BeforeFirst { .. })));
    assert!(buf.pose_at(T0 + 3595 * S).is_ok());
}

#[test]
fn slerp_takes_the_short_way_with_roll_and_pitch_too() {
    let a = Attitude::from_euler(0.1, -0.05, 350f64.to_radians());
    let b = Attitude::from_euler(0.1, -0.05, 10f64.to_radians());
    let (r, p, h) = a.slerp(&b, 0.5).to_euler();
    assert!((r - 0.1).abs() < 2e-3 && (p + 0.05).abs() < 2e-3, "{r} {p}");
    assert!(!(0.01..=2.0 * PI - 0.01).contains(&h), "{h}");
}

proptest! {
    #[test]
    fn euler_round_trip(r in -3.1f64..3.1, p in -1.5f64..1.5, h in 0.0f64..(std::f64::consts::TAU - 0.001)) {
        let (r2, p2, h2) = Attitude::from_euler(r, p, h).to_euler();
        prop_assert!((r2 - r).abs() < 1e-9 && (p2 - p).abs() < 1e-9 && (h2 - h).abs() < 1e-9);
    }

    #[test]
    fn rotation_matrix_is_rz_ry_rx(r in -3.1f64..3.1, p in -1.5f64..1.5, h in 0.0f64..(std::f64::consts::TAU - 0.001)) {
        let m = Attitude::from_euler(r, p, h).matrix();
        let (sr, cr) = r.sin_cos();
        let (sp, cp) = p.sin_cos();
        let (sh, ch) = h.sin_cos();
        let rz = [[ch, -sh, 0.0], [sh, ch, 0.0], [0.0, 0.0, 1.0]];
        let ry = [[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]];
        let rx = [[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]];
        let mul = |a: [[f64; 3]; 3], b: [[f64; 3]; 3]| {
            let mut c = [[0.0; 3]; 3];
            for i in 0..3 { for j in 0..3 { for k in 0..3 { c[i][j] += a[i][k] * b[k][j]; } } }
            c
        };
        let want = mul(mul(rz, ry), rx);
        for i in 0..3 { for j in 0..3 { prop_assert!((m[i][j] - want[i][j]).abs() < 1e-12); } }
    }
}

/// An hour at 20 Hz with an unbounded history: the live buffer keeps only
/// its last `MAX_SAMPLES`, a buffer told to hold a whole recording keeps all.
#[test]
fn a_whole_recording_keeps_every_sample_once_told_to() {
    let cfg = GeorefConfig { nav_history_s: f64::from(u32::MAX), ..cfg33() };
    let n: i64 = 72_000;
    let fill = |buf: &mut NavBuffer| {
        for i in 0..n {
            let t = T0 + i * S / 20;
            buf.push_grid_fix(t, 500_000.0 + i as f64 * 0.075, 4_000_000.0).unwrap();
            level(buf, t, 0.0);
        }
    };
    let mut live = NavBuffer::new(&cfg).unwrap();
    fill(&mut live);
    assert!(matches!(live.pose_at(T0 + S), Err(NoNav::BeforeFirst { .. })));
    let kept_from = T0 + (n - MAX_SAMPLES as i64) * S / 20;
    assert!(live.pose_at(kept_from).is_ok());

    let mut whole = NavBuffer::new(&cfg).unwrap();
    whole.hold_samples(3 * n as usize);
    fill(&mut whole);
    let e = whole.pose_at(T0 + S).unwrap().easting;
    assert!((e - (500_000.0 + 20.0 * 0.075)).abs() < 1e-6, "{e}");
}
