//! The networks, each a struct + config + `VarBuilder` constructor in the
//! candle-nn style.

pub mod attention;
pub mod conv;
pub mod encoders;
pub mod im2col;
pub mod sinkhorn;

pub use attention::{Affinity, CrossAttention, SelfAttention};
pub use conv::conv2d_gemm;
pub use encoders::{FuNet, MiNet, Mlp, NodeEncoder, ScNet};
pub use im2col::conv2d_im2col;
pub use sinkhorn::log_sinkhorn;

/// What the convolution tests compare tensors by.
#[cfg(test)]
pub(crate) mod test_util {
    use candle_core::Tensor;

    /// The largest absolute entry of a tensor.
    pub(crate) fn largest(a: &Tensor) -> f32 {
        a.abs()
            .and_then(|d| d.flatten_all())
            .and_then(|d| d.max(0))
            .and_then(|d| d.to_scalar::<f32>())
            .expect("the largest")
    }

    /// The largest absolute difference of two tensors of one shape.
    pub(crate) fn max_difference(a: &Tensor, b: &Tensor) -> f32 {
        (a - b).map(|d| largest(&d)).expect("the difference")
    }
}
