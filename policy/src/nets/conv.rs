//! A 2-D convolution as matrix products: the padded input's shifted copies
//! (one per kernel tap, strided by slicing) stacked along the channels, then
//! one product with the kernel per strip of output rows. The same sums as
//! [`Conv2d::forward`] in another order, so the outputs agree to float
//! rounding (test `the_gemm_convolution_matches_candles`); on the CPU it is
//! several times faster for 3 x 3 kernels on large inputs, where candle's
//! default path builds its im2col patches one output position at a time.

use candle_core::{Module, Result, Tensor};
use candle_nn::Conv2d;

/// The bytes of stacked taps one strip of output rows may take (a large
/// joint map's band box would otherwise need gigabytes at full resolution).
const STRIP_BYTES: usize = 32 << 20;

/// `conv`'s forward pass on `x` (`[B, C, H, W]`) by [`strip`] products.
/// Grouped convolutions and candle's own matrix-product cases (1 x 1
/// kernels) go to [`Conv2d::forward`].
pub fn conv2d_gemm(conv: &Conv2d, x: &Tensor) -> Result<Tensor> {
    let cfg = conv.config();
    let w = conv.weight();
    let (cout, cin, kh, kw) = w.dims4()?;
    let (b, c, h, wd) = x.dims4()?;
    let Some((oh, ow)) = own_output(conv, x)? else {
        return conv.forward(x);
    };
    let (p, s, d) = (cfg.padding, cfg.stride, cfg.dilation);
    // Pad so every tap's slice of `o * s` rows / columns is in range.
    let extra = |n: usize, k: usize, o: usize| ((k - 1) * d + o * s).saturating_sub(n + 2 * p);
    let xp = x
        .pad_with_zeros(2, p, p + extra(h, kh, oh))?
        .pad_with_zeros(3, p, p + extra(wd, kw, ow))?;
    // The kernel as `[C_out, taps * C_in]`, tap-major like the stack.
    let k = kh * kw * cin;
    let wm = w.permute((0, 2, 3, 1))?.reshape((cout, k))?;
    let rows = (STRIP_BYTES / (4 * b * k * ow).max(1)).clamp(1, oh);
    let mut strips = Vec::with_capacity(oh.div_ceil(rows));
    for r0 in (0..oh).step_by(rows) {
        let n = rows.min(oh - r0);
        strips.push(strip(&xp, &wm, (kh, kw), (r0, n, ow), (s, d), (b, c))?);
    }
    let y = Tensor::cat(&strips, 2)?;
    match conv.bias() {
        Some(bias) => y.broadcast_add(&bias.reshape((1, cout, 1, 1))?),
        None => Ok(y),
    }
}

/// The output side of `conv` on `x` when this module computes it: `None`
/// for what [`Conv2d::forward`] does itself (grouped convolutions, 1 x 1
/// kernels, which candle already runs as a matrix product, and inputs
/// smaller than the kernel, for candle's error).
pub(crate) fn own_output(conv: &Conv2d, x: &Tensor) -> Result<Option<(usize, usize)>> {
    let cfg = conv.config();
    let (_, _, kh, kw) = conv.weight().dims4()?;
    if cfg.groups != 1 || (kh == 1 && kw == 1) {
        return Ok(None);
    }
    let (_, _, h, w) = x.dims4()?;
    let (p, s, d) = (cfg.padding, cfg.stride, cfg.dilation);
    let span = |n: usize, k: usize| (n + 2 * p).checked_sub(d * (k - 1) + 1);
    Ok(match (span(h, kh), span(w, kw)) {
        (Some(sh), Some(sw)) => Some((sh / s + 1, sw / s + 1)),
        _ => None,
    })
}

/// Output rows `r0 .. r0 + n` (each `ow` wide) of the convolution of the
/// padded input `xp` with the tap-major kernel matrix `wm`.
fn strip(
    xp: &Tensor,
    wm: &Tensor,
    (kh, kw): (usize, usize),
    (r0, n, ow): (usize, usize, usize),
    (s, d): (usize, usize),
    (b, c): (usize, usize),
) -> Result<Tensor> {
    let mut taps = Vec::with_capacity(kh * kw);
    for ky in 0..kh {
        for kx in 0..kw {
            let t = xp
                .narrow(2, r0 * s + ky * d, n * s)?
                .narrow(3, kx * d, ow * s)?;
            let t = if s == 1 {
                t
            } else {
                // Every s-th row and column: split each into (o, s), keep 0.
                t.reshape((b, c, n, s, ow, s))?
                    .narrow(3, 0, 1)?
                    .narrow(5, 0, 1)?
                    .reshape((b, c, n, ow))?
            };
            taps.push(t);
        }
    }
    let cols = Tensor::cat(&taps, 1)?.reshape((b, kh * kw * c, n * ow))?;
    let cout = wm.dim(0)?;
    wm.broadcast_matmul(&cols)?.reshape((b, cout, n, ow))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::{Conv2dConfig, VarBuilder, VarMap};

    use crate::nets::test_util::max_difference;

    #[test]
    fn the_gemm_convolution_matches_candles() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let vb = VarBuilder::from_varmap(&map, DType::F32, &dev);
        // (c_in, c_out, kernel, stride, dilation, height, width)
        let cases = [
            (4, 16, 3, 1, 1, 24, 40),
            (16, 32, 3, 2, 1, 24, 40),
            (5, 7, 3, 2, 1, 17, 9),
            (8, 8, 3, 1, 2, 13, 21),
            (8, 8, 3, 1, 4, 16, 16),
            (3, 2, 5, 1, 1, 11, 12),
            (6, 1, 1, 1, 1, 8, 8),
        ];
        for (i, &(cin, cout, k, stride, dilation, h, w)) in cases.iter().enumerate() {
            let cfg = Conv2dConfig {
                padding: dilation * (k / 2),
                stride,
                dilation,
                ..Default::default()
            };
            let conv = candle_nn::conv2d(cin, cout, k, cfg, vb.pp(format!("c{i}"))).expect("conv");
            let x = Tensor::randn(0f32, 1.0, (2, cin, h, w), &dev).expect("input");
            let want = conv.forward(&x).expect("candle");
            let got = conv2d_gemm(&conv, &x).expect("gemm");
            assert_eq!(got.dims(), want.dims(), "case {i}");
            let diff = max_difference(&got, &want);
            assert!(diff < 1e-4, "case {i}: max difference {diff}");
        }
    }

    #[test]
    fn a_tall_input_is_convolved_in_strips_like_a_small_one() {
        // 600 x 600 with 48 input channels needs several strips.
        let dev = Device::Cpu;
        let map = VarMap::new();
        let vb = VarBuilder::from_varmap(&map, DType::F32, &dev);
        let cfg = Conv2dConfig {
            padding: 1,
            ..Default::default()
        };
        let conv = candle_nn::conv2d(48, 4, 3, cfg, vb.pp("tall")).expect("conv");
        let x = Tensor::randn(0f32, 1.0, (1, 48, 600, 600), &dev).expect("input");
        const {
            assert!(
                4 * 48 * 9 * 600 * 600 > STRIP_BYTES,
                "the case spans strips"
            )
        };
        let want = conv.forward(&x).expect("candle");
        let got = conv2d_gemm(&conv, &x).expect("gemm");
        let diff = max_difference(&got, &want);
        assert!(diff < 1e-4, "max difference {diff}");
    }
}
