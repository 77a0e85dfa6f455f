//! Registration speed: loading + preparing a 1-million-point binary PLY
//! model, a cold registration of the bench scene, and the on-board warm
//! start (20,000 new soundings against a ~500,000-point model).
//!
//! cargo bench -p seafuse-core --bench registration -- --warm-up-time 1 --measurement-time 3

use criterion::{Criterion, criterion_group, criterion_main};
use seafuse_core::cloud::{self, PointCloud};
use seafuse_core::registration::{self, Params, PreparedModel};
use seafuse_sim::testscene::{self, SceneParams};
use std::hint::black_box;

fn load_and_prepare(c: &mut Criterion) {
    let mut p = SceneParams::large(1);
    // ~1.0 million model points.
    p.model_spacing = 0.027;
    p.beams = 8;
    let scene = testscene::generate(&p);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.ply");
    cloud::write_ply(&path, &scene.model, None).unwrap();
    eprintln!("model points: {}", scene.model.len());
    let params = Params::default();
    let mut g = c.benchmark_group("model");
    g.sample_size(10);
    g.bench_function("load_1m_binary_ply", |b| {
        b.iter(|| black_box(cloud::read_ply(&path).unwrap().len()))
    });
    let loaded = cloud::read_ply(&path).unwrap();
    g.bench_function("prepare_1m", |b| {
        b.iter(|| black_box(PreparedModel::new(&loaded, &params).unwrap().levels.len()))
    });
    g.bench_function("load_and_prepare_1m", |b| {
        b.iter(|| {
            let m = cloud::read_ply(&path).unwrap();
            black_box(PreparedModel::new(&m, &params).unwrap().levels.len())
        })
    });
    g.finish();
}

fn register_and_refine(c: &mut Criterion) {
    let p = SceneParams::large(2);
    let scene = testscene::generate(&p);
    eprintln!("model points: {}, soundings: {}", scene.model.len(), scene.soundings.len());
    let params = Params::default();
    let model = PreparedModel::new(&scene.model, &params).unwrap();
    let reg = registration::register(&model, &scene.soundings, &params).unwrap();
    let (rot, trans) = testscene::errors(&scene, &reg.transform);
    eprintln!(
        "cold register: rotation error {rot:.4} deg, translation error {trans:.4} m, {:?}",
        reg.seconds
    );

    // 20,000 consecutive soundings (about one pass over the wreck).
    let start = scene.soundings.len() / 2 - 10_000;
    let recent =
        PointCloud::from_positions(scene.soundings.positions[start..start + 20_000].to_vec());
    let warm = registration::refine(&model, &recent, &reg.transform, &params).unwrap();
    let (rot, trans) = testscene::errors(&scene, &warm.transform);
    eprintln!(
        "warm start: rotation error {rot:.4} deg, translation error {trans:.4} m, {:?}",
        warm.seconds
    );

    // CPU time of this thread, beside criterion's wall time: the machine
    // the figures come from is shared, and the target is "one core".
    let runs = 20;
    let t0 = thread_cpu_seconds();
    for _ in 0..runs {
        black_box(registration::refine(&model, &recent, &reg.transform, &params).unwrap());
    }
    eprintln!(
        "warm start: {:.1} ms CPU per update",
        (thread_cpu_seconds() - t0) / runs as f64 * 1e3
    );

    let mut g = c.benchmark_group("registration");
    g.sample_size(10);
    g.bench_function("register_cold_bench_scene", |b| {
        b.iter(|| {
            black_box(
                registration::register(&model, &scene.soundings, &params).unwrap().metrics.fitness,
            )
        })
    });
    g.bench_function("refine_20k_vs_model", |b| {
        b.iter(|| {
            black_box(
                registration::refine(&model, &recent, &reg.transform, &params)
                    .unwrap()
                    .metrics
                    .fitness,
            )
        })
    });
    g.finish();
}

fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime only writes the timespec it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

criterion_group!(benches, load_and_prepare, register_and_refine);
criterion_main!(benches);
