//! The progressive upsampling decoder: token grid → stride-2 2×2 transposed convolutions,
//! each followed by BatchNorm and ReLU → a final K×K convolution to 2 logit channels (path,
//! goal). The transposed convolution is written as one matmul and reshapes (it is exactly
//! that when kernel = stride), which is faster on the CPU than candle's conv op; its weight
//! keeps PyTorch's `ConvTranspose2d` layout `[C_in, C_out, 2, 2]`. A model that only infers
//! packs each stage's weight once as a linear layer from a cell's channels to its 4·C_out
//! taps, and runs the stages pixel-major from the encoder's tokens on: no transposed copy
//! of the tokens, and the packed product rather than gemm's, which packs its operands on
//! every call.

use super::config::ModelConfig;
use super::kernels::{
    add_channels, batch_norm_train, conv_same, scatter_affine_relu, untracked, GridLayout,
    PackedLinear,
};
use candle_core::{Module, Result, Tensor, Var};
use candle_nn::{Init, VarBuilder};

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
        add_channels(&y, &self.bias)
    }
}

/// `BatchNorm2d` (PyTorch's: batch statistics and a momentum-0.1 update of the running
/// ones, with the unbiased variance, in training; the running statistics at inference). Its
/// variables keep candle-nn's and PyTorch's names; training runs on the fused kernel of
/// `kernels`.
pub struct BatchNorm2d {
    weight: Tensor,
    bias: Tensor,
    running_mean: Var,
    running_var: Var,
}

const BN_EPS: f64 = 1e-5;
const BN_MOMENTUM: f64 = 0.1;

impl BatchNorm2d {
    pub fn new(c: usize, vb: VarBuilder) -> Result<Self> {
        let stat = |name, v| -> Result<Var> {
            Var::from_tensor(&vb.get_with_hints(c, name, Init::Const(v))?)
        };
        Ok(Self {
            weight: vb.get_with_hints(c, "weight", Init::Const(1.0))?,
            bias: vb.get_with_hints(c, "bias", Init::Const(0.0))?,
            running_mean: stat("running_mean", 0.0)?,
            running_var: stat("running_var", 1.0)?,
        })
    }

    pub fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let c = x.dim(1)?;
        if train {
            let (y, mean, var) = batch_norm_train(x, &self.weight, &self.bias, BN_EPS)?;
            let n = (x.elem_count() / c) as f64;
            let update = |running: &Var, batch: &Tensor, scale: f64| -> Result<()> {
                let batch = (batch * (BN_MOMENTUM * scale))?;
                running.set(&((running.as_tensor() * (1.0 - BN_MOMENTUM))? + batch)?)
            };
            update(&self.running_mean, &mean, 1.0)?;
            update(&self.running_var, &var, n / (n - 1.0).max(1.0))?;
            return Ok(y);
        }
        let r = |t: &Tensor| t.reshape((1, c, 1, 1));
        let (scale, shift) = self.affine()?;
        x.broadcast_mul(&r(&scale)?)?.broadcast_add(&r(&shift)?)
    }

    /// Inference BatchNorm as `y ↦ scale·y + shift` per channel.
    fn affine(&self) -> Result<(Tensor, Tensor)> {
        let scale = (self.running_var.as_tensor() + BN_EPS)?
            .sqrt()?
            .recip()?
            .mul(&self.weight)?;
        let shift = (&self.bias - self.running_mean.as_tensor().mul(&scale)?)?;
        Ok((scale, shift))
    }
}

impl Upsample2x {
    /// The weight as a packed layer from `C_in` channels to the `4·C_out` taps (channel, dy,
    /// dx), without the bias (inference folds it into the BatchNorm's affine).
    fn packed_taps(&self) -> Result<PackedLinear> {
        let c_in = self.weight.dim(0)?;
        PackedLinear::new(&self.weight.reshape((c_in, self.c_out * 4))?.t()?, None)
    }
}

/// One inference stage in two passes on a pixel-major input `[B·h·w, C_in]`: the taps of
/// every cell by the packed product, then scattered into the doubled grid with the bias,
/// BatchNorm and ReLU applied on the way (separately, they were four more passes over the
/// stage's output and two permuting copies).
fn stage_inference(
    (up, bn, taps): (&Upsample2x, &BatchNorm2d, &PackedLinear),
    x: &Tensor,
    (b, h, w): (usize, usize, usize),
    layout: GridLayout,
) -> Result<Tensor> {
    let y = taps.forward(x, false)?.reshape((b, h * w, 4 * up.c_out))?;
    let (scale, shift) = bn.affine()?;
    // max(0, scale·(y + bias) + shift)
    let shift = ((&up.bias * &scale)? + shift)?;
    scatter_affine_relu(&y, (h, w), (scale.to_vec1()?, shift.to_vec1()?), layout)
}

pub struct Decoder {
    stages: Vec<(Upsample2x, BatchNorm2d)>,
    /// Each stage's packed taps, for a model that only infers (and has stages).
    packed: Option<Vec<PackedLinear>>,
    head_weight: Tensor,
    head_bias: Tensor,
    side: usize,
}

impl Decoder {
    pub fn new(c: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        let mut stages = Vec::new();
        let mut c_in = c.dim;
        for (i, &c_out) in c.decoder_channels.iter().enumerate() {
            let vb = vb.pp(format!("stages.{i}"));
            let bn = BatchNorm2d::new(c_out, vb.pp("bn"))?;
            stages.push((Upsample2x::new(c_in, c_out, vb.pp("up"))?, bn));
            c_in = c_out;
        }
        let frozen = !stages.is_empty()
            && stages
                .iter()
                .all(|(up, bn)| untracked(&[&up.weight, &up.bias, &bn.weight, &bn.bias]));
        let packed = if frozen {
            Some(
                stages
                    .iter()
                    .map(|(up, _)| up.packed_taps())
                    .collect::<Result<_>>()?,
            )
        } else {
            None
        };
        // candle-nn's default initialisation of a convolution.
        let k = c.final_kernel;
        let bound = 1.0 / (c_in as f64).sqrt();
        let vb = vb.pp("head");
        Ok(Self {
            stages,
            packed,
            head_weight: vb.get_with_hints(
                (2, c_in, k, k),
                "weight",
                candle_nn::init::DEFAULT_KAIMING_NORMAL,
            )?,
            head_bias: vb.get_with_hints(
                2,
                "bias",
                Init::Uniform {
                    lo: -bound,
                    up: bound,
                },
            )?,
            side: c.side(),
        })
    }

    /// Tokens `[B, N, D]` → logits `[B, 2, H, W]`.
    pub fn forward(&self, tokens: &Tensor, train: bool) -> Result<Tensor> {
        let (b, _, d) = tokens.dims3()?;
        let x = match &self.packed {
            Some(packed) if !train && untracked(&[tokens]) => {
                self.stages_inference(packed, tokens)?
            }
            _ => {
                let mut x = tokens
                    .transpose(1, 2)?
                    .reshape((b, d, self.side, self.side))?;
                for (up, bn) in &self.stages {
                    x = bn.forward(&up.forward(&x)?, train)?.relu()?;
                }
                x
            }
        };
        add_channels(&conv_same(&x, &self.head_weight)?, &self.head_bias)
    }

    /// The stages of a model that only infers: tokens `[B, N, D]` (pixel-major already) →
    /// the last stage's grid `[B, C, H, W]`.
    fn stages_inference(&self, packed: &[PackedLinear], tokens: &Tensor) -> Result<Tensor> {
        let (b, n, d) = tokens.dims3()?;
        let mut x = tokens.reshape((b * n, d))?;
        let mut side = self.side;
        for (i, ((up, bn), taps)) in self.stages.iter().zip(packed).enumerate() {
            let last = i + 1 == self.stages.len();
            let layout = if last {
                GridLayout::ChannelMajor
            } else {
                GridLayout::PixelMajor
            };
            x = stage_inference((up, bn, taps), &x, (b, side, side), layout)?;
            side *= 2;
            if !last {
                x = x.reshape((b * side * side, up.c_out))?;
            }
        }
        Ok(x)
    }
}
