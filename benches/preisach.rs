//! Criterion benchmarks of the Preisach operator, reported as samples/s.
//!
//! A 100 x 100 density (the size) on a slow sine (long monotone runs: the in-cell fast
//! path) and on white noise (a reversal nearly every sample), and a relay model with 5050 relays
//! (one per cell, the discrete counterpart) on the same inputs (on the slow sine the relays skip
//! the samples that stay inside a level), and on a slow ramp back and forth. `benches/bench_preisach.py`
//! prints the ratios against scipy's sosfilt and a NumPy relay grid.
//!
//! The inverse (`InversePreisach`) on the same density, for a slow sine target and a
//! band-limited noise target (white noise through a second-order low-pass at 1/50 of the sample
//! rate) spanning 90 % of the output range, beside the forward operator fed the inputs the
//! inverse produces (the same trajectory); `benches/bench_inverse.py` prints the ratio.
use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use phaserkit_core::preisach::{InversePreisach, Preisach};

const N: usize = 100;
const T: usize = 200_000;

fn density() -> Vec<f64> {
    // a smooth bump in (coercive, interaction) coordinates, lower triangle only
    let mut w = vec![0.0; N * N];
    for i in 0..N {
        for j in 0..=i {
            let c = (i - j) as f64 / N as f64;
            let m = (i + j) as f64 / (2 * N) as f64 - 0.5;
            w[i * N + j] = (-(c - 0.1).powi(2) / 0.005 - m * m / 0.05).exp();
        }
    }
    w
}

fn inputs() -> (Vec<f64>, Vec<f64>) {
    let sine = (0..T).map(|k| 0.9 * (2.0 * std::f64::consts::PI * k as f64 / 20_000.0).sin()).collect();
    let mut s = 12345u64;
    let noise = (0..T)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        })
        .collect();
    (sine, noise)
}

fn bench(c: &mut Criterion) {
    let w = density();
    let (sine, noise) = inputs();
    let mut grid = Preisach::from_density(&w, N, -1.0, 1.0).unwrap();
    let (mut a, mut b, mut wt) = (Vec::new(), Vec::new(), Vec::new());
    let h = 2.0 / N as f64;
    for i in 0..N {
        for j in 0..=i {
            a.push(-1.0 + h * (i as f64 + 0.5));
            b.push(-1.0 + h * (j as f64 + 0.5));
            wt.push(w[i * N + j]);
        }
    }
    let mut relays = Preisach::from_relays(&a, &b, &wt).unwrap();
    let mut y = vec![0.0; T];
    let mut g = c.benchmark_group("preisach");
    g.throughput(Throughput::Elements(T as u64));
    g.bench_function("density100_slow_sine", |bch| bch.iter(|| grid.process_block(black_box(&sine), &mut y)));
    g.bench_function("density100_white_noise", |bch| bch.iter(|| grid.process_block(black_box(&noise), &mut y)));
    g.bench_function("relays5050_slow_sine", |bch| bch.iter(|| relays.process_block(black_box(&sine), &mut y)));
    let ramp: Vec<f64> = (0..T).map(|k| 1.8 * ((k as f64 / 50_000.0).fract() - 0.5).abs() * 2.0 - 0.9).collect();
    g.bench_function("relays5050_slow_ramp", |bch| bch.iter(|| relays.process_block(black_box(&ramp), &mut y)));
    g.bench_function("relays5050_white_noise", |bch| bch.iter(|| relays.process_block(black_box(&noise), &mut y)));
    g.finish();
    let mut g = c.benchmark_group("preisach_one_sample");
    g.throughput(Throughput::Elements(1));
    g.bench_function("density100_process", |bch| {
        let mut k = 0usize;
        bch.iter(|| {
            k = (k + 1) % T;
            black_box(grid.process(noise[k]))
        })
    });
    g.finish();
}

/// White noise through a critically damped second-order low-pass at `fc` (cycles per sample),
/// scaled to peak `amp`.
fn band_noise(n: usize, fc: f64, amp: f64) -> Vec<f64> {
    let mut s = 777u64;
    let a = (-2.0 * std::f64::consts::PI * fc).exp();
    let (mut z1, mut z2) = (0.0, 0.0);
    let x: Vec<f64> = (0..n)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let v = (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            z1 = a * z1 + (1.0 - a) * v;
            z2 = a * z2 + (1.0 - a) * z1;
            z2
        })
        .collect();
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    x.iter().map(|v| v * amp / peak).collect()
}

fn bench_inverse(c: &mut Criterion) {
    let w = density();
    let op = Preisach::from_density(&w, N, -1.0, 1.0).unwrap();
    let big = op.total_weight();
    let sine: Vec<f64> = (0..T).map(|k| 0.9 * big * (2.0 * std::f64::consts::PI * k as f64 / 20_000.0).sin()).collect();
    let noise = band_noise(T, 0.02, 0.9 * big);
    let mut g = c.benchmark_group("inverse");
    g.throughput(Throughput::Elements(T as u64));
    for (name, target) in [("slow_sine", &sine), ("band_noise", &noise)] {
        let mut u = vec![0.0; T];
        let mut inv: InversePreisach = op.inverse(0.0).unwrap();
        inv.process_block(target, &mut u);
        let mut fwd = inv.operator().clone();
        let mut y = vec![0.0; T];
        g.bench_function(format!("density100_{name}_forward"), |bch| bch.iter(|| fwd.process_block(black_box(&u), &mut y)));
        let mut out = vec![0.0; T];
        g.bench_function(format!("density100_{name}_inverse"), |bch| {
            bch.iter(|| inv.process_block(black_box(target), &mut out))
        });
    }
    g.finish();
}

criterion_group!(benches, bench, bench_inverse);
criterion_main!(benches);
