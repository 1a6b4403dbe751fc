//! The ViT encoder with the paper's three layer connections.
//!
//! Sources are `v_0` (the encoder's input) and `v_i` (the output of layer i, a full Pre-LN
//! block with its own internal residuals).
//! - `Standard`: `v_l = layer_l(v_{l−1})`, a plain residual chain.
//! - `ArFull` (Full Attention Residuals): the input of layer l is
//!   `h_l = Σ_{i<l} softmax_i(q_l · RMSNorm(v_i)) · v_i`, per token, with the values
//!   un-normalised and no 1/√d; `q_l = w_l` is a learned vector per layer, zero-initialised so
//!   that mixing starts as the uniform mean of the sources.
//! - `ArFullSq`: `q_l^(n) = w_l + f_θ(e_n)` with `f_θ` a zero-initialised linear map of token
//!   n's patch positional embedding (paper eq. 3), shared by all layers.
//!
//! Output: `Standard` returns `LN(v_L)`. The AR variants mix once more with their own query
//! `q_{L+1}` over all sources `v_0 … v_L` (so the last layer's output is not privileged over
//! earlier depths) and return `LN` of that mix.

use super::config::{Attention, ModelConfig};
use super::kernels;
use super::layers::{rms_normalise, EncoderLayer, LayerNorm, Linear};
use candle_core::{Result, Tensor, D};
use candle_nn::{Module, VarBuilder};

pub struct Encoder {
    layers: Vec<EncoderLayer>,
    /// `w_2 … w_{L+1}` (AR variants; layer 1 has a single source, `v_0`, so no query).
    queries: Vec<Tensor>,
    /// `f_θ` (ArFullSq).
    spatial: Option<Linear>,
    norm: LayerNorm,
    attention: Attention,
}

impl Encoder {
    pub fn new(c: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        let layers = (0..c.encoder_layers)
            .map(|i| {
                EncoderLayer::new(
                    c.dim,
                    c.heads,
                    c.mlp_ratio,
                    c.attn_dropout,
                    vb.pp(format!("layers.{i}")),
                )
            })
            .collect::<Result<_>>()?;
        let queries = if c.attention == Attention::Standard {
            Vec::new()
        } else {
            (1..=c.encoder_layers)
                .map(|i| {
                    vb.get_with_hints(
                        c.dim,
                        &format!("depth_query.{i}"),
                        candle_nn::Init::Const(0.0),
                    )
                })
                .collect::<Result<_>>()?
        };
        let spatial = if c.attention == Attention::ArFullSq {
            let vb = vb.pp("spatial_query");
            let w = vb.get_with_hints((c.dim, c.dim), "weight", candle_nn::Init::Const(0.0))?;
            let b = vb.get_with_hints(c.dim, "bias", candle_nn::Init::Const(0.0))?;
            Some(Linear::new(w, Some(b))?)
        } else {
            None
        };
        Ok(Self {
            layers,
            queries,
            spatial,
            norm: LayerNorm::new(c.dim, vb.pp("norm"))?,
            attention: c.attention,
        })
    }

    /// Depth-wise softmax mix of `sources` (each `[B, N, D]`) with query `q` (`[D]` or
    /// `[N, D]`); `keys` holds `RMSNorm` of each source, computed once per source rather than
    /// once per mix that reads it.
    pub fn mix(sources: &[Tensor], keys: &[Tensor], q: &Tensor) -> Result<Tensor> {
        let logits = keys
            .iter()
            .map(|k| kernels::mul_rows(k, q)?.sum_keepdim(D::Minus1))
            .collect::<Result<Vec<_>>>()?;
        // Softmax over the sources as a last-dimension softmax, then a running weighted sum
        // (candle reduces over a leading dimension slowly).
        let weights = kernels::softmax_last_dim(&Tensor::cat(&logits, D::Minus1)?)?;
        let mut out = sources[0].broadcast_mul(&weights.narrow(D::Minus1, 0, 1)?)?;
        for (i, v) in sources.iter().enumerate().skip(1) {
            out = (out + v.broadcast_mul(&weights.narrow(D::Minus1, i, 1)?)?)?;
        }
        Ok(out)
    }

    /// `x` `[B, N, D]`, `pos` the patch positional embeddings `[N, D]`.
    pub fn forward(&self, x: &Tensor, pos: &Tensor, train: bool) -> Result<Tensor> {
        if self.attention == Attention::Standard {
            let mut h = x.clone();
            for layer in &self.layers {
                h = layer.forward(&h, train)?;
            }
            return self.norm.forward(&h, train);
        }
        let bias = match &self.spatial {
            Some(f) => Some(f.forward(pos)?),
            None => None,
        };
        // queries[k] serves the mix with k + 2 sources (the input of layer k + 2, or the
        // output after the last layer).
        let query = |k: usize| match &bias {
            Some(b) => b.broadcast_add(&self.queries[k]),
            None => Ok(self.queries[k].clone()),
        };
        // Where nothing trains, one fused pass per mix, which needs no stored keys.
        let fused = !train
            && kernels::untracked(&[x])
            && bias.as_ref().is_none_or(|b| !b.track_op())
            && self.queries.iter().all(|q| !q.track_op());
        let mut sources = vec![x.clone()];
        let mut keys = Vec::new();
        let mix = |sources: &[Tensor], keys: &mut Vec<Tensor>, q: Tensor| -> Result<Tensor> {
            if fused {
                return kernels::frozen_depth_mix(sources, &q);
            }
            for v in &sources[keys.len()..] {
                keys.push(rms_normalise(v)?);
            }
            Self::mix(sources, keys, &q)
        };
        for (l, layer) in self.layers.iter().enumerate() {
            let h = if l == 0 {
                x.clone()
            } else {
                mix(&sources, &mut keys, query(l - 1)?)?
            };
            sources.push(layer.forward(&h, train)?);
        }
        let out = mix(&sources, &mut keys, query(self.layers.len() - 1)?)?;
        self.norm.forward(&out, train)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::max_diff;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    fn config(attention: Attention) -> ModelConfig {
        let mut c = ModelConfig::parse(include_str!("../../../configs/model/tiny.ron"), "tiny.ron")
            .unwrap();
        c.attention = attention;
        c.attn_dropout = 0.0;
        c
    }

    #[test]
    fn zero_query_mix_is_the_uniform_mean() {
        let dev = Device::Cpu;
        let sources: Vec<Tensor> = (0..4)
            .map(|i| Tensor::randn(i as f32, 1.0, (2, 5, 8), &dev).unwrap())
            .collect();
        let keys: Vec<Tensor> = sources.iter().map(|v| rms_normalise(v).unwrap()).collect();
        let mixed = Encoder::mix(
            &sources,
            &keys,
            &Tensor::zeros(8, DType::F32, &dev).unwrap(),
        )
        .unwrap();
        let mean = (Tensor::stack(&sources, 0).unwrap().sum(0).unwrap() / 4.0).unwrap();
        assert!(max_diff(&mixed, &mean) < 1e-6);
    }

    /// Sets every variable whose name ends with one of `suffixes` to zero.
    fn zero(vars: &VarMap, suffixes: &[&str]) {
        for (name, var) in vars.data().lock().unwrap().iter() {
            if suffixes.iter().any(|s| name.ends_with(s)) {
                var.set(&var.as_tensor().zeros_like().unwrap()).unwrap();
            }
        }
    }

    /// A ramp over the features, `b_k = k / dim` (not constant: a layer norm removes a
    /// constant shift).
    fn ramp(dim: usize) -> Tensor {
        (Tensor::arange(0f32, dim as f32, &Device::Cpu).unwrap() / dim as f64).unwrap()
    }

    /// Adds [`ramp`] to layer `l`'s attention output bias.
    fn nudge(vars: &VarMap, l: usize) {
        let data = vars.data().lock().unwrap();
        let var = &data[&format!("layers.{l}.attn.out.bias")];
        let dim = var.as_tensor().dims1().unwrap();
        var.set(&(var.as_tensor() + ramp(dim)).unwrap()).unwrap();
    }

    #[test]
    fn standard_is_a_plain_residual_chain_and_ar_starts_uniform() {
        let dev = Device::Cpu;
        let c = config(Attention::Standard);
        let x = Tensor::randn(0f32, 1.0, (2, c.tokens(), c.dim), &dev).unwrap();
        let pos = Tensor::randn(0f32, 0.02, (c.tokens(), c.dim), &dev).unwrap();
        let vars = VarMap::new();
        let enc = Encoder::new(&c, VarBuilder::from_varmap(&vars, DType::F32, &dev)).unwrap();
        let out = enc.forward(&x, &pos, false).unwrap();
        // Every layer feeds the next and counts: nudging the first layer moves the output.
        let first = VarMap::new();
        let enc1 = Encoder::new(&c, VarBuilder::from_varmap(&first, DType::F32, &dev)).unwrap();
        for (name, var) in first.data().lock().unwrap().iter() {
            var.set(vars.data().lock().unwrap()[name].as_tensor())
                .unwrap();
        }
        nudge(&first, 0);
        assert!(max_diff(&enc1.forward(&x, &pos, false).unwrap(), &out) > 1e-3);
        // With every block's residual branches zeroed (attention output and second MLP
        // projection), each Pre-LN block is the identity, so the chain returns LN(x).
        zero(
            &vars,
            &[
                "attn.out.weight",
                "attn.out.bias",
                "mlp.fc2.weight",
                "mlp.fc2.bias",
            ],
        );
        let identity = enc.forward(&x, &pos, false).unwrap();
        let want = enc.norm.forward(&x, false).unwrap();
        assert!(max_diff(&identity, &want) < 1e-5);
        // One non-zero branch at the last layer: LN(x + b) for its output bias b.
        nudge(&vars, c.encoder_layers - 1);
        let shifted = enc.forward(&x, &pos, false).unwrap();
        let want = enc
            .norm
            .forward(&x.broadcast_add(&ramp(c.dim)).unwrap(), false)
            .unwrap();
        assert!(max_diff(&shifted, &want) < 1e-4);
        assert!(max_diff(&shifted, &identity) > 1e-2, "the branch counts");

        // The same layers connected by Full Attention Residuals at initialisation: every layer
        // reads the mean of all earlier sources, and the output is LN of the mean of all.
        for attention in [Attention::ArFull, Attention::ArFullSq] {
            let c = config(attention);
            let vars_ar = VarMap::new();
            let ar = Encoder::new(&c, VarBuilder::from_varmap(&vars_ar, DType::F32, &dev)).unwrap();
            // Copy the (random) layer weights so that only the connection differs.
            for (name, var) in vars_ar.data().lock().unwrap().iter() {
                if let Some(v) = first.data().lock().unwrap().get(name) {
                    var.set(v.as_tensor()).unwrap();
                }
            }
            let mut sources = vec![x.clone()];
            for l in &ar.layers {
                let mean = (Tensor::stack(&sources, 0).unwrap().sum(0).unwrap()
                    / sources.len() as f64)
                    .unwrap();
                sources.push(l.forward(&mean, false).unwrap());
            }
            let mean = (Tensor::stack(&sources, 0).unwrap().sum(0).unwrap() / sources.len() as f64)
                .unwrap();
            let want = ar.norm.forward(&mean, false).unwrap();
            assert!(
                max_diff(&ar.forward(&x, &pos, false).unwrap(), &want) < 1e-5,
                "{attention:?}"
            );
        }
    }
}
