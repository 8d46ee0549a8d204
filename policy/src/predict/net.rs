//! The occupancy predictor's network: a small U-Net. Three stride-2 levels
//! (total stride 8, dilated convolutions at the bottom for a receptive field
//! past one sensor range), skip connections back up, one logit per cell:
//! `[B, INPUT_CHANNELS, H, W] -> [B, 1, H, W]`, H and W multiples of
//! [`STRIDE`].

use candle_core::{Module, Result, Tensor};
use candle_nn::{conv2d, Conv2d, Conv2dConfig, VarBuilder};

use crate::nets::{conv2d_gemm, conv2d_im2col};

/// Input planes per cell: known free, known occupied, unknown, and whether
/// the cell is an unknown cell of the imagined band (the cells predicted).
pub const INPUT_CHANNELS: usize = 4;
/// Input sides must be multiples of this.
pub const STRIDE: usize = 8;

fn conv(
    cin: usize,
    cout: usize,
    k: usize,
    stride: usize,
    dilation: usize,
    vb: VarBuilder,
) -> Result<Conv2d> {
    conv2d(
        cin,
        cout,
        k,
        Conv2dConfig {
            padding: dilation * (k / 2),
            stride,
            dilation,
            ..Default::default()
        },
        vb,
    )
}

#[derive(Debug, Clone)]
pub struct OccupancyNet {
    /// Per level: the convolutions that keep its resolution (level 0) or
    /// enter it with stride 2 (levels 1-3), applied in order with ReLU.
    down: Vec<Vec<Conv2d>>,
    /// Levels 2, 1, 0: one convolution on the upsampled coarser level
    /// concatenated with this level's encoder output.
    up: Vec<Conv2d>,
    out: Conv2d,
}

impl OccupancyNet {
    /// `widths`: channels of levels 0 to 3 (full resolution to stride 8).
    pub fn new(widths: [usize; 4], vb: VarBuilder) -> Result<Self> {
        let [c0, c1, c2, c3] = widths;
        let d = vb.pp("down");
        let down = vec![
            vec![
                conv(INPUT_CHANNELS, c0, 3, 1, 1, d.pp("0.0"))?,
                conv(c0, c0, 3, 1, 1, d.pp("0.1"))?,
            ],
            vec![
                conv(c0, c1, 3, 2, 1, d.pp("1.0"))?,
                conv(c1, c1, 3, 1, 1, d.pp("1.1"))?,
            ],
            vec![
                conv(c1, c2, 3, 2, 1, d.pp("2.0"))?,
                conv(c2, c2, 3, 1, 1, d.pp("2.1"))?,
            ],
            vec![
                conv(c2, c3, 3, 2, 1, d.pp("3.0"))?,
                conv(c3, c3, 3, 1, 2, d.pp("3.1"))?,
                conv(c3, c3, 3, 1, 4, d.pp("3.2"))?,
            ],
        ];
        let u = vb.pp("up");
        let up = vec![
            conv(c3 + c2, c2, 3, 1, 1, u.pp("2"))?,
            conv(c2 + c1, c1, 3, 1, 1, u.pp("1"))?,
            conv(c1 + c0, c0, 3, 1, 1, u.pp("0"))?,
        ];
        let out = conv(c0, 1, 1, 1, 1, vb.pp("out"))?;
        Ok(Self { down, up, out })
    }
}

impl OccupancyNet {
    /// The forward pass with each convolution done by `conv` (the
    /// convolution paths are compared in `aim bench predictor`).
    pub fn forward_with(
        &self,
        xs: &Tensor,
        conv: impl Fn(&Conv2d, &Tensor) -> Result<Tensor>,
    ) -> Result<Tensor> {
        let mut skips = Vec::with_capacity(self.down.len());
        let mut x = xs.clone();
        for level in &self.down {
            for c in level {
                x = conv(c, &x)?.relu()?;
            }
            skips.push(x.clone());
        }
        // `x` is level 3; climb back through levels 2, 1, 0.
        for (c, skip) in self.up.iter().zip(skips.iter().rev().skip(1)) {
            let (_, _, h, w) = skip.dims4()?;
            let up = x.upsample_nearest2d(h, w)?;
            x = conv(c, &Tensor::cat(&[&up, skip], 1)?)?.relu()?;
        }
        conv(&self.out, &x)
    }

    /// The forward pass for training: [`conv2d_im2col`], whose backward
    /// pass is two matrix products and a scatter, where candle's own and
    /// [`conv2d_gemm`]'s (slices and concatenations) are slower on training
    /// windows (the same sums: tests `the_gemm_convolution_matches_candles`
    /// and `the_unfolded_convolution_matches_candles_values_and_gradients`).
    pub fn forward_train(&self, xs: &Tensor) -> Result<Tensor> {
        self.forward_with(xs, conv2d_im2col)
    }
}

impl Module for OccupancyNet {
    /// The forward pass for prediction: [`conv2d_gemm`], several times
    /// faster than candle's on a large map's band box.
    fn forward(&self, xs: &Tensor) -> Result<Tensor> {
        self.forward_with(xs, conv2d_gemm)
    }
}
