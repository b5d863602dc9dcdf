//! Criterion benchmark of the Preisach operator (samples/s). Filled in by the foundation issue.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use phaserkit_core::preisach::Preisach;

fn bench(c: &mut Criterion) {
    let n = 100;
    let alpha: Vec<f64> = (0..n).map(|k| k as f64 / n as f64).collect();
    let beta: Vec<f64> = alpha.iter().map(|a| -a).collect();
    let w = vec![1.0; n];
    let mut p = Preisach::from_relays(&alpha, &beta, &w).unwrap();
    let u: Vec<f64> = (0..10_000).map(|k| (k as f64 * 1e-3).sin()).collect();
    let mut y = vec![0.0; u.len()];
    let mut g = c.benchmark_group("preisach");
    g.throughput(Throughput::Elements(u.len() as u64));
    g.bench_function("slow_sine_naive", |b| b.iter(|| p.process_block(&u, &mut y)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
