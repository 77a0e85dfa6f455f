//! The default filter chain on 512-beam MB2250 swaths: soundings per second
//! on one core. Run briefly:
//! `cargo bench -p seafuse-core --bench filters -- --warm-up-time 1 --measurement-time 3`
//!
//! Two clocks: wall time (criterion's default), and the CPU time of the
//! benchmarking thread (`filters_cpu/…`), which is what one core delivers
//! even on a machine shared with other jobs.

#[path = "../tests/filters_crafted/mod.rs"]
mod filters_crafted;

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use seafuse_config::{FilterKind, FiltersConfig};
use seafuse_core::filters::FilterChain;
use seafuse_core::sounding::Swath;

/// CPU time consumed by the calling thread.
struct ThreadCpu;

fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; the call only fills it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

impl Measurement for ThreadCpu {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        thread_cpu_ns()
    }
    fn end(&self, started: u64) -> u64 {
        thread_cpu_ns().saturating_sub(started)
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, value: &u64) -> f64 {
        *value as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuFormatter
    }
}

struct CpuFormatter;

impl ValueFormatter for CpuFormatter {
    fn scale_values(&self, typical_ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if typical_ns >= 1e6 { (1e-6, "ms cpu") } else { (1e-3, "µs cpu") };
        values.iter_mut().for_each(|v| *v *= factor);
        unit
    }
    fn scale_throughputs(
        &self,
        _typical: f64,
        throughput: &Throughput,
        values: &mut [f64],
    ) -> &'static str {
        let per = match throughput {
            Throughput::Elements(n) | Throughput::Bytes(n) | Throughput::BytesDecimal(n) => {
                *n as f64
            }
        };
        // values are ns per iteration: million elements per CPU second.
        values.iter_mut().for_each(|v| *v = per * 1e3 / *v);
        "Melem/s cpu"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

fn default_chain_cpu(c: &mut Criterion<ThreadCpu>) {
    let swaths: Vec<Swath> = filters_crafted::survey_line(11, 600)
        .into_iter()
        .skip(200)
        .take(200)
        .map(|(s, _)| s)
        .collect();
    let soundings: usize = swaths.iter().map(|s| s.soundings.len()).sum();
    let mut group = c.benchmark_group("filters_cpu");
    group.throughput(Throughput::Elements(soundings as u64));
    group.bench_function("default_chain_200_pings_512_beams", |b| {
        b.iter_batched(
            || swaths.clone(),
            |swaths| {
                let mut chain = FilterChain::from_config(&FiltersConfig::default()).unwrap();
                let n: usize = swaths.into_iter().filter_map(|s| chain.push(s)).count();
                n + chain.flush().len()
            },
            criterion::BatchSize::LargeInput,
        )
    });
    group.finish();
}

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

/// Each filter alone, to see where the chain's time goes.
fn single_filters(c: &mut Criterion) {
    let swaths: Vec<Swath> = filters_crafted::survey_line(11, 600)
        .into_iter()
        .skip(200)
        .take(50)
        .map(|(s, _)| s)
        .collect();
    let soundings: usize = swaths.iter().map(|s| s.soundings.len()).sum();
    let mut group = c.benchmark_group("filters_alone");
    group.throughput(Throughput::Elements(soundings as u64));
    for kind in FilterKind::ALL {
        let mut config = FiltersConfig { order: vec![kind], ..FiltersConfig::default() };
        config.quality.enabled = kind == FilterKind::Quality;
        config.static_box.enabled = kind == FilterKind::Box;
        config.cutoff.enabled = kind == FilterKind::Cutoff;
        config.height.enabled = kind == FilterKind::Height;
        config.slope.enabled = kind == FilterKind::Slope;
        config.spike.enabled = kind == FilterKind::Spike;
        config.density.enabled = kind == FilterKind::Density;
        group.bench_function(kind.name(), |b| {
            b.iter_batched(
                || swaths.clone(),
                |swaths| {
                    let mut chain = FilterChain::from_config(&config).unwrap();
                    let n: usize = swaths.into_iter().filter_map(|s| chain.push(s)).count();
                    n + chain.flush().len()
                },
                criterion::BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

criterion_group!(benches, default_chain, single_filters);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(ThreadCpu);
    targets = default_chain_cpu
}
criterion_main!(benches, cpu);
