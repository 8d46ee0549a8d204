//! A 2-D convolution for training: the input unfolded into its patches
//! (`im2col`, a custom op whose backward pass folds the gradient back,
//! `col2im`), then one matrix product with the kernel, whose backward pass is
//! candle's. The same sums as [`Conv2d::forward`] (test
//! `the_unfolded_convolution_matches_candles_values_and_gradients`); candle's
//! own backward pass through a convolution runs a transposed convolution and
//! a convolution with the output's gradient as the kernel, both of them
//! dot-product loops on the CPU, where this is two matrix products and a
//! scatter. The patches of a whole minibatch are held at once (about 110 MB
//! for 16 windows of 64 x 64 cells with 48 channels in), so it is for
//! training windows; a large map is predicted with [`super::conv2d_gemm`].

use candle_core::{bail, CpuStorage, CustomOp1, Layout, Module, Result, Shape, Tensor};
use candle_nn::Conv2d;
use rayon::prelude::*;

/// The shape of one unfolding: an input of `c` channels, `h` x `w` cells,
/// a `kh` x `kw` kernel.
#[derive(Debug, Clone, Copy)]
struct Unfold {
    b: usize,
    c: usize,
    h: usize,
    w: usize,
    kh: usize,
    kw: usize,
    stride: usize,
    padding: usize,
    dilation: usize,
    oh: usize,
    ow: usize,
}

impl Unfold {
    /// Rows of the patch matrix: channel-major, then kernel row, then
    /// column (the order of a `[C_out, C_in, KH, KW]` kernel's flattening).
    fn k(&self) -> usize {
        self.c * self.kh * self.kw
    }

    /// For kernel tap `(ky, kx)` and output row `oy`: the input row, if
    /// inside (else the patch holds padding, zero).
    fn row(&self, oy: usize, ky: usize) -> Option<usize> {
        (oy * self.stride + ky * self.dilation)
            .checked_sub(self.padding)
            .filter(|&y| y < self.h)
    }

    fn col(&self, ox: usize, kx: usize) -> Option<usize> {
        (ox * self.stride + kx * self.dilation)
            .checked_sub(self.padding)
            .filter(|&x| x < self.w)
    }
}

/// `[B, C, H, W]` -> `[B, C * KH * KW, OH * OW]`.
struct Im2Col(Unfold);

/// The adjoint of [`Im2Col`]: `[B, C * KH * KW, OH * OW]` -> `[B, C, H, W]`,
/// each patch entry added back to the input cell it came from.
struct Col2Im(Unfold);

fn contiguous_f32<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> Result<&'a [f32]> {
    let CpuStorage::F32(data) = s else {
        bail!("{what}: f32 tensors only")
    };
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&data[a..b]),
        None => bail!("{what}: a contiguous tensor only"),
    }
}

impl CustomOp1 for Im2Col {
    fn name(&self) -> &'static str {
        "aim-im2col"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let u = self.0;
        let x = contiguous_f32(s, l, "im2col")?;
        let (taps, plane, out) = (u.kh * u.kw, u.h * u.w, u.oh * u.ow);
        let mut cols = vec![0f32; u.b * u.k() * out];
        // One task per (window, input channel): its rows of the patches.
        cols.par_chunks_mut(taps * out)
            .enumerate()
            .for_each(|(bc, rows)| {
                let src = &x[bc * plane..(bc + 1) * plane];
                for ky in 0..u.kh {
                    for kx in 0..u.kw {
                        let row = &mut rows[(ky * u.kw + kx) * out..][..out];
                        for oy in 0..u.oh {
                            let Some(y) = u.row(oy, ky) else { continue };
                            for ox in 0..u.ow {
                                if let Some(xx) = u.col(ox, kx) {
                                    row[oy * u.ow + ox] = src[y * u.w + xx];
                                }
                            }
                        }
                    }
                }
            });
        Ok((CpuStorage::F32(cols), Shape::from((u.b, u.k(), out))))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(grad.contiguous()?.apply_op1_no_bwd(&Col2Im(self.0))?))
    }
}

impl CustomOp1 for Col2Im {
    fn name(&self) -> &'static str {
        "aim-col2im"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let u = self.0;
        let cols = contiguous_f32(s, l, "col2im")?;
        let (taps, plane, out) = (u.kh * u.kw, u.h * u.w, u.oh * u.ow);
        let mut x = vec![0f32; u.b * u.c * plane];
        // Each (window, channel) plane gathers from its own patch rows only.
        x.par_chunks_mut(plane).enumerate().for_each(|(bc, dst)| {
            let rows = &cols[bc * taps * out..(bc + 1) * taps * out];
            for ky in 0..u.kh {
                for kx in 0..u.kw {
                    let row = &rows[(ky * u.kw + kx) * out..][..out];
                    for oy in 0..u.oh {
                        let Some(y) = u.row(oy, ky) else { continue };
                        for ox in 0..u.ow {
                            if let Some(xx) = u.col(ox, kx) {
                                dst[y * u.w + xx] += row[oy * u.ow + ox];
                            }
                        }
                    }
                }
            }
        });
        Ok((CpuStorage::F32(x), Shape::from((u.b, u.c, u.h, u.w))))
    }
}

/// `conv`'s forward pass on `x` (`[B, C, H, W]`, f32) as the kernel matrix
/// times the unfolded input, differentiable in both. Grouped convolutions
/// and 1 x 1 kernels (already a matrix product in candle) go to
/// [`Conv2d::forward`].
pub fn conv2d_im2col(conv: &Conv2d, x: &Tensor) -> Result<Tensor> {
    let cfg = conv.config();
    let weight = conv.weight();
    let (cout, cin, kh, kw) = weight.dims4()?;
    let (b, c, h, w) = x.dims4()?;
    let Some((oh, ow)) = super::conv::own_output(conv, x)? else {
        return conv.forward(x);
    };
    if c != cin {
        bail!("conv2d_im2col: {c} input channels for a kernel of {cin}");
    }
    let u = Unfold {
        b,
        c,
        h,
        w,
        kh,
        kw,
        stride: cfg.stride,
        padding: cfg.padding,
        dilation: cfg.dilation,
        oh,
        ow,
    };
    let cols = x.contiguous()?.apply_op1(Im2Col(u))?;
    let y = weight
        .reshape((cout, u.k()))?
        .broadcast_matmul(&cols)?
        .reshape((b, cout, u.oh, u.ow))?;
    match conv.bias() {
        Some(bias) => y.broadcast_add(&bias.reshape((1, cout, 1, 1))?),
        None => Ok(y),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};
    use candle_nn::{Conv2dConfig, VarBuilder, VarMap};

    use crate::nets::test_util::{largest, max_difference};

    /// Values and the gradients of a loss with respect to the input, the
    /// kernel and the bias, against [`super::super::conv2d_gemm`] (slices,
    /// concatenations and a matrix product, all differentiated by candle)
    /// and against candle's convolution, for the shapes the occupancy
    /// network uses (strides 1 and 2, dilations 1, 2 and 4) and odd sides.
    /// Candle's own backward pass fails on a stride-2 convolution of an odd
    /// side (its transposed convolution comes out a cell short), so there
    /// it is not a reference.
    #[test]
    fn the_unfolded_convolution_matches_candles_values_and_gradients() {
        let dev = Device::Cpu;
        // (c_in, c_out, stride, dilation, height, width)
        let cases = [
            (4, 8, 1, 1, 16, 24),
            (8, 6, 2, 1, 17, 16),
            (8, 6, 2, 1, 16, 24),
            (6, 5, 1, 2, 12, 13),
            (5, 7, 1, 4, 16, 16),
            (3, 4, 2, 1, 9, 11),
        ];
        for (cin, cout, stride, dilation, h, w) in cases {
            let map = VarMap::new();
            let vb = VarBuilder::from_varmap(&map, DType::F32, &dev);
            let cfg = Conv2dConfig {
                padding: dilation,
                stride,
                dilation,
                ..Default::default()
            };
            let conv = candle_nn::conv2d(cin, cout, 3, cfg, vb).expect("conv");
            let x = Var::randn(0f32, 1.0, (2, cin, h, w), &dev).expect("input");
            let ours = conv2d_im2col(&conv, x.as_tensor()).expect("ours");
            let gemm = super::super::conv2d_gemm(&conv, x.as_tensor()).expect("gemm");
            let theirs = conv.forward(x.as_tensor()).expect("candle's");
            assert_eq!(ours.dims(), theirs.dims());
            let case = format!("{cin}->{cout} stride {stride} dilation {dilation} {h}x{w}");
            assert!(max_difference(&ours, &theirs) < 1e-4, "values, {case}");
            // A loss that weighs every output differently.
            let r = Tensor::randn(0f32, 1.0, ours.dims(), &dev).expect("weights");
            let loss = |y: &Tensor| (y * &r).and_then(|t| t.sum_all()).expect("loss");
            let g_ours = loss(&ours).backward().expect("our gradients");
            let mut references = vec![("gemm", loss(&gemm).backward().expect("gemm's"))];
            let odd = h % 2 == 1 || w % 2 == 1;
            match loss(&theirs).backward() {
                Ok(g) => references.push(("candle", g)),
                Err(e) => assert!(stride == 2 && odd, "candle's backward, {case}: {e}"),
            }
            let bias = conv.bias().expect("a bias");
            for (reference, g_ref) in &references {
                for (what, t) in [
                    ("input", x.as_tensor()),
                    ("kernel", conv.weight()),
                    ("bias", bias),
                ] {
                    let a = g_ours.get(t).expect("ours");
                    let b = g_ref.get(t).expect("the reference");
                    let tolerance = 1e-4 * largest(b).max(1.0);
                    assert!(
                        max_difference(a, b) < tolerance,
                        "{what} gradient against {reference}, {case}: {}",
                        max_difference(a, b)
                    );
                }
            }
        }
    }
}
