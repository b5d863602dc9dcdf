//! The relay kernel: a finite set of relays, their Everett function from a prefix-sum table
//! over (alpha class, beta class), and the constructor [`Preisach::from_relays`].

use super::stack::{Ops, Slot, KIND};
use super::{check_len, check_total, Kernel, Preisach, RELAY_TABLE_LIMIT};
use crate::denormal::flushed;
use crate::error::{check_finite, Error};

#[derive(Debug)]
pub(super) struct RelayKernel {
    /// Distinct alpha values, ascending.
    pub(super) au: Vec<f64>,
    /// Distinct beta values, ascending.
    pub(super) bu: Vec<f64>,
    /// Every `block`-th alpha class row of the prefix table, each `bu.len() + 1` wide:
    /// `table[r * stride + j] = sum w_k [alpha class of k < r * block] [beta class of k < j]`.
    pub(super) table: Vec<f64>,
    pub(super) stride: usize,
    pub(super) block: usize,
    /// Relays sorted by alpha class (CSR by alpha class), for the rows between tabulated ones.
    pub(super) start: Vec<usize>,
    pub(super) rel_beta: Vec<usize>,
    pub(super) rel_w: Vec<f64>,
    /// Relays with alpha == beta are memoryless (+1 iff u >= alpha: the up rule wins at
    /// equality), kept apart: distinct thresholds ascending and the cumulative weight
    /// `diag_cum[k] = sum of weights with threshold < diag_t[k]` (length + 1).
    pub(super) diag_t: Vec<f64>,
    pub(super) diag_cum: Vec<f64>,
}

impl RelayKernel {
    #[inline(always)]
    pub(super) fn key_max(&self, v: f64) -> f64 {
        self.au.partition_point(|&a| a <= v) as f64
    }
    #[inline(always)]
    pub(super) fn key_min(&self, v: f64) -> f64 {
        self.bu.partition_point(|&b| b < v) as f64
    }
    /// Class of `v` among the memoryless thresholds: how many are <= v.
    #[inline(always)]
    pub(super) fn diag_class(&self, v: f64) -> usize {
        if self.diag_t.is_empty() {
            0
        } else {
            self.diag_t.partition_point(|&t| t <= v)
        }
    }

    /// Where a top stops being a move within its level: a maximum of class `k` (input `v`,
    /// memoryless class `d`) keeps its output while the input rises strictly below the returned
    /// value (the next alpha, or the next memoryless threshold); a minimum while it falls
    /// strictly above it (the previous beta, or just below the memoryless threshold under v).
    /// Such samples switch no relay: the output stays bitwise, only the top's input moves.
    #[inline(always)]
    pub(super) fn level_end(&self, is_max: bool, k: f64, d: usize) -> f64 {
        let k = k as usize;
        if is_max {
            let a = self.au.get(k).copied().unwrap_or(f64::INFINITY);
            let t = self.diag_t.get(d).copied().unwrap_or(f64::INFINITY);
            if a < t {
                a
            } else {
                t
            }
        } else {
            let b = if k == 0 { f64::NEG_INFINITY } else { self.bu[k - 1] };
            // The memoryless class stays while v >= diag_t[d - 1], i.e. v > its next_down.
            let t = if d == 0 { f64::NEG_INFINITY } else { self.diag_t[d - 1].next_down() };
            if b > t {
                b
            } else {
                t
            }
        }
    }

    /// mu{alpha class < ia, beta class < jb}.
    #[inline(always)]
    pub(super) fn g(&self, ia: f64, jb: f64) -> f64 {
        self.g_at(ia as usize, jb as usize)
    }

    /// [`RelayKernel::g`] on classes already converted (`ia <= au.len()`, `jb <= bu.len()`).
    #[inline(always)]
    pub(super) fn g_at(&self, ia: usize, jb: usize) -> f64 {
        if self.block == 1 {
            return self.table[ia * self.stride + jb];
        }
        let r = ia / self.block;
        let mut s = self.table[r * self.stride + jb];
        for k in self.start[r * self.block]..self.start[ia] {
            if self.rel_beta[k] < jb {
                s += self.rel_w[k];
            }
        }
        s
    }
}

pub(super) struct RelayOps<'a>(pub(super) &'a RelayKernel);

impl Ops for RelayOps<'_> {
    const FAST: bool = false;
    #[inline(always)]
    fn kmax(&self, v: f64) -> f64 {
        self.0.key_max(v)
    }
    #[inline(always)]
    fn kmin(&self, v: f64) -> f64 {
        self.0.key_min(v)
    }
    #[inline(always)]
    fn top(&self, is_max: bool, k: f64, v: f64, b: &Slot) -> Slot {
        // Relays switched by the move from b: alpha class below the maximum's key and beta
        // class at or above the minimum's.
        let r = self.0;
        let h = |ka: f64| r.g(ka, r.bu.len() as f64);
        let e = if is_max { h(k) - r.g(k, b.key) } else { h(b.key) - r.g(b.key, k) };
        let mi = is_max as usize;
        let [s, s2, _, _] = KIND[mi];
        // z: the level's end times the direction s (exact), so that one test serves both kinds.
        let d = r.diag_class(v);
        Slot { skey: k * s, val: v, key: k, y: b.y + s2 * e, z: s * r.level_end(is_max, k, d), cell: d as i64 }
    }
    #[inline(always)]
    fn memoryless(&self, _v: f64, top: &Slot) -> f64 {
        let k = &self.0;
        match k.diag_cum.last() {
            Some(&w) if !k.diag_t.is_empty() => 2.0 * k.diag_cum[top.cell as usize] - w,
            _ => 0.0,
        }
    }
}

impl Preisach {
    /// The discrete model: relay k is +1 once `u >= alpha[k]` and -1 once `u <= beta[k]`
    /// (`alpha[k] >= beta[k]`, `weight[k] >= 0`); output `sum_k weight[k] r_k`. Starts in
    /// negative saturation.
    pub fn from_relays(alpha: &[f64], beta: &[f64], weight: &[f64]) -> Result<Self, Error> {
        // Subnormal thresholds and weights are taken as zero (`denormal::flush_subnormal`).
        let (alpha, beta, weight) = (flushed(alpha), flushed(beta), flushed(weight));
        let (alpha, beta, weight) = (&alpha[..], &beta[..], &weight[..]);
        check_len("beta", beta, alpha.len(), "alpha")?;
        check_len("weight", weight, alpha.len(), "alpha")?;
        check_finite("alpha", alpha)?;
        check_finite("beta", beta)?;
        check_finite("weight", weight)?;
        for k in 0..alpha.len() {
            if alpha[k] < beta[k] {
                return Err(Error::invalid_at(
                    "alpha",
                    k,
                    format!("must be >= beta[{k}] ({} < {})", alpha[k], beta[k]),
                ));
            }
            if weight[k] < 0.0 {
                return Err(Error::invalid_at("weight", k, format!("must be >= 0, got {}", weight[k])));
            }
        }
        // The same order of additions as the total below, so the total passes too.
        check_total("weight", weight, 0.0, "the weights")?;
        // Memoryless relays (alpha == beta) apart; the staircase holds the others.
        let mut dg: Vec<(f64, f64)> =
            (0..alpha.len()).filter(|&k| alpha[k] == beta[k]).map(|k| (alpha[k], weight[k])).collect();
        dg.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut diag_t: Vec<f64> = Vec::new();
        let mut diag_cum = vec![0.0];
        for &(t, w) in &dg {
            if diag_t.last() != Some(&t) {
                diag_t.push(t);
                let last = *diag_cum.last().unwrap_or(&0.0);
                diag_cum.push(last);
            }
            *diag_cum.last_mut().expect("non-empty") += w;
        }
        let lo_all = beta.iter().copied().fold(f64::INFINITY, f64::min);
        let hi_all = alpha.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let keep: Vec<usize> = (0..alpha.len()).filter(|&k| alpha[k] != beta[k]).collect();
        let alpha: Vec<f64> = keep.iter().map(|&k| alpha[k]).collect();
        let beta: Vec<f64> = keep.iter().map(|&k| beta[k]).collect();
        let weight_all = weight;
        let weight: Vec<f64> = keep.iter().map(|&k| weight[k]).collect();
        let mut au: Vec<f64> = alpha.to_vec();
        au.sort_by(|a, b| a.total_cmp(b));
        au.dedup();
        let mut bu: Vec<f64> = beta.to_vec();
        bu.sort_by(|a, b| a.total_cmp(b));
        bu.dedup();
        // -0.0 and 0.0 compare equal but total_cmp keeps both; merge them.
        au.dedup_by(|a, b| a == b);
        bu.dedup_by(|a, b| a == b);
        let na = au.len();
        let nb = bu.len();
        let ra: Vec<usize> = alpha.iter().map(|&a| au.partition_point(|&x| x < a)).collect();
        let rb: Vec<usize> = beta.iter().map(|&b| bu.partition_point(|&x| x < b)).collect();
        let stride = nb + 1;
        let mut block = 1usize;
        while (na / block + 1) * stride > RELAY_TABLE_LIMIT && block < na.max(1) {
            block *= 2;
        }
        // CSR of the relays by alpha class.
        let mut start = vec![0usize; na + 1];
        for &r in &ra {
            start[r + 1] += 1;
        }
        for i in 0..na {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut rel_beta = vec![0usize; alpha.len()];
        let mut rel_w = vec![0.0; alpha.len()];
        for k in 0..alpha.len() {
            let p = fill[ra[k]];
            fill[ra[k]] += 1;
            rel_beta[p] = rb[k];
            rel_w[p] = weight[k];
        }
        // Tabulated rows r * block, r = 0..=na / block: a running per-beta-class histogram.
        let rows = na / block + 1;
        let mut table = vec![0.0; rows * stride];
        let mut hist = vec![0.0; nb];
        for r in 1..rows {
            for k in start[(r - 1) * block]..start[r * block] {
                hist[rel_beta[k]] += rel_w[k];
            }
            let mut acc = 0.0;
            for j in 0..nb {
                acc += hist[j];
                table[r * stride + j + 1] = acc;
            }
        }
        let (mut lo, hi) = if lo_all <= hi_all { (lo_all, hi_all) } else { (0.0, 0.0) };
        // A memoryless relay at the lowest threshold is up at u == lo but down below it, so the
        // lower clamp must then sit strictly below lo (any such value acts the same).
        if diag_t.first() == Some(&lo) {
            lo -= 1.0 + lo.abs();
        }
        let total: f64 = weight_all.iter().sum();
        let kern = RelayKernel { au, bu, table, stride, block, start, rel_beta, rel_w, diag_t, diag_cum };
        let cap = 2 * na.min(nb) + 8;
        Ok(Self::build(Kernel::Relays(kern), lo, hi, total, cap))
    }
}
