//! The networks, each a struct + config + `VarBuilder` constructor in the
//! candle-nn style.

pub mod attention;
pub mod conv;
pub mod encoders;
pub mod sinkhorn;

pub use attention::{Affinity, CrossAttention, SelfAttention};
pub use conv::conv2d_gemm;
pub use encoders::{FuNet, MiNet, Mlp, NodeEncoder, ScNet};
pub use sinkhorn::log_sinkhorn;
