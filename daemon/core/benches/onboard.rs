//! The on-board tracker's update: 20,000 new soundings (40 swaths of 500)
//! against a 500,000-point model (the bench scene, sampled denser),
//! warm-started from tracking, through `Tracker::push` (map insert, prune,
//! overlap, deskew, refine, drift fit, covariance, gates). One step = 40
//! swaths, the last one updating. Prints the figures in one line
//! (mean, p50, p99 and max CPU per update over at least 50 updates), then criterion's.
//!
//! cargo bench -p seafuse-core --bench onboard -- --warm-up-time 1 --measurement-time 3

use criterion::{Criterion, criterion_group, criterion_main};
use seafuse_config::OnboardConfig;
use seafuse_core::onboard::{Tracker, UpdateKind};
use seafuse_core::registration::{Params, PreparedModel};
use seafuse_core::sounding::{Flags, Sounding, Swath, VehiclePose};
use seafuse_sim::testscene::{self, SceneParams};
use std::hint::black_box;

fn swath(i: usize, points: &[[f64; 3]]) -> Swath {
    let soundings = points
        .iter()
        .enumerate()
        .map(|(b, p)| Sounding {
            ping: i as u32,
            beam: b as u16,
            easting: p[0],
            northing: p[1],
            depth: -p[2],
            angle: 0.0,
            range: 0.0,
            across: 0.0,
            along: 0.0,
            below_sonar: 0.0,
            quality: 3,
            uncertainty: 0.02,
            flags: Flags::default(),
        })
        .collect();
    Swath {
        ping: i as u32,
        time_utc_ns: i as i64 * 50_000_000,
        pose: VehiclePose::default(),
        utm_zone: 33,
        soundings,
    }
}

fn update(c: &mut Criterion) {
    // The 500,000-point model: the bench scene's model at 37 mm
    // instead of 42 mm (404k points).
    let scene = testscene::generate(&SceneParams { model_spacing: 0.037, ..SceneParams::large(2) });
    let model_points = scene.model.len();
    eprintln!("model points: {model_points}, soundings: {}", scene.soundings.len());
    let params = Params::default();
    let model = PreparedModel::new(&scene.model, &params).unwrap();
    let config = OnboardConfig {
        rate_hz: 0.5,
        map_max_age_s: 2.0,
        // The bench scene is noisier than the simulated MB2250.
        max_inlier_rmse_m: 0.2,
        min_fitness: 0.3,
        ..OnboardConfig::default()
    };
    let prior = Some(scene.truth);
    let mut tracker = Tracker::new(model, Params { prior, ..params }, config);
    let chunks: Vec<&[[f64; 3]]> = scene.soundings.positions.chunks(500).collect();
    let mut i = 0usize;
    let mut next = |tracker: &mut Tracker| {
        let mut last = None;
        for _ in 0..40 {
            let s = swath(i, chunks[i % chunks.len()]);
            i += 1;
            if let Some(u) = tracker.push(&s) {
                last = Some(u);
            }
        }
        last
    };
    for _ in 0..6 {
        if let Some(u) = next(&mut tracker) {
            eprintln!(
                "warm-up: {} {} accepted={} {:?}",
                u.state.name(),
                u.kind,
                u.accepted,
                u.reason
            );
        }
    }
    // CPU time of this thread beside criterion's wall time: the machine the
    // figures come from is shared, and the target is "one core".
    // Only steps whose update ran count (a stretch off the model is not attempted).
    let mut cpu_ms = Vec::new();
    let (mut accepted, mut overlap) = (0usize, 0usize);
    for _ in 0..72 {
        let t0 = thread_cpu_seconds();
        let u = black_box(next(&mut tracker));
        let dt = thread_cpu_seconds() - t0;
        if let Some(u) = u.filter(|u| u.kind != UpdateKind::None) {
            cpu_ms.push(dt * 1e3);
            accepted += usize::from(u.accepted);
            overlap += u.overlap;
        }
    }
    let n = cpu_ms.len().max(1);
    let mean = cpu_ms.iter().sum::<f64>() / n as f64;
    cpu_ms.sort_by(f64::total_cmp);
    // Nearest rank.
    let rank = |q: f64| cpu_ms.get(((q * n as f64).ceil() as usize).clamp(1, n) - 1).copied();
    eprintln!(
        "update CPU per 40 swaths (20,000 new soundings) and one update against a {model_points}-point model: \
         mean {mean:.1} ms, p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms, over {} updates ({accepted} accepted, \
         {:.0} map soundings over the model on average)",
        rank(0.5).unwrap_or(f64::NAN),
        rank(0.99).unwrap_or(f64::NAN),
        cpu_ms.last().copied().unwrap_or(f64::NAN),
        cpu_ms.len(),
        overlap as f64 / n as f64,
    );

    let mut g = c.benchmark_group("onboard");
    g.sample_size(10);
    g.bench_function("update_20k_soundings_vs_500k_model", |b| {
        b.iter(|| black_box(next(&mut tracker).map(|u| u.accepted)))
    });
    g.finish();
    eprintln!("{:?}", tracker.counts());
}

fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime only writes the timespec it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

criterion_group!(benches, update);
criterion_main!(benches);
