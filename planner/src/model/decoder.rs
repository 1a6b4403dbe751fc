//! The progressive upsampling decoder: token grid → stride-2 2×2 transposed convolutions,
//! each followed by BatchNorm and ReLU → a final K×K convolution to 2 logit channels (path,
//! goal). The transposed convolution is written as one matmul and reshapes (it is exactly
//! that when kernel = stride), which is faster on the CPU than candle's conv op; its weight
//! keeps PyTorch's `ConvTranspose2d` layout `[C_in, C_out, 2, 2]`.

use super::config::ModelConfig;
use candle_core::{Module, ModuleT, Result, Tensor};
use candle_nn::{batch_norm, conv2d, BatchNorm, BatchNormConfig, Conv2d, Conv2dConfig, VarBuilder};

/// `ConvTranspose2d(c_in, c_out, kernel 2, stride 2)`.
pub struct Upsample2x {
    weight: Tensor,
    bias: Tensor,
    c_out: usize,
}

impl Upsample2x {
    pub fn new(c_in: usize, c_out: usize, vb: VarBuilder) -> Result<Self> {
        let bound = 1.0 / ((c_out * 4) as f64).sqrt();
        Ok(Self {
            weight: vb.get_with_hints(
                (c_in, c_out, 2, 2),
                "weight",
                candle_nn::Init::Uniform {
                    lo: -bound,
                    up: bound,
                },
            )?,
            bias: vb.get_with_hints(
                c_out,
                "bias",
                candle_nn::Init::Uniform {
                    lo: -bound,
                    up: bound,
                },
            )?,
            c_out,
        })
    }
}

impl Module for Upsample2x {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, c_in, h, w) = x.dims4()?;
        let c = self.c_out;
        let rows = x.permute((0, 2, 3, 1))?.reshape((b * h * w, c_in))?;
        let y = rows.matmul(&self.weight.reshape((c_in, c * 4))?)?;
        // [B, h, w, C, 2, 2] → [B, C, h, 2, w, 2] → [B, C, 2h, 2w]
        let y = y
            .reshape((b, h, w, c, 2, 2))?
            .permute((0, 3, 1, 4, 2, 5))?
            .reshape((b, c, 2 * h, 2 * w))?;
        y.broadcast_add(&self.bias.reshape((1, c, 1, 1))?)
    }
}

pub struct Decoder {
    stages: Vec<(Upsample2x, BatchNorm)>,
    head: Conv2d,
    side: usize,
}

impl Decoder {
    pub fn new(c: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        let mut stages = Vec::new();
        let mut c_in = c.dim;
        for (i, &c_out) in c.decoder_channels.iter().enumerate() {
            let vb = vb.pp(format!("stages.{i}"));
            let bn = batch_norm(
                c_out,
                BatchNormConfig {
                    eps: 1e-5,
                    momentum: 0.1,
                    ..Default::default()
                },
                vb.pp("bn"),
            )?;
            stages.push((Upsample2x::new(c_in, c_out, vb.pp("up"))?, bn));
            c_in = c_out;
        }
        let cfg = Conv2dConfig {
            padding: c.final_kernel / 2,
            ..Default::default()
        };
        Ok(Self {
            stages,
            head: conv2d(c_in, 2, c.final_kernel, cfg, vb.pp("head"))?,
            side: c.side(),
        })
    }

    /// Tokens `[B, N, D]` → logits `[B, 2, H, W]`.
    pub fn forward(&self, tokens: &Tensor, train: bool) -> Result<Tensor> {
        let (b, _, d) = tokens.dims3()?;
        let mut x = tokens
            .transpose(1, 2)?
            .reshape((b, d, self.side, self.side))?;
        for (up, bn) in &self.stages {
            x = bn.forward_t(&up.forward(&x)?, train)?.relu()?;
        }
        self.head.forward(&x)
    }
}
