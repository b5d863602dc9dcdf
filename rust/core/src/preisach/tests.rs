use super::*;
#[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
use noisy_run::PORTABLE_ONLY;

/// Relay by relay, the obvious way.
struct Naive {
    a: Vec<f64>,
    b: Vec<f64>,
    w: Vec<f64>,
    r: Vec<f64>,
}
impl Naive {
    fn new(a: &[f64], b: &[f64], w: &[f64]) -> Self {
        Naive { a: a.to_vec(), b: b.to_vec(), w: w.to_vec(), r: vec![-1.0; a.len()] }
    }
    fn step(&mut self, u: f64) -> f64 {
        let mut y = 0.0;
        for k in 0..self.r.len() {
            if u >= self.a[k] {
                self.r[k] = 1.0;
            } else if u <= self.b[k] {
                self.r[k] = -1.0;
            }
            y += self.w[k] * self.r[k];
        }
        y
    }
}

/// process_block (the noisy runs and the in-cell fast path) against one sample
/// at a time through `process`, bitwise, on inputs that exercise every exit of a run:
/// plateaus, NaN, clamping, slow stretches, a small stack that must compact, the first
/// maximum, tops sharing a cell with the entry below (coarse grids), a reversible part;
/// and in random chunks with state round trips.
#[test]
fn noisy_runs_equal_sample_by_sample() {
    // On x86-64 the blocks take the hand-written loop, then the Rust one.
    #[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
    for portable in [false, true] {
        PORTABLE_ONLY.with(|c| c.set(portable));
        noisy_runs_case(5);
        noisy_runs_case(6);
    }
    #[cfg(any(not(target_arch = "x86_64"), feature = "portable"))]
    {
        noisy_runs_case(5);
        noisy_runs_case(6);
    }
}

fn noisy_runs_case(seed: u64) {
    let mut g = Lcg(seed);
    for case in 0..24 {
        let n = [1, 2, 3, 7, 40][case % 5];
        let w: Vec<f64> =
            (0..n * n).map(|k| if k % n <= k / n { g.next() + 0.01 * (case % 2) as f64 } else { 0.0 }).collect();
        let rev: Vec<f64> = (0..n).map(|_| g.next() * (case % 3) as f64).collect();
        let make = || {
            let p = Preisach::from_density_with(&w, Some(&rev), n, -1.0, 1.0).unwrap();
            if case % 4 == 3 {
                p.with_capacity(8).unwrap()
            } else {
                p
            }
        };
        let len = 3000;
        let mut u = Vec::with_capacity(len);
        let mut x: f64 = 0.0;
        while u.len() < len {
            match (g.next() * 6.0) as u32 {
                0 => u.extend(std::iter::repeat(g.next() * 2.4 - 1.2).take(1 + (g.next() * 5.0) as usize)),
                1 => u.push(f64::NAN),
                2 => {
                    // a slow stretch
                    let d = (g.next() - 0.5) * 0.01;
                    for _ in 0..(g.next() * 200.0) as usize {
                        x = (x + d).clamp(-1.3, 1.3);
                        u.push(x);
                    }
                }
                3 => u.push(g.grid(8)),
                _ => {
                    for _ in 0..(g.next() * 300.0) as usize {
                        u.push(g.next() * 2.2 - 1.1);
                    }
                }
            }
        }
        u.truncate(len);
        let mut one = make();
        let ys: Vec<f64> = u.iter().map(|&v| one.process(v)).collect();
        let mut blk = make();
        let mut yb = vec![0.0; len];
        blk.process_block(&u, &mut yb);
        for i in 0..len {
            assert_eq!(ys[i].to_bits(), yb[i].to_bits(), "case {case} sample {i}: {} vs {}", ys[i], yb[i]);
        }
        assert_eq!(one.memory(), blk.memory());
        // random chunks with a state round trip between them
        let mut c = make();
        let mut yc = vec![0.0; len];
        let mut i = 0;
        while i < len {
            let m = (1 + (g.next() * 400.0) as usize).min(len - i);
            c.process_block(&u[i..i + m], &mut yc[i..i + m]);
            let st = c.state();
            let mut d = make();
            d.set_state(&st).unwrap();
            c = d;
            i += m;
        }
        for i in 0..len {
            assert_eq!(ys[i].to_bits(), yc[i].to_bits(), "case {case} chunked, sample {i}");
        }
    }
}

/// A small deterministic generator (no dependencies).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn grid(&mut self, k: u32) -> f64 {
        // Values on a coarse grid so that ties with thresholds are frequent.
        (self.next() * k as f64).floor() / k as f64 * 2.0 - 1.0
    }
}

fn random_relays(g: &mut Lcg, n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut a = Vec::new();
    let mut b = Vec::new();
    let mut w = Vec::new();
    for _ in 0..n {
        let x = g.grid(16);
        let y = g.grid(16);
        a.push(x.max(y));
        b.push(x.min(y));
        w.push(g.next());
    }
    (a, b, w)
}

#[test]
fn relays_match_naive_with_ties() {
    let mut g = Lcg(7);
    for trial in 0..40 {
        let (a, b, w) = random_relays(&mut g, 1 + trial * 3);
        let mut p = Preisach::from_relays(&a, &b, &w).unwrap();
        let mut q = Naive::new(&a, &b, &w);
        let tot: f64 = w.iter().sum();
        let mut u = 0.0;
        for _ in 0..2000 {
            if g.next() < 0.7 {
                u = g.grid(16) * 1.2;
            }
            let y1 = p.process(u);
            let y2 = q.step(u);
            assert!((y1 - y2).abs() <= 1e-12 * tot.max(1e-300), "{y1} vs {y2} at trial {trial}");
        }
        assert!(p.len <= p.capacity());
    }
}

#[test]
fn block_equals_samples_and_state_round_trip() {
    let mut g = Lcg(11);
    let (a, b, w) = random_relays(&mut g, 50);
    let u: Vec<f64> = (0..500).map(|_| g.grid(10)).collect();
    let mut p = Preisach::from_relays(&a, &b, &w).unwrap();
    let mut y1 = vec![0.0; u.len()];
    p.process_block(&u, &mut y1);
    let mut q = Preisach::from_relays(&a, &b, &w).unwrap();
    q.process_block(&u[..200], &mut vec![0.0; 200]);
    let s = q.state();
    let mut r = Preisach::from_relays(&a, &b, &w).unwrap();
    r.set_state(&s).unwrap();
    let mut y2 = vec![0.0; 300];
    r.process_block(&u[200..], &mut y2);
    assert_eq!(&y1[200..], &y2[..]);
    p.reset();
    let mut y3 = vec![0.0; u.len()];
    p.process_block(&u, &mut y3);
    assert_eq!(y1, y3);
}

#[test]
fn bad_state_is_refused_and_leaves_state() {
    let mut p = Preisach::from_density(&[1.0, 0.0, 1.0, 1.0], 2, -1.0, 1.0).unwrap();
    p.process(0.5);
    let before = p.state();
    assert!(p.set_state(&PreisachState { points: vec![0.5, 0.6] }).is_err());
    assert!(p.set_state(&PreisachState { points: vec![2.0] }).is_err());
    assert!(p.set_state(&PreisachState { points: vec![f64::NAN] }).is_err());
    assert_eq!(p.state(), before);
}

#[test]
fn bad_relays_and_densities_are_refused() {
    assert!(Preisach::from_relays(&[0.0], &[1.0], &[1.0]).is_err());
    assert!(Preisach::from_relays(&[1.0], &[0.0], &[-1.0]).is_err());
    assert!(Preisach::from_relays(&[1.0], &[0.0, 0.0], &[1.0]).is_err());
    assert!(Preisach::from_density(&[0.0, 1.0, 0.0, 0.0], 2, 0.0, 1.0).is_err());
    assert!(Preisach::from_density(&[1.0; 3], 2, 0.0, 1.0).is_err());
    assert!(Preisach::from_density(&[1.0], 1, 1.0, 1.0).is_err());
    // Ranges whose keys would overflow (inf * 0 = NaN keys index no cell).
    assert!(Preisach::from_density(&[1.0], 1, -1e308, 1e308).is_err());
    assert!(Preisach::from_density(&[1.0; 4], 2, 0.0, 5e-324).is_err());
    let mut p = Preisach::from_density(&[1.0, 0.0, 1.0, 1.0], 2, -1e307, 1e307).unwrap();
    for u in [-1e307, 1e307, 0.0, -3e306, 5e306, f64::MAX, f64::MIN] {
        assert!(p.process(u).is_finite());
    }
}

/// Subdivide every cell into m x m relays at sub-cell centres (diagonal cells: the sub-cells
/// on or below the diagonal, the diagonal sub-cells counted half).
fn subdivided(w: &[f64], n: usize, lo: f64, hi: f64, m: usize) -> Preisach {
    let h = (hi - lo) / n as f64;
    let (mut a, mut b, mut ww) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..n {
        for j in 0..=i {
            let mass = w[i * n + j];
            for p in 0..m {
                for q in 0..m {
                    let al = lo + h * (i as f64 + (p as f64 + 0.5) / m as f64);
                    let be = lo + h * (j as f64 + (q as f64 + 0.5) / m as f64);
                    let share = if i > j {
                        1.0 / (m * m) as f64
                    } else if p > q {
                        2.0 / (m * m) as f64
                    } else if p == q {
                        1.0 / (m * m) as f64
                    } else {
                        0.0
                    };
                    if share > 0.0 {
                        a.push(al);
                        b.push(be);
                        ww.push(mass * share);
                    }
                }
            }
        }
    }
    Preisach::from_relays(&a, &b, &ww).unwrap()
}

#[test]
fn density_converges_to_subdivided_relays() {
    let n = 4;
    let mut g = Lcg(3);
    let mut w = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            w[i * n + j] = g.next();
        }
    }
    let u: Vec<f64> = (0..400).map(|k| (k as f64 * 0.05).sin() * (1.0 - k as f64 / 500.0) * 1.1).collect();
    let mut p = Preisach::from_density(&w, n, -1.0, 1.0).unwrap();
    let mut y = vec![0.0; u.len()];
    p.process_block(&u, &mut y);
    let mut errs = Vec::new();
    for m in [8, 32] {
        let mut q = subdivided(&w, n, -1.0, 1.0, m);
        let mut z = vec![0.0; u.len()];
        q.process_block(&u, &mut z);
        errs.push(y.iter().zip(&z).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max));
    }
    let tot = p.total_weight();
    assert!(errs[1] < errs[0] * 0.5, "{errs:?}");
    assert!(errs[1] < 0.05 * tot, "{errs:?}");
}

#[test]
fn saturation_and_initial_states() {
    let w = [1.0, 0.0, 2.0, 3.0];
    let p = Preisach::from_density(&w, 2, -1.0, 1.0).unwrap();
    assert_eq!(p.output(), -6.0);
    let mut q = p.clone().with_initial(&Initial::Positive).unwrap();
    assert!((q.output() - 6.0).abs() < 1e-12);
    q.process(-5.0);
    assert!((q.output() + 6.0).abs() < 1e-12);
    let d = p.clone().with_initial(&Initial::Demagnetised { steps: 40 }).unwrap();
    assert!(d.output().abs() < 6.0);
    assert_eq!(d.memory().len(), 40);
}

#[test]
fn relay_basis_matches_density() {
    let n = 5;
    let mut g = Lcg(9);
    let mut w = vec![0.0; n * n];
    let mut tri = Vec::new();
    for i in 0..n {
        for j in 0..=i {
            w[i * n + j] = g.next();
            tri.push(w[i * n + j]);
        }
    }
    let mut u: Vec<f64> = (0..300).map(|_| g.next() * 2.4 - 1.2).collect();
    // Slow decaying oscillations and ramps (the fast in-cell path), then noise again.
    u.extend((0..3000).map(|k| (k as f64 * 0.01).sin() * (1.3 - k as f64 / 3000.0)));
    u.extend((0..300).map(|_| g.next() * 2.4 - 1.2));
    for init in [Initial::Negative, Initial::Positive, Initial::Demagnetised { steps: 12 }] {
        let mut p = Preisach::from_density(&w, n, -1.0, 1.0).unwrap().with_initial(&init).unwrap();
        let mut y = vec![0.0; u.len()];
        p.process_block(&u, &mut y);
        let cells = tri.len();
        let mut basis = vec![0.0; u.len() * cells];
        relay_basis(&u, n, -1.0, 1.0, &init, &mut basis).unwrap();
        for t in 0..u.len() {
            let z: f64 = (0..cells).map(|c| basis[t * cells + c] * tri[c]).sum();
            assert!((z - y[t]).abs() < 1e-12 * p.total_weight(), "{t}: {z} vs {}", y[t]);
        }
    }
}

#[test]
fn big_relay_sets_use_the_blocked_table() {
    let mut g = Lcg(5);
    let n = 3000;
    let mut a = Vec::new();
    let mut b = Vec::new();
    for _ in 0..n {
        let x = g.next() * 2.0 - 1.0;
        let y = g.next() * 2.0 - 1.0;
        a.push(x.max(y));
        b.push(x.min(y));
    }
    let w = vec![1.0; n];
    let mut p = Preisach::from_relays(&a, &b, &w).unwrap();
    if let Kernel::Relays(k) = &*p.kern {
        assert!(k.block > 1);
    }
    let mut q = Naive::new(&a, &b, &w);
    for _ in 0..300 {
        let u = g.next() * 2.2 - 1.1;
        assert!((p.process(u) - q.step(u)).abs() < 1e-9);
    }
}

/// Many tiny models with thresholds and inputs on 5 levels: every tie case shows up.
#[test]
fn tiny_models_match_relay_by_relay() {
    let mut seed = 1u64;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((seed >> 33) % 5) as f64
    };
    for _trial in 0..50000 {
        let nr = 1 + (rnd() as usize) % 5;
        let mut a = vec![];
        let mut b = vec![];
        let mut w = vec![];
        for _ in 0..nr {
            let x = rnd();
            let y = rnd();
            a.push(x.max(y));
            b.push(x.min(y));
            w.push(1.0);
        }
        let mut p = Preisach::from_relays(&a, &b, &w).unwrap();
        let mut r = vec![-1.0; nr];
        let mut us = vec![];
        for _ in 0..30 {
            let u = rnd() - 0.0;
            us.push(u);
            let y1 = p.process(u);
            let mut y2 = 0.0;
            for k in 0..nr {
                if u >= a[k] {
                    r[k] = 1.0
                } else if u <= b[k] {
                    r[k] = -1.0
                }
                y2 += r[k];
            }
            if (y1 - y2).abs() > 1e-9 {
                panic!("a={a:?} b={b:?} u={us:?} y1={y1} y2={y2} mem={:?} keys={:?}", p.memory(), p.st[PAD..PAD + p.len].iter().map(|e| e.key).collect::<Vec<_>>());
            }
        }
    }
}

#[test]
fn relay_basis_rows_are_rows_of_the_basis() {
    use super::relay_basis_rows;
    let u: Vec<f64> = (0..400).map(|k| (k as f64 * 0.07).sin() * (1.0 + 0.3 * (k as f64 * 0.011).cos())).collect();
    let n = 5;
    let cells = n * (n + 1) / 2;
    let mut full = vec![0.0; u.len() * cells];
    relay_basis(&u, n, -1.4, 1.4, &Initial::Negative, &mut full).unwrap();
    let rows: Vec<usize> = (0..400).step_by(7).collect(); // 399, the last sample, included
    let mut got = vec![0.0; rows.len() * cells];
    relay_basis_rows(&u, n, -1.4, 1.4, &Initial::Negative, &[], &rows, &mut got).unwrap();
    for (k, &r) in rows.iter().enumerate() {
        assert_eq!(&got[k * cells..(k + 1) * cells], &full[r * cells..(r + 1) * cells]);
    }
    // an identity section changes nothing; rows out of order or past the end are refused
    let id = [crate::sos::Biquad::IDENTITY];
    relay_basis_rows(&u, n, -1.4, 1.4, &Initial::Negative, &id, &rows, &mut got).unwrap();
    for (k, &r) in rows.iter().enumerate() {
        assert_eq!(&got[k * cells..(k + 1) * cells], &full[r * cells..(r + 1) * cells]);
    }
    assert!(relay_basis_rows(&u, n, -1.4, 1.4, &Initial::Negative, &[], &[3, 2], &mut got[..2 * cells]).is_err());
    assert!(relay_basis_rows(&u, n, -1.4, 1.4, &Initial::Negative, &[], &[400], &mut got[..cells]).is_err());
}

#[test]
fn the_basis_refuses_working_arrays_beyond_its_budget_before_allocating() {
    // n = 4096 asked for 1.1e12 bytes of staircase sums (an abort); sizes whose products
    // overflow usize were a panic. Both are errors naming n, with no allocation.
    for n in [4096, 1 << 31, 1 << 40, usize::MAX] {
        let e = basis_cells(n, None).unwrap_err().to_string();
        assert!(e.starts_with(&format!("n: the basis of a {n} x {n} grid needs ")), "{e}");
        assert!(relay_basis(&[], n, 0.0, 1.0, &Initial::Negative, &mut []).is_err());
        assert!(super::relay_basis_rows(&[0.0], n, 0.0, 1.0, &Initial::Negative, &[], &[0], &mut []).is_err());
    }
    assert_eq!(basis_cells(500, None), Ok(125250));
    assert!(basis_cells(500, Some(4000)).is_err()); // a long initial memory counts too
    assert!(basis_cells(0, None).is_err());
}

/// The relays' in-level run of `process_block` (samples that switch no relay) against one sample
/// at a time through `process` (the general step), bitwise, and against relay by relay: random
/// relay sets with ties and memoryless relays, slow inputs (long runs inside levels), plateaus,
/// thresholds hit exactly, inputs beyond the range, NaN, and noise; random chunks with state
/// round trips between them.
#[test]
fn relay_level_runs_equal_sample_by_sample() {
    let mut g = Lcg(29);
    for trial in 0..60 {
        let (a, mut b, w) = random_relays(&mut g, 1 + trial * 4);
        // Some memoryless relays (alpha == beta), one at the lowest threshold at times.
        for k in 0..a.len() {
            if k % 7 == 3 {
                b[k] = a[k];
            }
        }
        let n = 3000;
        let mut u = Vec::with_capacity(n);
        let mut x = 0.0f64;
        let mut vel = 0.0f64;
        for i in 0..n {
            let r = g.next();
            match (i / 500) % 3 {
                // slow, smooth wandering (a 16-level grid of thresholds: long in-level runs)
                0 => {
                    vel = (vel + (g.next() - 0.5) * 0.004).clamp(-0.02, 0.02);
                    x = (x + vel).clamp(-1.3, 1.3);
                }
                // thresholds hit exactly, plateaus, NaN
                1 => {
                    if r < 0.3 {
                        x = g.grid(16);
                    } else if r < 0.35 {
                        x = f64::NAN;
                    } else if r < 0.5 {
                        x = if x.is_nan() { 0.0 } else { x };
                    } else {
                        x = (if x.is_nan() { 0.0 } else { x }) + (g.next() - 0.5) * 0.05;
                    }
                }
                // noise beyond the range
                _ => x = (g.next() - 0.5) * 3.0,
            }
            u.push(x);
        }
        let mut p = Preisach::from_relays(&a, &b, &w).unwrap();
        let mut naive = Naive::new(&a, &b, &w);
        let tot: f64 = w.iter().sum();
        let y1: Vec<f64> = u.iter().map(|&v| p.process(v)).collect();
        for (i, &v) in u.iter().enumerate() {
            if !v.is_nan() {
                let yn = naive.step(v);
                assert!((y1[i] - yn).abs() <= 1e-12 * tot.max(1e-300), "trial {trial} sample {i}: {} vs {yn}", y1[i]);
            }
        }
        let mut q = Preisach::from_relays(&a, &b, &w).unwrap();
        let mut y2 = vec![0.0; n];
        let mut i = 0;
        while i < n {
            let len = 1 + (g.next() * 400.0) as usize;
            let e = (i + len).min(n);
            q.process_block(&u[i..e], &mut y2[i..e]);
            if g.next() < 0.5 {
                let s = q.state();
                let mut r = Preisach::from_relays(&a, &b, &w).unwrap();
                r.set_state(&s).unwrap();
                q = r;
            }
            i = e;
        }
        for k in 0..n {
            assert_eq!(y1[k].to_bits(), y2[k].to_bits(), "trial {trial} sample {k}: {} vs {}", y1[k], y2[k]);
        }
        assert_eq!(p.state(), q.state(), "trial {trial}");
    }
}

#[test]
fn totals_whose_double_overflows_are_refused() {
    // The examples: one weight of 1e308, two of 1.7e308 (their total is inf).
    let e = Preisach::from_relays(&[1.0], &[0.0], &[1e308]).unwrap_err();
    assert!(e.to_string().starts_with("weight[0]: the running total of the weights reaches 1e+308"), "{e}");
    let e = Preisach::from_relays(&[1.0, 2.0], &[0.0, 0.0], &[4e307, 1.7e308]).unwrap_err();
    assert!(e.to_string().starts_with("weight[1]: the running total of the weights reaches inf"), "{e}");
    let e = Preisach::from_density_with(&[3e307, 0.0, 0.0, 0.0], Some(&[1e307, 1e307]), 2, 0.0, 1.0).unwrap_err();
    assert!(e.to_string().starts_with("reversible[1]: the running total of the cell masses and then"), "{e}");
    // At the limit, the largest swing stays finite.
    let mut p = Preisach::from_relays(&[1.0, 2.0], &[0.0, -1.0], &[MAX_TOTAL_WEIGHT / 2.0, MAX_TOTAL_WEIGHT / 2.0]).unwrap();
    for u in [3.0, -3.0, 1.5, -0.5, 3.0] {
        assert!(p.process(u).is_finite());
    }
}
