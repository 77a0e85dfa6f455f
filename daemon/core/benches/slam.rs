//! The pose graph at the end of a 2-hour survey: 2,160 submaps (5 m each
//! at 1.5 m/s), each new one closing on up to four older ones across the
//! neighbouring line, and the solve of one more update, warm-started from
//! the previous answer as the survey does it. Prints the graph's bytes and
//! what the submaps hold at the cap.
//!
//! cargo bench -p seafuse-core --bench slam -- --warm-up-time 1 --measurement-time 5

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix3, Vector3};
use seafuse_core::slam::{DriftModel, PoseGraph, SlamParams};
use std::hint::black_box;

/// Submaps in 2 hours at 1.5 m/s, 5 m each.
const SUBMAPS: u32 = 2_160;
/// Submaps per survey line (45 m lines).
const PER_LINE: u32 = 9;

fn closures_of(k: u32) -> impl Iterator<Item = (u32, Vector3<f64>, Matrix3<f64>)> {
    // The previous line runs the other way: submap k lies beside the one
    // as far before the turn as k is after it, and its neighbours.
    let line_start = k - k % PER_LINE;
    let mirror = (line_start + line_start).checked_sub(k + 1);
    let info = Matrix3::from_diagonal(&Vector3::new(2e3, 2e3, 4e5));
    (0..4u32).filter_map(move |d| {
        let old = mirror?.checked_sub(d)?;
        let shift = Vector3::new(0.01 * (k % 7) as f64, -0.01 * (k % 5) as f64, 0.002);
        Some((old, shift, info))
    })
}

fn survey(n: u32) -> PoseGraph {
    let drift = DriftModel::default();
    let params = SlamParams::default();
    let mut g = PoseGraph::default();
    for k in 0..n {
        g.add_node(k as i64 * 3_333_000_000, &drift);
        for (old, shift, info) in closures_of(k) {
            g.add_closure(old, k, &shift, &info);
        }
        // Once a line while building it (the bench times the last update).
        if k % PER_LINE == PER_LINE - 1 {
            g.solve(params.solve_tolerance, params.max_solve_iterations);
        }
    }
    g.solve(params.solve_tolerance, params.max_solve_iterations);
    g
}

fn update(c: &mut Criterion) {
    let drift = DriftModel::default();
    let params = SlamParams::default();
    let base = survey(SUBMAPS);
    let submap_bytes = params.max_points * 24;
    eprintln!(
        "graph: {} nodes, {} closures, {} kB; submaps at the cap: {} MB",
        base.len(),
        base.closures(),
        base.bytes() / 1024,
        SUBMAPS as usize * submap_bytes / 1_000_000
    );
    let mut group = c.benchmark_group("slam");
    group.sample_size(20);
    group.bench_function("update_at_2h", |b| {
        b.iter_batched(
            || base.clone(),
            |mut g| {
                let k = g.add_node(SUBMAPS as i64 * 3_333_000_000, &drift);
                for (old, shift, info) in closures_of(k) {
                    g.add_closure(old, k, &shift, &info);
                }
                black_box(g.solve(params.solve_tolerance, params.max_solve_iterations))
            },
            criterion::BatchSize::LargeInput,
        )
    });
    group.finish();
}

criterion_group!(benches, update);
criterion_main!(benches);
