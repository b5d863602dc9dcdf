use super::*;
use crate::estimator::Estimator;
use crate::sos::SosCascade;
use std::f64::consts::PI;

fn lead_rows(scale: f64) -> Vec<f64> {
    // Two stable sections whose coefficients vary with `scale`.
    vec![1.0, -0.9 * scale, 0.1, 1.0, -0.95, 0.2, 0.8, -0.5, 0.0, 1.0, -0.6 * scale, 0.0]
}

#[test]
fn equal_designs_equal_fixed_cascade() {
    let mut t = lead_rows(1.0);
    t.extend(lead_rows(1.0));
    let tab = VariableTable::new(&[0.5, 2.0], &t, 2, Interp::Linear).unwrap();
    let est = Estimator::new(EstimatorKind::Instantaneous, 0.0).unwrap();
    let mut v = VariablePhaser::new(tab, est, Structure::DirectForm1).unwrap();
    let mut f = SosCascade::new(&lead_rows(1.0)).unwrap();
    for i in 0..500 {
        let u = (i as f64 * 0.1).sin() * 3.0;
        let (a, b) = (v.process(u), f.process(u));
        assert!((a - b).abs() < 1e-12 * (1.0 + b.abs()), "{i}: {a} vs {b}");
    }
}

/// Every block kernel (wavefront, AVX2, blends, polynomial, generic) against the plain
/// per-sample path, for 1 to 7 sections, 2 and 3 designs, every interpolation, chunked.
#[test]
fn block_kernels_match_the_per_sample_path() {
    let design = |n: usize, r: f64| -> Vec<f64> {
        (0..n)
            .flat_map(|k| {
                let rk = r - 0.05 * k as f64;
                vec![0.5 + 0.1 * k as f64, -0.3, 0.1 * r, 1.0, -2.0 * rk * (0.1 + 0.05 * k as f64).cos(), rk * rk]
            })
            .collect()
    };
    let u: Vec<f64> = (0..1500).map(|i| 2.0 * (i as f64 * 0.013).sin() + 0.3 * (i as f64 * 0.71).sin()).collect();
    for n in 1..=7 {
        for m in [2usize, 3] {
            let amps: Vec<f64> = (0..m).map(|j| 0.5 + j as f64).collect();
            let table: Vec<f64> = (0..m).flat_map(|j| design(n, 0.9 - 0.1 * j as f64)).collect();
            for interp in [Interp::Linear, Interp::Step, Interp::Poly { degree: 2 }] {
                for kind in [EstimatorKind::Instantaneous, EstimatorKind::Reversal { hysteresis: 0.01 }] {
                    let tab = VariableTable::new(&amps, &table, n, interp).unwrap();
                    let est = Estimator::new(kind, 0.5).unwrap();
                    let mut a = VariablePhaser::new(tab.clone(), est.clone(), Structure::DirectForm1).unwrap();
                    let mut b = VariablePhaser::new(tab, est, Structure::DirectForm1).unwrap();
                    let ya: Vec<f64> = u.iter().map(|v| a.process(*v)).collect();
                    let mut yb = vec![0.0; u.len()];
                    for (lo, hi) in [(0, 1), (1, 4), (4, 300), (300, 301), (301, 1500)] {
                        b.process_block(&u[lo..hi], &mut yb[lo..hi]);
                    }
                    for i in 0..u.len() {
                        assert!((ya[i] - yb[i]).abs() <= 1e-10 * (1.0 + ya[i].abs()), "n={n} m={m} {interp:?} {i}: {} vs {}", ya[i], yb[i]);
                    }
                    let (sa, sb) = (a.state(), b.state());
                    for (p, q) in sa.to_vec().iter().zip(sb.to_vec()) {
                        assert!((p - q).abs() <= 1e-10 * (1.0 + p.abs()));
                    }
                }
            }
        }
    }
}

#[test]
fn rejects_unstable_and_non_increasing() {
    let mut t = lead_rows(1.0);
    let mut bad = lead_rows(1.0);
    bad[10] = -2.5; // a1 of section 1 outside the triangle
    t.extend(bad);
    let e = VariableTable::new(&[0.5, 2.0], &t, 2, Interp::Linear).unwrap_err();
    assert!(e.to_string().starts_with("sos_table[1]: section 1: unstable"), "{e}");
    let mut t2 = lead_rows(1.0);
    t2.extend(lead_rows(0.9));
    let e = VariableTable::new(&[2.0, 2.0], &t2, 2, Interp::Linear).unwrap_err();
    assert!(e.to_string().starts_with("amplitudes[1]"), "{e}");
}

#[test]
fn hilbert_leads() {
    let l = 63;
    let w: Vec<f64> = (0..l).map(|k| 0.54 - 0.46 * (2.0 * PI * k as f64 / (l - 1) as f64).cos()).collect();
    let sched = PhaseSchedule::new(&[], &[30.0]).unwrap();
    let mut h = HilbertPhaser::new(&w, sched, None).unwrap();
    let per = 20.0;
    let n = 2000;
    let mut y = vec![0.0; n];
    for i in 0..n {
        y[i] = h.process((2.0 * PI * i as f64 / per).cos());
    }
    // Correlate the last whole periods with cos/sin of the delayed input.
    let d = h.delay() as f64;
    let (mut c, mut s) = (0.0, 0.0);
    for i in 1000..2000 {
        let th = 2.0 * PI * (i as f64 - d) / per;
        c += y[i] * th.cos();
        s += y[i] * th.sin();
    }
    // y ~ cos(th + phi) = cos th cos phi - sin th sin phi: lead means s < 0.
    let phi = (-s).atan2(c).to_degrees();
    assert!((phi - 30.0).abs() < 0.5, "{phi}");
}

/// A small deterministic generator for the randomised tests.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Random schedules: uniform (np.linspace-like), non-uniform, clustered breakpoints.
fn random_breakpoints(g: &mut Lcg, m: usize, kind: usize) -> Vec<f64> {
    let lo = g.next() * 2.0;
    let width = 0.1 + g.next() * 10.0;
    match kind {
        0 => (0..m).map(|j| lo + width * j as f64 / (m - 1).max(1) as f64).collect(),
        1 => {
            let mut x = vec![lo];
            for _ in 1..m {
                let last = *x.last().unwrap();
                x.push(last + 0.01 + g.next() * width);
            }
            x
        }
        _ => {
            // clusters: gaps from 1e-9 to 1 of the range
            let mut x = vec![lo];
            for _ in 1..m {
                let last = *x.last().unwrap();
                let gap = width * 10f64.powf(-9.0 * g.next());
                let next = last + gap;
                x.push(if next > last { next } else { last.next_up() });
            }
            x
        }
    }
}

/// The O(1) segment index picks the segment of the linear search (from every hint), on
/// random schedules, for amplitudes below, on, next to and above every breakpoint.
#[test]
fn segment_index_equals_linear_search() {
    let mut g = Lcg(5);
    for trial in 0..600 {
        let m = 1 + trial % 24;
        let x = random_breakpoints(&mut g, m, trial % 3);
        let idx = segment::SegmentIndex::new(&x);
        let (lo, hi) = (x[0], x[m - 1]);
        let mut probes: Vec<f64> = Vec::new();
        for &b in &x {
            probes.extend([b, b.next_up(), b.next_down(), b + 1e-12 * (hi - lo + 1.0), b - 1e-12 * (hi - lo + 1.0)]);
        }
        for _ in 0..200 {
            probes.push(lo - 1.0 + (hi - lo + 2.0) * g.next());
        }
        probes.extend([lo - 5.0, hi + 5.0, 0.0, -0.0]);
        for a in probes {
            let a = a.max(lo).min(hi);
            let want = segment(&x, a, 0);
            for hint in [0, m / 2, m] {
                assert_eq!(segment(&x, a, hint), want);
            }
            assert_eq!(idx.find(a), want, "trial {trial} m={m} a={a} x={x:?}");
        }
    }
}

/// Designs whose coefficients vary with the amplitude, n sections, at amplitudes `amps`.
fn designs(g: &mut Lcg, n: usize, m: usize) -> Vec<f64> {
    (0..m)
        .flat_map(|_| {
            (0..n)
                .flat_map(|k| {
                    let r = 0.5 + 0.45 * g.next();
                    let w = 0.05 + 0.3 * g.next() + 0.01 * k as f64;
                    vec![0.3 + g.next(), -0.3 * g.next(), 0.1 * g.next(), 1.0, -2.0 * r * w.cos(), r * r]
                })
                .collect::<Vec<f64>>()
        })
        .collect()
}

/// The coefficients the table interpolates are those of the segment of the linear search: the
/// per-sample evaluation against the formula on the old search's segment, bitwise.
#[test]
fn table_eval_uses_the_linear_search_segment() {
    let mut g = Lcg(9);
    for trial in 0..200 {
        let m = 1 + trial % 12;
        let n = 1 + trial % 3;
        let x = random_breakpoints(&mut g, m, trial % 3);
        let raw = designs(&mut g, n, m);
        for interp in [Interp::Linear, Interp::Step] {
            let t = VariableTable::new(&x, &raw, n, interp).unwrap();
            let mut out = vec![[0.0; 5]; n];
            for i in 0..300 {
                let a = if i < 3 * m { x[i / 3] + [0.0, 1e-13, -1e-13][i % 3] } else { x[0] - 1.0 + (x[m - 1] - x[0] + 2.0) * g.next() };
                t.eval(a, &mut out);
                let ac = t.clamp(a);
                let j = segment(&x, ac, 0);
                for k in 0..n {
                    let want: [f64; 5] = match interp {
                        Interp::Linear if m > 1 => {
                            let (d, s) = (t.designs[j * n + k], t.slopes[j * n + k]);
                            std::array::from_fn(|c| d[c] + (ac - x[j]) * s[c])
                        }
                        Interp::Step => t.designs[(if ac >= x[m - 1] { m - 1 } else { j }) * n + k],
                        _ => t.designs[k],
                    };
                    for c in 0..5 {
                        assert_eq!(out[k][c].to_bits(), want[c].to_bits(), "trial {trial} {interp:?} a={a}");
                    }
                }
            }
        }
    }
}

fn input(g: &mut Lcg, n: usize, top: f64) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let env = top * (0.5 + 0.5 * (i as f64 * 0.002).sin());
            env * (i as f64 * 0.05).sin() + 0.05 * top * (g.next() - 0.5)
        })
        .collect()
}

/// Every structure's block kernels against its per-sample path, for 1 to 7 sections, 2 to 17
/// designs (uniform and not), linear and step, chunked; and state round trips.
#[test]
fn block_kernels_of_every_structure_match_the_per_sample_path() {
    let mut g = Lcg(13);
    for trial in 0..84 {
        let n = 1 + trial % 7;
        let m = [2, 3, 9, 17][trial % 4];
        let x = random_breakpoints(&mut g, m, trial % 2);
        let raw = designs(&mut g, n, m);
        let u = input(&mut g, 1200, x[m - 1] * 1.2);
        for interp in [Interp::Linear, Interp::Step] {
            for structure in [Structure::DirectForm1, Structure::TransposedDirectForm2, Structure::DirectForm2] {
                for kind in [EstimatorKind::Instantaneous, EstimatorKind::Reversal { hysteresis: 0.01 }] {
                    let tab = VariableTable::new(&x, &raw, n, interp).unwrap();
                    let est = Estimator::new(kind, x[0]).unwrap();
                    let mut a = VariablePhaser::new(tab.clone(), est.clone(), structure).unwrap();
                    let mut b = VariablePhaser::new(tab, est, structure).unwrap();
                    let ya: Vec<f64> = u.iter().map(|v| a.process(*v)).collect();
                    let mut yb = vec![0.0; u.len()];
                    for (lo, hi) in [(0, 1), (1, 4), (4, 300), (300, 301), (301, 1200)] {
                        b.process_block(&u[lo..hi], &mut yb[lo..hi]);
                        let s = b.state();
                        b.set_state(&s).unwrap();
                    }
                    for i in 0..u.len() {
                        assert!(
                            (ya[i] - yb[i]).abs() <= 1e-9 * (1.0 + ya[i].abs()),
                            "n={n} m={m} {interp:?} {structure:?} {kind:?} {i}: {} vs {}",
                            ya[i],
                            yb[i]
                        );
                    }
                }
            }
        }
    }
}

/// The AVX2 kernels compute, lane for lane, what the portable kernels compute with fused
/// multiply-adds: bitwise equal outputs and states, any chunking (the O(1) runs and the
/// changes of segment, instantaneous and reversal estimates).
#[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
#[test]
fn avx2_kernels_equal_the_portable_ones_bitwise() {
    use super::wavefront::{run_generic, Df1, Df2, Form, Tdf2};
    if !avx2::available() {
        return;
    }
    fn check<const N: usize, F: Form + avx2::FormFma>(g: &mut Lcg, structure: Structure, m: usize, interp: Interp) {
        let x = random_breakpoints(g, m, m % 2);
        let raw = designs(g, N, m);
        let u = input(g, 5000, x[m - 1] * 1.2);
        for kind in [EstimatorKind::Instantaneous, EstimatorKind::Reversal { hysteresis: 0.01 }] {
            let tab = VariableTable::new(&x, &raw, N, interp).unwrap();
            let est = Estimator::new(kind, x[0]).unwrap();
            let mut a = VariablePhaser::new(tab.clone(), est.clone(), structure).unwrap();
            let mut b = VariablePhaser::new(tab, est, structure).unwrap();
            let (mut ya, mut yb) = (vec![0.0; u.len()], vec![0.0; u.len()]);
            let mut i = 0;
            while i < u.len() {
                let e = (i + 1 + (g.next() * 3000.0) as usize).min(u.len());
                a.process_block(&u[i..e], &mut ya[i..e]);
                let _guard = crate::denormal::DenormalGuard::new();
                run_generic::<N, avx2::Fused, F>(&mut b, &u[i..e], &mut yb[i..e]);
                i = e;
            }
            for k in 0..u.len() {
                assert_eq!(ya[k].to_bits(), yb[k].to_bits(), "N={N} m={m} {interp:?} {structure:?} {kind:?} {k}");
            }
            assert_eq!(a.state(), b.state());
        }
    }
    let mut g = Lcg(17);
    for m in [2usize, 3, 5, 9, 17, 40] {
        for interp in [Interp::Linear, Interp::Step] {
            check::<1, Df1>(&mut g, Structure::DirectForm1, m, interp);
            check::<2, Df1>(&mut g, Structure::DirectForm1, m, interp);
            check::<3, Tdf2>(&mut g, Structure::TransposedDirectForm2, m, interp);
            check::<4, Df1>(&mut g, Structure::DirectForm1, m, interp);
            check::<4, Tdf2>(&mut g, Structure::TransposedDirectForm2, m, interp);
            check::<2, Df2>(&mut g, Structure::DirectForm2, m, interp);
            check::<4, Df2>(&mut g, Structure::DirectForm2, m, interp);
        }
    }
}

#[test]
fn pd_coefficients_that_overflow_are_refused_with_or_without_exact() {
    // The example: g = 2 fs w_r / (2 fs + w_r) overflows; exact=False used to pass.
    let sched = PhaseSchedule::new(&[], &[45.0]).unwrap();
    for exact in [true, false] {
        let e = PdPhaser::new(4.995e299, 1e300, 4.995e300, exact, sched.clone(), None).unwrap_err();
        assert!(e.to_string().starts_with("f0_hz, rolloff_hz, fs: the weights"), "{e}");
    }
}

#[test]
fn restored_memory_beyond_its_limit_is_refused_and_the_state_kept() {
    let mut t = lead_rows(1.0);
    t.extend(lead_rows(1.2));
    for structure in [Structure::DirectForm1, Structure::TransposedDirectForm2, Structure::DirectForm2] {
        let tab = VariableTable::new(&[0.5, 2.0], &t, 2, Interp::Linear).unwrap();
        let est = Estimator::new(EstimatorKind::Reversal { hysteresis: 0.01 }, 0.5).unwrap();
        let mut v = VariablePhaser::new(tab, est, structure).unwrap();
        v.process(0.3);
        let before = v.state().to_vec();
        let mut s = before.clone();
        s[5] = 1e308;
        let e = v.set_state_vec(&s).unwrap_err();
        assert!(e.to_string().starts_with("state[5]: |value| must be <= "), "{e}");
        if structure != Structure::DirectForm1 {
            let mut s = before.clone();
            s[7] = 1.0;
            let e = v.set_state_vec(&s).unwrap_err();
            assert!(e.to_string().starts_with("state[7]: must be 0"), "{e}");
        }
        let mut s = before.clone();
        s[1] = 1e300;
        assert!(v.set_state_vec(&s).unwrap_err().to_string().starts_with("state[1]: |value| must be <= 1e+156"));
        assert_eq!(v.state().to_vec(), before);
        // Values at their limits, the largest inputs: finite.
        let lim = v.state_limits().to_vec();
        let mut s = before.clone();
        for (k, l) in lim.iter().enumerate() {
            s[5 + k] = if k % 2 == 0 { *l } else { -*l } * 0.5;
        }
        v.set_state_vec(&s).unwrap();
        for i in 0..5000 {
            let y = v.process(if (i / 7) % 2 == 0 { 1e150 } else { -1e150 });
            assert!(y.is_finite(), "{structure:?} {i}");
        }
    }
}

/// Fuzz finding (seed 7): a design whose only nonzero coefficient is b2 = -7.6e-286 beside one of
/// zeros. The past input x1 of section 0 got the limit 0 (its own state refused); now every value
/// keeps the input scale, and the state the phaser reaches is taken back.
#[test]
fn tiny_coefficients_keep_input_scale_limits() {
    let t = vec![
        0.0, 0.0, 0.0, 1.0, -0.0, 0.0, 0.0, 0.0, -7.632938828445395e-286, 1.0, -0.0, 0.0, //
        0.0, 0.0, 0.0, 1.0, -0.0, 0.0, 0.0, 0.0, 0.0, 1.0, -0.0, 0.0,
    ];
    let tab = VariableTable::new(&[0.0, 8.308145578291434], &t, 2, Interp::Linear).unwrap();
    let est = Estimator::new(EstimatorKind::Reversal { hysteresis: 0.0 }, 0.0).unwrap();
    let mut v = VariablePhaser::new(tab, est, Structure::DirectForm1).unwrap();
    assert!(v.state_limits().iter().all(|&l| l.is_finite() && l >= 1e156), "{:?}", v.state_limits());
    for i in 0..2048 {
        v.process(((i * 7919) % 200) as f64 / 100.0 - 1.0);
    }
    let s = v.state();
    v.set_state(&s).unwrap();
}
