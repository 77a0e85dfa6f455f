//! Loading and preparing a photogrammetry model: a 1-million-point binary
//! PLY with colours (the target: read + prepare under 1 s), and the
//! same points as ASCII `.xyz` for comparison.
//!
//! `cargo bench -p seafuse-core --bench model_load -- --warm-up-time 1 --measurement-time 3`

use criterion::{Criterion, criterion_group, criterion_main};
use seafuse_core::cloud::{self, PointCloud};
use seafuse_core::registration::{Params, PreparedModel};
use seafuse_sim::testscene::{self, SceneParams};
use std::time::Instant;

fn model_1m() -> PointCloud {
    let mut p = SceneParams::small(1);
    // ~1 M points over the 28 m × 24 m site (2.5 cm spacing, walls included).
    p.model_spacing = 0.027;
    p.beams = 8;
    p.ping_spacing = 2.0;
    let mut model = testscene::generate(&p).model;
    // Georeferenced, as a PG model delivered in UTM would be.
    for q in &mut model.positions {
        q[0] += 456_000.0;
        q[1] += 3_980_000.0;
    }
    model
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let model = model_1m();
    let ply = dir.path().join("wreck.ply");
    let xyz = dir.path().join("wreck.xyz");
    cloud::write_cloud(&ply, &model, None).unwrap();
    cloud::write_cloud(&xyz, &model, None).unwrap();
    let params = Params::default();
    // One timed pass per stage, printed, before criterion's statistics.
    let t = Instant::now();
    let loaded = cloud::read_cloud(&ply).unwrap();
    let read = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let prepared = PreparedModel::new(&loaded, &params).unwrap();
    let prep = t.elapsed().as_secs_f64();
    println!(
        "{} points ({} MB binary PLY): read {read:.3} s, prepare {prep:.3} s, total {:.3} s; {} fine voxels of {:.3} m",
        loaded.len(),
        std::fs::metadata(&ply).unwrap().len() / 1_000_000,
        read + prep,
        prepared.levels[0].points.len(),
        prepared.voxel
    );
    let s = prepared.stages;
    println!(
        "prepare stages: local {:.3} s, spacing {:.3} s, voxel {:.3} s, normals {:.3} s, index {:.3} s, heights {:.3} s, up {:.3} s",
        s.local, s.spacing, s.voxel, s.normals, s.index, s.heights, s.up
    );

    let mut g = c.benchmark_group("model_load");
    g.sample_size(10);
    g.bench_function("binary_ply_1m_read_and_prepare", |b| {
        b.iter(|| {
            let m = cloud::read_cloud(&ply).unwrap();
            PreparedModel::new(&m, &params).unwrap().levels.len()
        })
    });
    g.bench_function("binary_ply_1m_read", |b| b.iter(|| cloud::read_cloud(&ply).unwrap().len()));
    g.bench_function("prepare_1m", |b| {
        b.iter(|| PreparedModel::new(&loaded, &params).unwrap().levels.len())
    });
    g.bench_function("xyz_1m_read", |b| b.iter(|| cloud::read_cloud(&xyz).unwrap().len()));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
