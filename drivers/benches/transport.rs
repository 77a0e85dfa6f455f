//! Sonar TCP source throughput over loopback: bytes from a socket to the
//! consumer of the source's channel, the path every 7k byte takes.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use seafuse_config::SonarTcpConfig;
use seafuse_drivers::transport::{SourceMessage, TcpSource};
use std::time::{Duration, Instant};
use tokio::io::AsyncWriteExt;
use tokio::net::TcpListener;
use tokio::sync::{mpsc, watch};

const BYTES: usize = 32 << 20;

async fn one_run(data: &'static [u8]) -> Duration {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let cfg = SonarTcpConfig {
        name: "sonar".into(),
        address: listener.local_addr().unwrap().to_string(),
        reconnect_initial_s: 0.01,
        reconnect_max_s: 0.1,
    };
    let (tx, mut rx) = mpsc::channel(256);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(TcpSource::new(&cfg).run(tx, stop));
    let (mut sonar, _) = listener.accept().await.unwrap();
    let start = Instant::now();
    let writer = tokio::spawn(async move {
        sonar.write_all(data).await.unwrap();
        sonar
    });
    let mut got = 0;
    while got < data.len() {
        if let Some(SourceMessage::Chunk(c)) = rx.recv().await {
            got += c.bytes.len();
        }
    }
    let elapsed = start.elapsed();
    let _sonar = writer.await.unwrap();
    stop_tx.send(true).unwrap();
    while rx.recv().await.is_some() {}
    task.await.unwrap();
    elapsed
}

fn tcp(c: &mut Criterion) {
    let data: &'static [u8] = Box::leak(vec![0x5Au8; BYTES].into_boxed_slice());
    let rt =
        tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let mut g = c.benchmark_group("transport");
    g.throughput(Throughput::Bytes(BYTES as u64));
    g.sample_size(10);
    g.bench_function("tcp_loopback_32MiB", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                total += rt.block_on(one_run(data));
            }
            total
        })
    });
    g.finish();
}

criterion_group!(benches, tcp);
criterion_main!(benches);
