//! Log-domain Sinkhorn normalisation of an affinity matrix, with a dustbin
//! row for the frontiers no robot takes.

use candle_core::{Result, Tensor};

/// Turns robot-frontier scores (`affinity`, `[n_r, n_f]`, log-domain) into
/// assignment probabilities by optimal-transport normalisation:
///
/// - every robot row carries mass 1 (a robot takes exactly one frontier);
/// - every frontier column carries mass `b = max(1, n_r / n_f)` (a frontier
///   is taken at most once, or shared evenly when robots outnumber
///   frontiers);
/// - a dustbin row carries the remaining `n_f * b - n_r`: the frontiers
///   nobody takes. Without it, uniform column marginals over many frontiers
///   would cap every robot's probability for a single frontier at
///   `n_r / n_f`. The row's score is a constant: any constant (a learned
///   scalar included, as until session 12) is erased by the first row
///   normalisation, so it would carry no information and get no gradient.
///
/// Rows and columns are normalised alternately in the log domain for
/// `iterations` rounds; the result ends on a row normalisation, so every
/// robot row is a probability distribution. Returns the robots' log
/// probabilities, `[n_r, n_f]` (the dustbin row dropped).
pub fn log_sinkhorn(affinity: &Tensor, iterations: usize) -> Result<Tensor> {
    let (nr, nf) = affinity.dims2()?;
    if nr == 0 || nf == 0 {
        return Ok(affinity.clone());
    }
    let col_mass = (nr as f64 / nf as f64).max(1.0);
    let spare = nf as f64 * col_mass - nr as f64;
    let with_bin = spare > 1e-6;
    let mut p = if with_bin {
        let bin = Tensor::zeros((1, nf), affinity.dtype(), affinity.device())?;
        Tensor::cat(&[affinity, &bin], 0)?
    } else {
        affinity.clone()
    };
    let rows = nr + usize::from(with_bin);
    let mut row_mass = vec![0.0f32; rows];
    if with_bin {
        row_mass[nr] = spare.ln() as f32;
    }
    let log_row = Tensor::from_vec(row_mass, (rows, 1), affinity.device())?;
    let log_col = col_mass.ln();
    for _ in 0..iterations {
        p = p
            .broadcast_sub(&p.log_sum_exp(1)?.unsqueeze(1)?)?
            .broadcast_add(&log_row)?;
        p = (p.broadcast_sub(&p.log_sum_exp(0)?.unsqueeze(0)?)? + log_col)?;
    }
    let p = p.narrow(0, 0, nr)?;
    p.broadcast_sub(&p.log_sum_exp(1)?.unsqueeze(1)?)
}
