//! `aim bench predictor`: one training step of the occupancy network (the
//! forward pass, a loss and the backward pass) on a minibatch of windows,
//! with each of the three ways to convolve, measured round-robin in the
//! same run: candle's `Conv2d::forward`, [`crate::nets::conv2d_gemm`] and
//! [`crate::nets::conv2d_im2col`] (what training uses).

use std::time::Instant;

use candle_core::{DType, Device, Module, Tensor};
use candle_nn::{Conv2d, VarBuilder, VarMap};

use super::net::{OccupancyNet, INPUT_CHANNELS, STRIDE};
use crate::PolicyError;

pub struct PredictorBenchOptions {
    /// Channels of the network's four levels.
    pub widths: [usize; 4],
    /// Windows per minibatch and their side, cells.
    pub batch: usize,
    pub side: usize,
    /// Timed steps per path (after one untimed step each).
    pub steps: usize,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct ConvPathRow {
    pub path: &'static str,
    pub step_p50_ms: f64,
    pub step_p99_ms: f64,
    /// Candle's median step over this one's: above 1, this path is faster.
    pub speedup_vs_candle: f64,
}

type ConvFn = fn(&Conv2d, &Tensor) -> candle_core::Result<Tensor>;

fn candle_conv(c: &Conv2d, x: &Tensor) -> candle_core::Result<Tensor> {
    c.forward(x)
}

/// Steps each path `opts.steps` times, in turn, on one random minibatch.
pub fn run(
    opts: &PredictorBenchOptions,
    progress: &dyn Fn(&str),
) -> Result<Vec<ConvPathRow>, PolicyError> {
    if opts.batch == 0 || opts.steps == 0 || opts.side == 0 || !opts.side.is_multiple_of(STRIDE) {
        return Err(PolicyError::Config(format!(
            "batch {} and steps {} must be at least 1, side {} a positive multiple of {STRIDE}",
            opts.batch, opts.steps, opts.side
        )));
    }
    let dev = Device::Cpu;
    let map = VarMap::new();
    let net = OccupancyNet::new(opts.widths, VarBuilder::from_varmap(&map, DType::F32, &dev))?;
    let x = Tensor::randn(
        0f32,
        1.0,
        (opts.batch, INPUT_CHANNELS, opts.side, opts.side),
        &dev,
    )?;
    let paths: [(&'static str, ConvFn); 3] = [
        ("candle Conv2d", candle_conv),
        ("conv2d_gemm", crate::nets::conv2d_gemm),
        ("conv2d_im2col (training)", crate::nets::conv2d_im2col),
    ];
    let step = |conv: ConvFn| -> Result<f64, PolicyError> {
        let t = Instant::now();
        let logits = net.forward_with(&x, conv)?;
        let loss = logits.sqr()?.mean_all()?;
        let grads = loss.backward()?;
        std::hint::black_box(grads);
        Ok(t.elapsed().as_secs_f64() * 1e3)
    };
    let mut times = vec![Vec::with_capacity(opts.steps); paths.len()];
    for (_, conv) in &paths {
        step(*conv)?; // warm-up
    }
    for k in 0..opts.steps {
        progress(&format!("step {} of {}", k + 1, opts.steps));
        for (i, (_, conv)) in paths.iter().enumerate() {
            times[i].push(step(*conv)?);
        }
    }
    let pct = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * p).round() as usize]
    };
    let medians: Vec<f64> = times.iter_mut().map(|v| pct(v, 0.5)).collect();
    Ok(paths
        .iter()
        .zip(times.iter_mut())
        .zip(&medians)
        .map(|(((path, _), v), &p50)| ConvPathRow {
            path,
            step_p50_ms: p50,
            step_p99_ms: pct(v, 0.99),
            speedup_vs_candle: medians[0] / p50,
        })
        .collect())
}

/// The rows as a Markdown table.
pub fn markdown(opts: &PredictorBenchOptions, rows: &[ConvPathRow]) -> String {
    use std::fmt::Write;
    let mut s = format!(
        "Occupancy network {:?}, a minibatch of {} windows of {} x {} cells, forward + loss + backward, {} timed steps per path, {} threads.\n\n",
        opts.widths,
        opts.batch,
        opts.side,
        opts.side,
        opts.steps,
        rayon::current_num_threads()
    );
    let _ = writeln!(
        s,
        "| convolution | step p50 ms | step p99 ms | candle / this (p50) |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {:.1} | {:.1} | {:.2}x |",
            r.path, r.step_p50_ms, r.step_p99_ms, r.speedup_vs_candle
        );
    }
    s
}
