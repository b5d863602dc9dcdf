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
    let mut v = VariablePhaser::new(tab, est, Structure::DirectForm1);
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
                    let mut a = VariablePhaser::new(tab.clone(), est.clone(), Structure::DirectForm1);
                    let mut b = VariablePhaser::new(tab, est, Structure::DirectForm1);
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
