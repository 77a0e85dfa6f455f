//! Ray-casting throughput: one 512-beam MB2250 ping over the wreck, and
//! the nominal scenario's first 200 pings end to end (samples + truth).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use seafuse_sim::{Scenario, Simulation};

fn nominal() -> Simulation {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/nominal.toml");
    Simulation::new(Scenario::from_file(&path).unwrap()).unwrap()
}

fn bench(c: &mut Criterion) {
    let sim = nominal();
    // A ping on the first line, when the swath is over the wreck.
    let over_wreck = (0..sim.ping_count())
        .find(|&i| {
            let (_, t) = sim.ping(i).unwrap();
            t.beams.iter().filter(|b| matches!(b.surface, Some(s) if s.code() > 0)).count() > 100
        })
        .unwrap_or(0);
    let mut g = c.benchmark_group("mb2250");
    g.throughput(Throughput::Elements(512));
    g.bench_function("ping_over_wreck_512_beams", |b| b.iter(|| sim.ping(over_wreck)));
    g.bench_function("ping_over_seabed_512_beams", |b| b.iter(|| sim.ping(0)));
    g.finish();
    let mut g = c.benchmark_group("stream");
    g.throughput(Throughput::Elements(200));
    g.sample_size(10);
    g.bench_function("first_200_pings_all_samples", |b| {
        b.iter(|| {
            sim.samples().filter(|s| matches!(s, seafuse_sim::Sample::Sonar(..))).take(200).count()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
