//! The Preisach operator. INTERFACE SKETCH: a naive relay-by-relay implementation so that the
//! rest of the workspace can build against the final method names. The foundation issue replaces
//! the internals with the stack of dominant extrema and the Everett function.

use crate::error::{check_finite, Error};

#[derive(Debug, Clone)]
pub struct Preisach {
    alpha: Vec<f64>,
    beta: Vec<f64>,
    weight: Vec<f64>,
    relay: Vec<f64>,
    y: f64,
}

impl Preisach {
    /// Relay k is +1 once u >= alpha[k] and -1 once u <= beta[k]; output sum_k weight[k] r_k.
    /// Starts in negative saturation.
    pub fn from_relays(alpha: &[f64], beta: &[f64], weight: &[f64]) -> Result<Self, Error> {
        if beta.len() != alpha.len() {
            return Err(Error::shape("beta", format!("({},) like alpha", alpha.len()), format!("({},)", beta.len())));
        }
        if weight.len() != alpha.len() {
            return Err(Error::shape("weight", format!("({},) like alpha", alpha.len()), format!("({},)", weight.len())));
        }
        check_finite("alpha", alpha)?;
        check_finite("beta", beta)?;
        check_finite("weight", weight)?;
        for k in 0..alpha.len() {
            if alpha[k] < beta[k] {
                return Err(Error::invalid_at("alpha", k, format!("must be >= beta[{k}] ({} < {})", alpha[k], beta[k])));
            }
            if weight[k] < 0.0 {
                return Err(Error::invalid_at("weight", k, format!("must be >= 0, got {}", weight[k])));
            }
        }
        let mut p = Preisach {
            alpha: alpha.to_vec(),
            beta: beta.to_vec(),
            weight: weight.to_vec(),
            relay: vec![-1.0; alpha.len()],
            y: 0.0,
        };
        p.reset();
        Ok(p)
    }

    /// Back to negative saturation.
    pub fn reset(&mut self) {
        self.relay.iter_mut().for_each(|r| *r = -1.0);
        self.y = -self.weight.iter().sum::<f64>();
    }

    /// Current output.
    pub fn output(&self) -> f64 {
        self.y
    }

    /// One sample.
    pub fn process(&mut self, u: f64) -> f64 {
        let mut y = 0.0;
        for k in 0..self.relay.len() {
            if u >= self.alpha[k] {
                self.relay[k] = 1.0;
            } else if u <= self.beta[k] {
                self.relay[k] = -1.0;
            }
            y += self.weight[k] * self.relay[k];
        }
        self.y = y;
        y
    }

    /// A block; `y.len()` must equal `u.len()`.
    pub fn process_block(&mut self, u: &[f64], y: &mut [f64]) {
        for (yi, &ui) in y.iter_mut().zip(u) {
            *yi = self.process(ui);
        }
    }
}
