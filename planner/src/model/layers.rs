//! Transformer building blocks on the differentiable kernels of `kernels` (candle's own fused
//! layer norm and softmax record no backward; its layer norm still serves inference, where
//! `train == false`). A linear layer, layer norm, multi-head attention with a key mask and
//! attention dropout, the feed-forward block, and the Pre-LN cross-attention and
//! self-attention layers.

use super::{kernels, seeded};
use candle_core::{DType, Module, Result, Tensor, D};
use candle_nn::VarBuilder;

/// A fully connected layer (candle-nn's variables and initialisation) that multiplies the
/// input as one `[rows, in]` matrix: candle-nn's `Linear` broadcasts its weight over a 3-D
/// input's batch, whose backward then sums a `[B, out, in]` gradient over the batch. A
/// weight no gradient reaches (a model rebuilt for inference, the frozen text encoder), on
/// the CPU in f32, is packed once when the layer is made and the tensors dropped
/// ([`kernels::PackedLinear`]).
pub enum Linear {
    Tensors {
        weight: Tensor,
        bias: Option<Tensor>,
    },
    Packed(kernels::PackedLinear),
}

impl Linear {
    pub fn new(weight: Tensor, bias: Option<Tensor>) -> Result<Self> {
        let frozen = kernels::untracked(&[&weight])
            && bias.as_ref().is_none_or(|b| kernels::untracked(&[b]));
        Ok(if frozen {
            Self::Packed(kernels::PackedLinear::new(&weight, bias.as_ref())?)
        } else {
            Self::Tensors { weight, bias }
        })
    }
}

/// `Linear(in, out)` with a bias, initialised as candle-nn's `linear`.
pub fn linear(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Linear> {
    let l = candle_nn::linear(in_dim, out_dim, vb)?;
    Linear::new(l.weight().clone(), l.bias().cloned())
}

impl Linear {
    /// `GELU(forward(x))`, the activation fused into the product on the inference path.
    pub fn forward_gelu(&self, x: &Tensor) -> Result<Tensor> {
        self.apply(x, true)
    }

    fn apply(&self, x: &Tensor, gelu: bool) -> Result<Tensor> {
        let dims = x.dims();
        let rows = dims[..dims.len() - 1].iter().product::<usize>();
        let x = x.reshape((rows, dims[dims.len() - 1]))?;
        let (y, out_dim) = match self {
            Self::Packed(p) => (p.forward(&x, gelu)?, p.out_dim()),
            Self::Tensors { weight, bias } => {
                (tracked(&x, weight, bias.as_ref(), gelu)?, weight.dim(0)?)
            }
        };
        let mut out = dims.to_vec();
        *out.last_mut().expect("rank ≥ 1") = out_dim;
        y.reshape(out)
    }
}

/// A linear layer on tensors (training): candle's matmul, then the training kernels' bias
/// and GELU.
fn tracked(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, gelu: bool) -> Result<Tensor> {
    let y = x.matmul(&weight.t()?)?;
    let y = match bias {
        Some(b) => kernels::add_rows(&y, b)?,
        None => y,
    };
    if gelu {
        kernels::gelu_erf(&y)
    } else {
        Ok(y)
    }
}

impl Module for Linear {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.apply(x, false)
    }
}

/// Layer normalisation over the last dimension.
pub struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
}

impl LayerNorm {
    pub fn new(dim: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            weight: vb.get_with_hints(dim, "weight", candle_nn::Init::Const(1.0))?,
            bias: vb.get_with_hints(dim, "bias", candle_nn::Init::Const(0.0))?,
        })
    }

    pub fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        if train {
            kernels::layer_norm(x, &self.weight, &self.bias, 1e-6)
        } else {
            candle_nn::ops::layer_norm(&x.contiguous()?, &self.weight, &self.bias, 1e-6)
        }
    }
}

/// Parameter-free RMS normalisation over the last dimension.
pub fn rms_normalise(x: &Tensor) -> Result<Tensor> {
    let ms = x.sqr()?.mean_keepdim(D::Minus1)?;
    x.broadcast_div(&(ms + 1e-6)?.sqrt()?)
}

/// Multi-head attention: queries from one sequence, keys and values from another.
pub struct MultiHeadAttention {
    q: Linear,
    k: Linear,
    v: Linear,
    out: Linear,
    heads: usize,
    dropout_p: f64,
}

impl MultiHeadAttention {
    pub fn new(
        dim: usize,
        kv_dim: usize,
        heads: usize,
        dropout: f64,
        vb: VarBuilder,
    ) -> Result<Self> {
        Ok(Self {
            q: linear(dim, dim, vb.pp("q"))?,
            k: linear(kv_dim, dim, vb.pp("k"))?,
            v: linear(kv_dim, dim, vb.pp("v"))?,
            out: linear(dim, dim, vb.pp("out"))?,
            heads,
            dropout_p: dropout,
        })
    }

    fn split(&self, x: &Tensor) -> Result<Tensor> {
        let (b, n, d) = x.dims3()?;
        x.reshape((b, n, self.heads, d / self.heads))?
            .transpose(1, 2)?
            .contiguous()
    }

    /// `x` `[B, Nq, D]` attends to `kv` `[B, Nk, Dkv]`; `mask` is additive, broadcastable to
    /// `[B, heads, Nq, Nk]` (0 keep, large negative drop).
    pub fn forward(
        &self,
        x: &Tensor,
        kv: &Tensor,
        mask: Option<&Tensor>,
        train: bool,
    ) -> Result<Tensor> {
        let (b, n, d) = x.dims3()?;
        let scale = 1.0 / ((d / self.heads) as f64).sqrt();
        let (q, k, v) = (self.q.forward(x)?, self.k.forward(kv)?, self.v.forward(kv)?);
        if !train && kernels::untracked(&[&q, &k, &v]) {
            let y = kernels::frozen_attention(&q, &k, &v, self.heads, scale, mask)?;
            return self.out.forward(&y);
        }
        let (q, k, v) = (self.split(&q)?, self.split(&k)?, self.split(&v)?);
        let dropout = (train && self.dropout_p > 0.0)
            .then(|| (self.dropout_p as f32, seeded::next_dropout_seed()));
        let y = kernels::attention(&q, &k, &v, scale, mask, dropout)?
            .transpose(1, 2)?
            .reshape((b, n, d))?;
        self.out.forward(&y)
    }
}

/// The feed-forward block: Linear → GELU → Linear.
pub struct Mlp {
    fc1: Linear,
    fc2: Linear,
}

impl Mlp {
    pub fn new(dim: usize, hidden: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            fc1: linear(dim, hidden, vb.pp("fc1"))?,
            fc2: linear(hidden, dim, vb.pp("fc2"))?,
        })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.fc2.forward(&self.fc1.forward_gelu(x)?)
    }
}

/// A Pre-LN cross-attention layer: visual tokens query the text tokens.
/// `x ← x + CrossAttn(LN(x), LN_t(text)); x ← x + MLP(LN(x))`.
pub struct CrossLayer {
    norm_q: LayerNorm,
    norm_kv: LayerNorm,
    attn: MultiHeadAttention,
    norm_mlp: LayerNorm,
    mlp: Mlp,
}

impl CrossLayer {
    pub fn new(
        dim: usize,
        heads: usize,
        mlp_ratio: usize,
        dropout: f64,
        vb: VarBuilder,
    ) -> Result<Self> {
        Ok(Self {
            norm_q: LayerNorm::new(dim, vb.pp("norm_q"))?,
            norm_kv: LayerNorm::new(dim, vb.pp("norm_kv"))?,
            attn: MultiHeadAttention::new(dim, dim, heads, dropout, vb.pp("attn"))?,
            norm_mlp: LayerNorm::new(dim, vb.pp("norm_mlp"))?,
            mlp: Mlp::new(dim, dim * mlp_ratio, vb.pp("mlp"))?,
        })
    }

    pub fn forward(&self, x: &Tensor, text: &Tensor, mask: &Tensor, train: bool) -> Result<Tensor> {
        let kv = self.norm_kv.forward(text, train)?;
        let x =
            (x + self
                .attn
                .forward(&self.norm_q.forward(x, train)?, &kv, Some(mask), train)?)?;
        &x + self.mlp.forward(&self.norm_mlp.forward(&x, train)?)?
    }
}

/// A Pre-LN ViT layer: `x ← x + SelfAttn(LN(x)); x ← x + MLP(LN(x))`.
pub struct EncoderLayer {
    norm_attn: LayerNorm,
    attn: MultiHeadAttention,
    norm_mlp: LayerNorm,
    mlp: Mlp,
}

impl EncoderLayer {
    pub fn new(
        dim: usize,
        heads: usize,
        mlp_ratio: usize,
        dropout: f64,
        vb: VarBuilder,
    ) -> Result<Self> {
        Ok(Self {
            norm_attn: LayerNorm::new(dim, vb.pp("norm_attn"))?,
            attn: MultiHeadAttention::new(dim, dim, heads, dropout, vb.pp("attn"))?,
            norm_mlp: LayerNorm::new(dim, vb.pp("norm_mlp"))?,
            mlp: Mlp::new(dim, dim * mlp_ratio, vb.pp("mlp"))?,
        })
    }

    pub fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let h = self.norm_attn.forward(x, train)?;
        let x = (x + self.attn.forward(&h, &h, None, train)?)?;
        &x + self.mlp.forward(&self.norm_mlp.forward(&x, train)?)?
    }
}

/// Additive attention mask `[B, 1, 1, T]` from a `[B, T]` mask of 1 (token) / 0 (padding).
pub fn key_mask(mask: &Tensor) -> Result<Tensor> {
    let (b, t) = mask.dims2()?;
    let m = mask.to_dtype(DType::F32)?;
    ((m.ones_like()? - m)? * -1e9)?.reshape((b, 1, 1, t))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use candle_nn::VarMap;

    #[test]
    fn fused_inference_ops_compute_the_training_function() {
        let dev = Device::Cpu;
        let vars = VarMap::new();
        let vb = VarBuilder::from_varmap(&vars, DType::F32, &dev);
        let layer = EncoderLayer::new(32, 4, 2, 0.0, vb.pp("l")).unwrap();
        // The copy a planner infers with: nothing in it tracks ops, so its layer runs the
        // fused kernels (linear, attention) where the variables' layer runs candle's graph.
        let tensors = crate::model::checkpoint::inference_tensors(&vars).unwrap();
        assert!(tensors.values().all(|t| !t.track_op()));
        let frozen = EncoderLayer::new(
            32,
            4,
            2,
            0.0,
            VarBuilder::from_tensors(tensors, DType::F32, &dev).pp("l"),
        )
        .unwrap();
        let x = Tensor::randn(0f32, 1.0, (2, 9, 32), &dev).unwrap();
        let a = layer.forward(&x, true).unwrap();
        let b = frozen.forward(&x, false).unwrap();
        let d = crate::model::max_diff(&a, &b);
        assert!(d < 1e-5, "{d}");
    }
}
