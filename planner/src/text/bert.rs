//! BERT's encoder for inference on the network's fused kernels: embeddings (word, position,
//! token type) and layer norm, then Post-LN layers `x ← LN(x + Attn(x)); x ← LN(x + FFN(x))`
//! whose linear layers are single gemm calls with the bias (and the first feed-forward
//! layer's GELU) fused in, on weights stored column-major once at load, and whose attention
//! reads each head's columns of the projections in place (`model::kernels`). It computes
//! what candle-transformers' `BertModel` computes (Hugging Face's `BertModel`'s last hidden
//! state), without its per-op split of heads, separate bias and activation passes and
//! fresh buffers, which made a 40-token instruction through MiniLM take 15 ms here.

use crate::model::kernels;
use crate::model::layers::Linear;
use candle_core::{DType, Result, Tensor};
use candle_nn::Module;
use candle_nn::VarBuilder;
use serde::Deserialize;

/// The fields of a Hugging Face `config.json` this encoder reads; a model that needs others
/// (another activation or position embedding) is refused at load by [`BertConfig::check`].
#[derive(Debug, Clone, Deserialize)]
pub struct BertConfig {
    pub vocab_size: usize,
    pub hidden_size: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub intermediate_size: usize,
    pub max_position_embeddings: usize,
    #[serde(default = "default_type_vocab")]
    pub type_vocab_size: usize,
    #[serde(default = "default_eps")]
    pub layer_norm_eps: f64,
    #[serde(default = "default_act")]
    pub hidden_act: String,
    #[serde(default = "default_position")]
    pub position_embedding_type: String,
}

fn default_type_vocab() -> usize {
    2
}
fn default_eps() -> f64 {
    1e-12
}
fn default_act() -> String {
    "gelu".into()
}
fn default_position() -> String {
    "absolute".into()
}

impl BertConfig {
    /// `Err(field, what was expected)` for a configuration this encoder cannot run.
    pub fn check(&self) -> std::result::Result<(), String> {
        if self.hidden_act != "gelu" {
            return Err(format!(
                "hidden_act is {:?}; this encoder runs \"gelu\" (exact, erf) only",
                self.hidden_act
            ));
        }
        if self.position_embedding_type != "absolute" {
            return Err(format!(
                "position_embedding_type is {:?}; this encoder runs \"absolute\" only",
                self.position_embedding_type
            ));
        }
        if !self.hidden_size.is_multiple_of(self.num_attention_heads) {
            return Err(format!(
                "hidden_size {} is not a multiple of num_attention_heads {}",
                self.hidden_size, self.num_attention_heads
            ));
        }
        Ok(())
    }

    /// Multiply-add FLOPs (×2) of the encoder's layers for `t` tokens: the four attention
    /// projections, the feed-forward block, and the scores and weighted sums.
    pub fn flops(&self, t: usize) -> f64 {
        let (t, d, f) = (
            t as f64,
            self.hidden_size as f64,
            self.intermediate_size as f64,
        );
        let per_layer = 2.0 * t * (4.0 * d * d + 2.0 * d * f) + 2.0 * 2.0 * t * t * d;
        self.num_hidden_layers as f64 * per_layer
    }
}

/// Layer normalisation with the model's epsilon (inference only).
struct Norm {
    weight: Tensor,
    bias: Tensor,
    eps: f32,
}

impl Norm {
    fn new(dim: usize, eps: f64, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            weight: vb.get(dim, "weight")?,
            bias: vb.get(dim, "bias")?,
            eps: eps as f32,
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        candle_nn::ops::layer_norm(&x.contiguous()?, &self.weight, &self.bias, self.eps)
    }
}

/// A linear layer from a checkpoint's `[out, in]` weight and bias (packed: see [`Linear`]).
fn dense(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Linear> {
    Linear::new(
        vb.get((out_dim, in_dim), "weight")?,
        Some(vb.get(out_dim, "bias")?),
    )
}

/// BERT's self-attention, its query, key and value projections packed as one linear layer:
/// one product over the input and one hand-over to the threads instead of three (the
/// encoder on 20 tokens: 8.2 → 6.6–7.0 ms on one thread, 4.4 → 3.5 ms on two).
struct SelfAttention {
    qkv: Linear,
    out: Linear,
    heads: usize,
}

impl SelfAttention {
    fn new(c: &BertConfig, vb: VarBuilder) -> Result<Self> {
        let (d, s) = (c.hidden_size, vb.pp("self"));
        // The three projections' outputs side by side: [3D, D] weights, [3D] biases.
        let stacked = |get: &dyn Fn(&VarBuilder) -> Result<Tensor>| -> Result<Tensor> {
            let parts = ["query", "key", "value"].map(|n| get(&s.pp(n)));
            Tensor::cat(&parts.into_iter().collect::<Result<Vec<_>>>()?, 0)
        };
        Ok(Self {
            qkv: Linear::new(
                stacked(&|p| p.get((d, d), "weight"))?,
                Some(stacked(&|p| p.get(d, "bias"))?),
            )?,
            out: dense(d, d, vb.pp("output").pp("dense"))?,
            heads: c.num_attention_heads,
        })
    }

    /// `x` `[B, T, D]` attends to itself; `mask` additive, `[B, 1, 1, T]`.
    fn forward(&self, x: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let (b, t, d) = x.dims3()?;
        let y = self.qkv.forward(x)?;
        let part = |i: usize| y.narrow(2, i * d, d);
        let scale = 1.0 / ((d / self.heads) as f64).sqrt();
        let o = if kernels::untracked(&[&y]) {
            kernels::frozen_attention(
                &part(0)?,
                &part(1)?,
                &part(2)?,
                self.heads,
                scale,
                Some(mask),
            )?
        } else {
            let split = |x: Tensor| {
                x.reshape((b, t, self.heads, d / self.heads))?
                    .transpose(1, 2)?
                    .contiguous()
            };
            let (q, k, v) = (split(part(0)?)?, split(part(1)?)?, split(part(2)?)?);
            kernels::attention(&q, &k, &v, scale, Some(mask), None)?
                .transpose(1, 2)?
                .reshape((b, t, d))?
        };
        self.out.forward(&o)
    }
}

/// One Post-LN encoder layer.
struct Layer {
    attn: SelfAttention,
    attn_norm: Norm,
    up: Linear,
    down: Linear,
    out_norm: Norm,
}

impl Layer {
    fn new(c: &BertConfig, vb: VarBuilder) -> Result<Self> {
        let (d, eps) = (c.hidden_size, c.layer_norm_eps);
        let a = vb.pp("attention");
        Ok(Self {
            attn: SelfAttention::new(c, a.clone())?,
            attn_norm: Norm::new(d, eps, a.pp("output").pp("LayerNorm"))?,
            up: dense(d, c.intermediate_size, vb.pp("intermediate").pp("dense"))?,
            down: dense(c.intermediate_size, d, vb.pp("output").pp("dense"))?,
            out_norm: Norm::new(d, eps, vb.pp("output").pp("LayerNorm"))?,
        })
    }

    fn forward(&self, x: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let x = self
            .attn_norm
            .forward(&(self.attn.forward(x, mask)? + x)?)?;
        let y = self.down.forward(&self.up.forward_gelu(&x)?)?;
        self.out_norm.forward(&(y + x)?)
    }
}

/// The encoder: embeddings, then the layers; its output is the last hidden state.
pub struct Bert {
    words: Tensor,
    positions: Tensor,
    token_type: Tensor,
    embed_norm: Norm,
    layers: Vec<Layer>,
}

impl Bert {
    /// Reads a Hugging Face BERT checkpoint's tensors, with or without a `bert.` prefix.
    pub fn load(vb: VarBuilder, c: &BertConfig) -> Result<Self> {
        let vb = if vb.contains_tensor("bert.embeddings.word_embeddings.weight") {
            vb.pp("bert")
        } else {
            vb
        };
        let (e, d) = (vb.pp("embeddings"), c.hidden_size);
        let types = e.get((c.type_vocab_size, d), "token_type_embeddings.weight")?;
        Ok(Self {
            words: e.get((c.vocab_size, d), "word_embeddings.weight")?,
            positions: e.get((c.max_position_embeddings, d), "position_embeddings.weight")?,
            // Every token is of type 0 (one sentence per input).
            token_type: types.get(0)?,
            embed_norm: Norm::new(d, c.layer_norm_eps, e.pp("LayerNorm"))?,
            layers: (0..c.num_hidden_layers)
                .map(|i| Layer::new(c, vb.pp(format!("encoder.layer.{i}"))))
                .collect::<Result<_>>()?,
        })
    }

    /// The last hidden state `[B, T, hidden]` of token ids `[B, T]` (u32) with the attention
    /// mask `[B, T]` (f32, 1 token / 0 padding).
    pub fn forward(&self, ids: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let (b, t) = ids.dims2()?;
        if t > self.positions.dim(0)? {
            candle_core::bail!(
                "{t} tokens, more than the {} positions the model has",
                self.positions.dim(0)?
            )
        }
        let words = self.words.index_select(&ids.flatten_all()?, 0)?;
        let position = (self
            .positions
            .narrow(0, 0, t)?
            .broadcast_add(&self.token_type))?;
        let x = words.reshape((b, t, ()))?.broadcast_add(&position)?;
        let mut x = self.embed_norm.forward(&x)?;
        // Additive key mask, [B, 1, 1, T]: padding gets the lowest f32 (softmax weight 0).
        let mask = ((mask.to_dtype(DType::F32)? - 1.0)? * f64::from(f32::MAX))?
            .unsqueeze(1)?
            .unsqueeze(1)?;
        for layer in &self.layers {
            x = layer.forward(&x, &mask)?;
        }
        Ok(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(extra: &str) -> BertConfig {
        serde_json::from_str(&format!(
            r#"{{"vocab_size": 10, "hidden_size": 8, "num_hidden_layers": 1,
                "num_attention_heads": 2, "intermediate_size": 16,
                "max_position_embeddings": 4{extra}}}"#
        ))
        .unwrap()
    }

    #[test]
    fn a_config_this_encoder_cannot_run_is_refused_by_field() {
        assert!(config("").check().is_ok());
        let e = config(r#", "hidden_act": "relu""#).check().unwrap_err();
        assert!(e.contains("hidden_act") && e.contains("relu"), "{e}");
        let e = config(r#", "position_embedding_type": "relative_key""#)
            .check()
            .unwrap_err();
        assert!(e.contains("position_embedding_type"), "{e}");
        let mut c = config("");
        c.num_attention_heads = 3;
        let e = c.check().unwrap_err();
        assert!(e.contains("num_attention_heads 3"), "{e}");
    }

    #[test]
    fn more_tokens_than_positions_is_an_error_not_a_panic() {
        let c = config("");
        let vars = candle_nn::VarMap::new();
        let vb = VarBuilder::from_varmap(&vars, DType::F32, &candle_core::Device::Cpu);
        let bert = Bert::load(vb, &c).unwrap();
        let dev = candle_core::Device::Cpu;
        let ids = Tensor::zeros((1, 5), DType::U32, &dev).unwrap();
        let mask = Tensor::ones((1, 5), DType::F32, &dev).unwrap();
        let e = bert.forward(&ids, &mask).unwrap_err().to_string();
        assert!(e.contains("5 tokens") && e.contains("4 positions"), "{e}");
        let ids = ids.narrow(1, 0, 4).unwrap();
        let y = bert.forward(&ids, &mask.narrow(1, 0, 4).unwrap()).unwrap();
        assert_eq!(y.dims(), &[1, 4, 8]);
    }
}
