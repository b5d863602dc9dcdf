//! Criterion benchmarks of the streaming phasers (throughput in samples/s).
//!
//! `cargo bench --bench phaser` (add `-- --quick` for a short run). Groups:
//! * `fixed`: the TDF2 cascade at orders 4 and 8;
//! * `variable`: per-sample estimate + linear interpolation + DF1, orders 4 and 8, with the
//!   instantaneous estimator (the coefficients change every sample) and the reversal estimator;
//!   order 4 over 9 designs (the linear schedule `design.variable_phaser` gives for a measured
//!   phi(A)) in every structure;
//! * `decay`: the same filters on an input that stops (zeros after a burst), to show that the
//!   subnormal range costs nothing;
//! * `hilbert` and `pd`.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use phaserkit_core::estimator::{Estimator, EstimatorKind};
use phaserkit_core::phaser::{HilbertPhaser, Interp, PdPhaser, PhaseSchedule, Structure, VariablePhaser, VariableTable};
use phaserkit_core::sos::SosCascade;
use std::f64::consts::PI;

const N: usize = 100_000;

/// `n` resonant sections with poles at radius r and angle w, a0 = 1.
fn sections(n: usize, r: f64, w: f64) -> Vec<f64> {
    (0..n)
        .flat_map(|k| {
            let rk = r - 0.02 * k as f64;
            vec![0.3, 0.1, -0.1, 1.0, -2.0 * rk * w.cos(), rk * rk]
        })
        .collect()
}

fn variable(n: usize, est: EstimatorKind) -> VariablePhaser {
    let mut t = sections(n, 0.95, 0.05);
    t.extend(sections(n, 0.9, 0.08));
    let tab = VariableTable::new(&[0.5, 2.5], &t, n, Interp::Linear).unwrap();
    VariablePhaser::new(tab, Estimator::new(est, 0.5).unwrap(), Structure::DirectForm1).unwrap()
}

/// Order `2 n` over `m` designs at amplitudes uniform in [0.5, 2.5] (their poles moving with it).
fn variable_m(n: usize, m: usize, est: EstimatorKind, structure: Structure) -> VariablePhaser {
    let amps: Vec<f64> = (0..m).map(|j| 0.5 + 2.0 * j as f64 / (m - 1) as f64).collect();
    let t: Vec<f64> = (0..m).flat_map(|j| sections(n, 0.95 - 0.05 * j as f64 / (m - 1) as f64, 0.05 + 0.03 * j as f64 / (m - 1) as f64)).collect();
    let tab = VariableTable::new(&amps, &t, n, Interp::Linear).unwrap();
    VariablePhaser::new(tab, Estimator::new(est, 0.5).unwrap(), structure).unwrap()
}

fn bench(c: &mut Criterion) {
    let u: Vec<f64> = (0..N).map(|k| 2.0 * (k as f64 * 1e-3).sin() + 0.3 * (k as f64 * 0.37).sin()).collect();
    let burst: Vec<f64> = (0..N).map(|k| if k < 100 { (k as f64 * 0.3).sin() } else { 0.0 }).collect();
    let mut y = vec![0.0; N];

    let mut g = c.benchmark_group("fixed");
    g.throughput(Throughput::Elements(N as u64));
    for order in [4usize, 8] {
        let mut f = SosCascade::new(&sections(order / 2, 0.95, 0.05)).unwrap();
        g.bench_function(format!("order{order}"), |b| b.iter(|| f.process_block(&u, &mut y)));
    }
    g.finish();

    let mut g = c.benchmark_group("variable");
    g.throughput(Throughput::Elements(N as u64));
    for order in [4usize, 8] {
        let mut v = variable(order / 2, EstimatorKind::Instantaneous);
        g.bench_function(format!("order{order}_instantaneous"), |b| b.iter(|| v.process_block(&u, &mut y)));
        let mut v = variable(order / 2, EstimatorKind::Reversal { hysteresis: 0.01 });
        g.bench_function(format!("order{order}_reversal"), |b| b.iter(|| v.process_block(&u, &mut y)));
    }
    for (name, structure) in
        [("df1", Structure::DirectForm1), ("df2", Structure::DirectForm2), ("tdf2", Structure::TransposedDirectForm2)]
    {
        let mut v = variable_m(2, 9, EstimatorKind::Reversal { hysteresis: 0.01 }, structure);
        g.bench_function(format!("order4_m9_reversal_{name}"), |b| b.iter(|| v.process_block(&u, &mut y)));
    }
    let mut v = variable_m(2, 9, EstimatorKind::Instantaneous, Structure::DirectForm1);
    g.bench_function("order4_m9_instantaneous_df1", |b| b.iter(|| v.process_block(&u, &mut y)));
    g.finish();

    let mut g = c.benchmark_group("decay");
    g.throughput(Throughput::Elements(N as u64));
    let mut f = SosCascade::new(&sections(2, 0.999, 0.01)).unwrap();
    g.bench_function("fixed_order4_burst_then_zeros", |b| {
        b.iter(|| {
            f.reset();
            f.process_block(&burst, &mut y)
        })
    });
    let mut v = variable(2, EstimatorKind::Instantaneous);
    g.bench_function("variable_order4_burst_then_zeros", |b| {
        b.iter(|| {
            v.reset();
            v.process_block(&burst, &mut y)
        })
    });
    g.finish();

    let mut g = c.benchmark_group("other");
    g.throughput(Throughput::Elements(N as u64));
    let l = 63;
    let w: Vec<f64> = (0..l).map(|k| 0.54 - 0.46 * (2.0 * PI * k as f64 / (l - 1) as f64).cos()).collect();
    let mut h = HilbertPhaser::new(&w, PhaseSchedule::new(&[], &[30.0]).unwrap(), None).unwrap();
    g.bench_function("hilbert63_fixed", |b| b.iter(|| h.process_block(&u, &mut y)));
    let est = Estimator::new(EstimatorKind::Reversal { hysteresis: 0.01 }, 0.5).unwrap();
    let sched = PhaseSchedule::new(&[0.5, 2.5], &[10.0, 40.0]).unwrap();
    let mut p = PdPhaser::new(1.0, 1000.0, 10.0, true, sched, Some(est)).unwrap();
    g.bench_function("pd_variable", |b| b.iter(|| p.process_block(&u, &mut y)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
