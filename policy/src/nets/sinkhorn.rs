//! Log-domain Sinkhorn normalisation of an affinity matrix.

use candle_core::{Result, Tensor};

/// Alternately normalises the rows of `affinity` (`[n_r, n_f]`, log-domain
/// scores) to sum to 1 and its columns to sum to `n_r / n_f`, for
/// `iterations` rounds, and ends on a row normalisation so every row is a
/// probability distribution (a robot's choice over frontiers). For a square
/// matrix this converges to a doubly stochastic matrix.
///
/// Returns log-probabilities, `[n_r, n_f]`.
pub fn log_sinkhorn(affinity: &Tensor, iterations: usize) -> Result<Tensor> {
    let (nr, nf) = affinity.dims2()?;
    if nr == 0 || nf == 0 {
        return Ok(affinity.clone());
    }
    let log_col = (nr as f64 / nf as f64).ln();
    let mut p = affinity.clone();
    for _ in 0..iterations {
        p = p.broadcast_sub(&p.log_sum_exp(1)?.unsqueeze(1)?)?;
        p = (p.broadcast_sub(&p.log_sum_exp(0)?.unsqueeze(0)?)? + log_col)?;
    }
    p.broadcast_sub(&p.log_sum_exp(1)?.unsqueeze(1)?)
}
