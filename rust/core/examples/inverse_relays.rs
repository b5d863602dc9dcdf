//! A fixed workload for profiling the relay inverse (`valgrind --tool=callgrind`): one relay per
//! cell of an n x n Gaussian-like density, white-noise targets over 90 % of the output range;
//! prints ns/sample of the fastest repeat and a checksum of the inputs. Usage:
//! `inverse_relays [samples] [repeats] [n]`.
use phaserkit_core::preisach::Preisach;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let t: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(200_000);
    let reps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let n: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(100);
    let (mut a, mut b, mut w) = (Vec::new(), Vec::new(), Vec::new());
    let h = 2.0 / n as f64;
    for i in 0..n {
        for j in 0..=i {
            let c = (i - j) as f64 / n as f64;
            let m = (i + j) as f64 / (2 * n) as f64 - 0.5;
            a.push(-1.0 + h * (i as f64 + 0.5));
            b.push(-1.0 + h * (j as f64 + 0.5));
            w.push((-(c - 0.1).powi(2) / 0.005 - m * m / 0.05).exp());
        }
    }
    let p = Preisach::from_relays(&a, &b, &w).unwrap();
    let tw = p.total_weight();
    let mut s = 12345u64;
    let y: Vec<f64> = (0..t)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * 0.9 * tw
        })
        .collect();
    let mut u = vec![0.0; t];
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let mut inv = p.inverse(0.0).unwrap();
        let t0 = std::time::Instant::now();
        inv.process_block(&y, &mut u);
        best = best.min(t0.elapsed().as_secs_f64());
    }
    let sum: f64 = u.iter().sum();
    println!("{:.1} ns/sample, sum {sum:e}", best * 1e9 / t as f64);
}
