//! The photogrammetry model: on the surfaces, in its own frame, coloured.

mod common;

use seafuse_sim::Simulation;
use seafuse_sim::photogrammetry::generate;
use seafuse_sim::world::{Surface, Vec3};

#[test]
fn model_points_lie_on_the_wreck_within_the_noise() {
    let mut s = common::short(1.0);
    s.photogrammetry.spacing_m = 0.05;
    s.photogrammetry.yaw_deg = 180.0;
    s.photogrammetry.noise_m = 0.005;
    let sim = Simulation::new(s).unwrap();
    let pg = generate(&sim.scenario, &sim.world, &sim.grid);
    assert!(pg.points.len() > 20_000, "{}", pg.points.len());
    let mut wreck = 0;
    let mut sum_sq = 0.0;
    for (p, surface) in pg.points.iter().zip(&pg.surfaces) {
        let local = Vec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        let m = pg.to_mission(&local);
        let d = sim.world.distance_to(&m, *surface);
        assert!(d < 0.05, "{surface:?} {d}");
        sum_sq += d * d;
        wreck += usize::from(*surface != Surface::Seabed);
    }
    let rms = (sum_sq / pg.points.len() as f64).sqrt();
    assert!(rms < 0.012, "rms {rms}");
    assert!(wreck * 3 > pg.points.len(), "wreck {wreck} of {}", pg.points.len());
    // 180°: the local frame's x axis points west.
    let m = pg.local_to_utm();
    assert!((m[(0, 0)] + 1.0).abs() < 1e-2 && (m[(1, 1)] + 1.0).abs() < 1e-2);
    // The matrix and to_mission agree.
    let q = pg.to_mission(&Vec3::new(1.0, 2.0, 3.0));
    let u = m * nalgebra::Vector4::new(1.0, 2.0, 3.0, 1.0);
    let [e, n] = sim.grid.to_utm(q.x, q.y);
    assert!((u.x - e).abs() < 1e-6 && (u.y - n).abs() < 1e-6);
    assert!((u.z - q.z).abs() < 1e-9);
    // Rust on the wreck is redder than the sand is.
    let (mut red_w, mut red_s, mut nw, mut ns) = (0.0, 0.0, 0.0, 0.0);
    for (c, surface) in pg.colours.iter().zip(&pg.surfaces) {
        let r = f64::from(c[0]) - f64::from(c[2]);
        if *surface == Surface::Seabed {
            (red_s += r, ns += 1.0)
        } else {
            (red_w += r, nw += 1.0)
        };
    }
    assert!(red_w / nw > 40.0 && red_s / ns < 80.0, "{} {}", red_w / nw, red_s / ns);
}
