//! Scaled dot-product attention as one graph node.

use super::{
    activation::{SoftmaxGrad, SoftmaxLastDim},
    f32_slice, fast_path,
};
use candle_core::{CpuStorage, CustomOp3, Device, Layout, Result, Shape, Tensor, D};

/// Scaled dot-product attention `softmax(q·kᵀ·scale + mask)·v` as one graph node, for
/// `q` `[B, H, Nq, d]`, `k`, `v` `[B, H, Nk, d]`. Inside, plain tensor ops run untracked;
/// the backward pass recomputes the attention matrix. As separate nodes, each of the
/// matmul, scale, mask, softmax and dropout would have candle's backward allocate and
/// accumulate a gradient of that `[B, H, Nq, Nk]` matrix.
struct Attention {
    scale: f64,
    /// Additive, broadcastable to `[B, H, Nq, Nk]`.
    mask: Option<Tensor>,
    /// Dropout on the attention weights: probability and the seed of its mask, so that the
    /// backward pass drops what the forward pass dropped.
    dropout: Option<(f32, u64)>,
}

fn cpu_tensor(s: &CpuStorage, l: &Layout, op: &str) -> Result<Tensor> {
    Tensor::from_slice(f32_slice(s, l, op)?, l.shape(), &Device::Cpu)
}

fn into_storage(t: &Tensor) -> Result<(CpuStorage, Shape)> {
    Ok((
        CpuStorage::F32(t.flatten_all()?.to_vec1::<f32>()?),
        t.shape().clone(),
    ))
}

/// The attention scores `q·kᵀ·scale + mask`; the scale goes on `q`, a factor Nk/d smaller
/// than the scores.
fn scores(q: &Tensor, k: &Tensor, scale: f64, mask: Option<&Tensor>) -> Result<Tensor> {
    let s = (q * scale)?.matmul(&k.t()?)?;
    match mask {
        Some(m) => s.broadcast_add(m),
        None => Ok(s),
    }
}

impl Attention {
    /// The attention weights and the dropout mask (0 or 1/(1 − p)), if any.
    fn weights(&self, q: &Tensor, k: &Tensor) -> Result<(Tensor, Option<Tensor>)> {
        let p = scores(q, k, self.scale, self.mask.as_ref())?
            .contiguous()?
            .apply_op1_no_bwd(&SoftmaxLastDim)?;
        match self.dropout {
            None => Ok((p, None)),
            Some((prob, seed)) => {
                use rand::{Rng, SeedableRng};
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
                let keep = 1.0 / (1.0 - prob);
                let mask: Vec<f32> = (0..p.elem_count())
                    .map(|_| {
                        if rng.random::<f32>() < prob {
                            0.0
                        } else {
                            keep
                        }
                    })
                    .collect();
                let mask = Tensor::from_vec(mask, p.shape(), p.device())?;
                Ok((p, Some(mask)))
            }
        }
    }
}

impl CustomOp3 for Attention {
    fn name(&self) -> &'static str {
        "navone-attention"
    }

    fn cpu_fwd(
        &self,
        qs: &CpuStorage,
        ql: &Layout,
        ks: &CpuStorage,
        kl: &Layout,
        vs: &CpuStorage,
        vl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let q = cpu_tensor(qs, ql, self.name())?;
        let k = cpu_tensor(ks, kl, self.name())?;
        let v = cpu_tensor(vs, vl, self.name())?;
        let (p, mask) = self.weights(&q, &k)?;
        let p = match mask {
            Some(m) => (p * m)?,
            None => p,
        };
        into_storage(&p.matmul(&v)?)
    }

    fn bwd(
        &self,
        q: &Tensor,
        k: &Tensor,
        v: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (q, k, v, g) = (q.detach(), k.detach(), v.detach(), grad.detach());
        let (p, mask) = self.weights(&q, &k)?;
        let g_v = g.matmul(&v.t()?)?;
        // Through the dropout mask, then the softmax.
        let (dv, dp) = match &mask {
            Some(m) => ((&p * m)?.t()?.matmul(&g)?, (g_v * m)?),
            None => (p.t()?.matmul(&g)?, g_v),
        };
        let ds = (p
            .contiguous()?
            .apply_op2_no_bwd(&dp.contiguous()?, &SoftmaxGrad)?
            * self.scale)?;
        let dq = ds.matmul(&k)?;
        let dk = ds.t()?.matmul(&q)?;
        Ok((Some(dq), Some(dk), Some(dv)))
    }
}

/// Differentiable `softmax(q·kᵀ·scale + mask)·dropout·v`; see [`Attention`]. `dropout` is
/// the probability and the seed of this call's mask (training only).
pub fn attention(
    q: &Tensor,
    k: &Tensor,
    v: &Tensor,
    scale: f64,
    mask: Option<&Tensor>,
    dropout: Option<(f32, u64)>,
) -> Result<Tensor> {
    let op = Attention {
        scale,
        mask: mask.map(|m| m.detach()),
        dropout,
    };
    if fast_path(q) {
        q.contiguous()?
            .apply_op3(&k.contiguous()?, &v.contiguous()?, op)
    } else {
        let p = candle_nn::ops::softmax(&scores(q, k, scale, mask)?, D::Minus1)?;
        let p = match dropout {
            Some((prob, _)) => candle_nn::ops::dropout(&p, prob)?,
            None => p,
        };
        p.matmul(v)
    }
}
