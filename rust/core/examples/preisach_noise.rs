//! A fixed workload for instruction and branch profiling of the Preisach operator
//! (`valgrind --tool=cachegrind --cache-sim=no --branch-sim=yes`): a 100 x 100 density driven by
//! white noise or a slow sine; prints the fastest of the repeats. Usage:
//! `preisach_noise [noise|sine] [samples] [repeats] [n]`.
use phaserkit_core::preisach::Preisach;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let kind = args.get(1).map(String::as_str).unwrap_or("noise");
    let t: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(200_000);
    let reps: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let n: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(100);
    let mut w = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let c = (i - j) as f64 / n as f64;
            let m = (i + j) as f64 / (2 * n) as f64 - 0.5;
            w[i * n + j] = (-(c - 0.1).powi(2) / 0.005 - m * m / 0.05).exp();
        }
    }
    let mut s = 12345u64;
    let u: Vec<f64> = (0..t)
        .map(|k| {
            if kind == "sine" {
                0.9 * (2.0 * std::f64::consts::PI * k as f64 / 20_000.0).sin()
            } else {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
            }
        })
        .collect();
    let mut p = Preisach::from_density(&w, n, -1.0, 1.0).unwrap();
    let mut y = vec![0.0; t];
    let mut acc = 0.0;
    // The fastest repeat (a shared machine only ever slows a run down).
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t0 = std::time::Instant::now();
        p.process_block(&u, &mut y);
        best = best.min(t0.elapsed().as_secs_f64());
        acc += y.iter().sum::<f64>();
    }
    println!("{kind}: {:.2} ns/sample  (checksum {acc:.17e})", best / t as f64 * 1e9);
}
