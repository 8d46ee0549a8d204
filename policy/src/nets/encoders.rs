//! Convolutional map encoders (SCNet, the MI network T_theta), the feature
//! utilisation MLP (FUNet) and the node encoder.

use candle_core::{Module, Result, Tensor, D};
use candle_nn::{conv2d, linear, linear_no_bias, Conv2d, Conv2dConfig, Linear, VarBuilder};

use crate::config::{NetConfig, MAP_CHANNELS};

/// Linear layers with ReLU between them (none after the last).
#[derive(Debug, Clone)]
pub struct Mlp {
    layers: Vec<Linear>,
}

impl Mlp {
    /// `widths = [in, hidden..., out]`.
    pub fn new(widths: &[usize], vb: VarBuilder) -> Result<Self> {
        Self::build(widths, true, vb)
    }

    /// Without a bias on the output layer: for scores that feed a softmax or
    /// Sinkhorn, which ignore a constant shift (the bias would get no
    /// gradient).
    pub fn without_output_bias(widths: &[usize], vb: VarBuilder) -> Result<Self> {
        Self::build(widths, false, vb)
    }

    fn build(widths: &[usize], output_bias: bool, vb: VarBuilder) -> Result<Self> {
        let last = widths.len().saturating_sub(2);
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                if i == last && !output_bias {
                    linear_no_bias(w[0], w[1], vb.pp(i.to_string()))
                } else {
                    linear(w[0], w[1], vb.pp(i.to_string()))
                }
            })
            .collect::<Result<_>>()?;
        Ok(Self { layers })
    }
}

impl Module for Mlp {
    fn forward(&self, xs: &Tensor) -> Result<Tensor> {
        let mut x = xs.clone();
        for (i, l) in self.layers.iter().enumerate() {
            x = l.forward(&x)?;
            if i + 1 < self.layers.len() {
                x = x.relu()?;
            }
        }
        Ok(x)
    }
}

fn conv(cin: usize, cout: usize, stride: usize, vb: VarBuilder) -> Result<Conv2d> {
    conv2d(
        cin,
        cout,
        3,
        Conv2dConfig {
            padding: 1,
            stride,
            ..Default::default()
        },
        vb,
    )
}

fn conv_stack(convs: &[Conv2d], xs: &Tensor, relu_last: bool) -> Result<Tensor> {
    let mut x = xs.clone();
    for (i, c) in convs.iter().enumerate() {
        x = c.forward(&x)?;
        if relu_last || i + 1 < convs.len() {
            x = x.relu()?;
        }
    }
    Ok(x)
}

/// Structural convolutional network: 5 conv layers, total stride 8,
/// `[B, 5, S, S] -> [B, C_h, S/8, S/8]`.
#[derive(Debug, Clone)]
pub struct ScNet {
    convs: Vec<Conv2d>,
}

impl ScNet {
    pub fn new(cfg: &NetConfig, vb: VarBuilder) -> Result<Self> {
        let c = cfg.feature_channels;
        let spec = [
            (MAP_CHANNELS, 16, 2),
            (16, c, 2),
            (c, c, 2),
            (c, c, 1),
            (c, c, 1),
        ];
        let convs = spec
            .iter()
            .enumerate()
            .map(|(i, &(cin, cout, s))| conv(cin, cout, s, vb.pp(i.to_string())))
            .collect::<Result<_>>()?;
        Ok(Self { convs })
    }
}

impl Module for ScNet {
    fn forward(&self, xs: &Tensor) -> Result<Tensor> {
        conv_stack(&self.convs, xs, false)
    }
}

/// Where one SCNet forward spends its time, milliseconds (`aim bench policy`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ForwardTimes {
    /// Per layer: the convolution alone (no bias).
    pub conv_ms: Vec<f64>,
    /// Per layer: the bias add.
    pub bias_ms: Vec<f64>,
    /// Per layer: the ReLU (0 for the last layer, which has none).
    pub relu_ms: Vec<f64>,
}

impl ScNet {
    /// [`Module::forward`] step by step, timing the convolution, the bias add
    /// and the ReLU of every layer (the same result).
    pub fn forward_timed(&self, xs: &Tensor) -> Result<(Tensor, ForwardTimes)> {
        use std::time::Instant;
        let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3;
        let mut times = ForwardTimes::default();
        let mut x = xs.clone();
        for (i, c) in self.convs.iter().enumerate() {
            let cfg = c.config();
            let t = Instant::now();
            x = x.conv2d(
                c.weight(),
                cfg.padding,
                cfg.stride,
                cfg.dilation,
                cfg.groups,
            )?;
            times.conv_ms.push(ms(t));
            let t = Instant::now();
            if let Some(b) = c.bias() {
                x = x.broadcast_add(&b.reshape((1, b.dims1()?, 1, 1))?)?;
            }
            times.bias_ms.push(ms(t));
            let t = Instant::now();
            if i + 1 < self.convs.len() {
                x = x.relu()?;
            }
            times.relu_ms.push(ms(t));
        }
        Ok((x, times))
    }
}

/// Feature utilisation network: average-pool the feature difference to
/// `funet_pool x funet_pool`, flatten, 3-layer MLP to the state value.
#[derive(Debug, Clone)]
pub struct FuNet {
    pool: usize,
    mlp: Mlp,
}

impl FuNet {
    pub fn new(cfg: &NetConfig, vb: VarBuilder) -> Result<Self> {
        let pool = cfg.feature_cells() / cfg.funet_pool;
        let flat = cfg.feature_channels * cfg.funet_pool * cfg.funet_pool;
        Ok(Self {
            pool,
            mlp: Mlp::new(&[flat, 128, 64, 1], vb.pp("mlp"))?,
        })
    }
}

impl Module for FuNet {
    /// `[B, C, h, w] -> [B]`.
    fn forward(&self, delta: &Tensor) -> Result<Tensor> {
        let pooled = delta.avg_pool2d(self.pool)?.flatten_from(1)?;
        self.mlp.forward(&pooled)?.squeeze(D::Minus1)
    }
}

/// The mutual-information network T_theta(M, m): a 4-layer conv encoder
/// (shared by the global map M and the partial map m, obstacle + free
/// channels), then a 3-layer MLP on the two embeddings (64, 64, 1).
///
/// Encoding M and m separately lets the Donsker-Varadhan loss score all
/// B x B shuffled pairs with B encoder passes instead of B^2.
#[derive(Debug, Clone)]
pub struct MiNet {
    convs: Vec<Conv2d>,
    mlp: Mlp,
}

/// Embedding grid side of the MI encoder.
const MI_POOL: usize = 2;

impl MiNet {
    pub fn new(vb: VarBuilder) -> Result<Self> {
        let spec = [(2, 16), (16, 32), (32, 32), (32, 32)];
        let convs = spec
            .iter()
            .enumerate()
            .map(|(i, &(cin, cout))| conv(cin, cout, 2, vb.pp(format!("conv{i}"))))
            .collect::<Result<_>>()?;
        let embed = 32 * MI_POOL * MI_POOL;
        Ok(Self {
            convs,
            mlp: Mlp::new(&[2 * embed, 64, 64, 1], vb.pp("mlp"))?,
        })
    }

    /// `[B, 2, S, S] -> [B, E]`.
    pub fn embed(&self, maps: &Tensor) -> Result<Tensor> {
        let x = conv_stack(&self.convs, maps, true)?;
        let side = x.dim(2)?;
        x.avg_pool2d(side / MI_POOL)?.flatten_from(1)
    }

    /// T for every pair: `[i, j] = T(M_j, m_i)`, from embeddings `[B, E]`.
    pub fn score_pairs(&self, global: &Tensor, partial: &Tensor) -> Result<Tensor> {
        let b = global.dim(0)?;
        let e = global.dim(1)?;
        let g = global.unsqueeze(0)?.broadcast_as((b, b, e))?;
        let p = partial.unsqueeze(1)?.broadcast_as((b, b, e))?;
        let pairs = Tensor::cat(&[&g, &p], 2)?.reshape((b * b, 2 * e))?;
        self.mlp.forward(&pairs)?.reshape((b, b))
    }

    /// T for matching pairs only: `[B]`.
    pub fn score(&self, global: &Tensor, partial: &Tensor) -> Result<Tensor> {
        self.mlp
            .forward(&Tensor::cat(&[global, partial], 1)?)?
            .squeeze(D::Minus1)
    }
}

/// MLP([class one-hot, geometry]) -> C_h.
#[derive(Debug, Clone)]
pub struct NodeEncoder {
    mlp: Mlp,
}

impl NodeEncoder {
    pub fn new(cfg: &NetConfig, vb: VarBuilder) -> Result<Self> {
        let c = cfg.feature_channels;
        Ok(Self {
            mlp: Mlp::new(&[cfg.node_inputs(), c, c], vb.pp("mlp"))?,
        })
    }
}

impl Module for NodeEncoder {
    fn forward(&self, xs: &Tensor) -> Result<Tensor> {
        self.mlp.forward(xs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn the_timed_forward_is_the_forward() -> Result<()> {
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let cfg = NetConfig {
            raster_cells: 32,
            ..NetConfig::default()
        };
        let net = ScNet::new(&cfg, vb)?;
        let x = Tensor::rand(0f32, 1f32, (1, MAP_CHANNELS, 32, 32), &Device::Cpu)?;
        let plain = net.forward(&x)?.flatten_all()?.to_vec1::<f32>()?;
        let (timed, times) = net.forward_timed(&x)?;
        assert_eq!(timed.flatten_all()?.to_vec1::<f32>()?, plain);
        assert_eq!(times.conv_ms.len(), 5);
        assert!(times.conv_ms.iter().all(|t| t.is_finite() && *t >= 0.0));
        Ok(())
    }
}
