//! The default filter chain on 512-beam MB2250 swaths: soundings per second
//! on one core. Run briefly:
//! `cargo bench -p seafuse --bench filters -- --warm-up-time 1 --measurement-time 3`

#[path = "../tests/filters_crafted/mod.rs"]
mod filters_crafted;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use seafuse::filters::FilterChain;
use seafuse::sounding::Swath;
use seafuse_config::FiltersConfig;

fn default_chain(c: &mut Criterion) {
    // 200 pings over the wreck: seabed, wreck, no-detection beams and
    // injected outliers, as the filters meet them in a survey.
    let swaths: Vec<Swath> = filters_crafted::survey_line(11, 600)
        .into_iter()
        .skip(200)
        .take(200)
        .map(|(s, _)| s)
        .collect();
    let soundings: usize = swaths.iter().map(|s| s.soundings.len()).sum();
    let mut group = c.benchmark_group("filters");
    group.throughput(Throughput::Elements(soundings as u64));
    group.bench_function("default_chain_200_pings_512_beams", |b| {
        b.iter_batched(
            || swaths.clone(),
            |swaths| {
                let mut chain = FilterChain::from_config(&FiltersConfig::default()).unwrap();
                let mut accepted = 0usize;
                for swath in swaths {
                    if let Some(out) = chain.push(swath) {
                        accepted += out.accepted().count();
                    }
                }
                for out in chain.flush() {
                    accepted += out.accepted().count();
                }
                accepted
            },
            criterion::BatchSize::LargeInput,
        )
    });
    group.finish();
}

criterion_group!(benches, default_chain);
criterion_main!(benches);
