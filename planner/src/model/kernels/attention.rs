//! Scaled dot-product attention as one graph node.

use super::{
    activation::{softmax_in_place, SoftmaxGrad, SoftmaxLastDim},
    f32_slice, fast_path, gemm_one_thread, SharedOut,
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

/// Multi-head attention for inference, on the projections as they come out of the linear
/// layers (`[B, N, D]`, heads side by side in D): each (batch, head) pair reads its head's
/// columns in place, scores a `[Nq, Nk]` matrix in a scratch buffer, and writes its output
/// straight into its columns of the `[B, Nq, D]` result. The pairs run in parallel. The
/// training path instead splits heads into `[B, H, N, d]` copies and merges them back.
struct FrozenAttention {
    heads: usize,
    scale: f32,
    /// Additive key mask, one `Nk` row per batch element (`[B, 1, 1, Nk]` flattened).
    mask: Option<Vec<f32>>,
}

impl CustomOp3 for FrozenAttention {
    fn name(&self) -> &'static str {
        "navone-frozen-attention"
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
        use rayon::prelude::*;
        let (q, k, v) = (
            f32_slice(qs, ql, self.name())?,
            f32_slice(ks, kl, self.name())?,
            f32_slice(vs, vl, self.name())?,
        );
        let (b, nq, d) = ql.shape().dims3()?;
        let (kb, nk, kd) = kl.shape().dims3()?;
        if (kb, kd) != (b, d) || vl.shape() != kl.shape() || d % self.heads != 0 {
            candle_core::bail!(
                "{}: queries {:?}, keys {:?}, values {:?}, {} heads",
                self.name(),
                ql.shape(),
                kl.shape(),
                vl.shape(),
                self.heads
            )
        }
        if let Some(m) = &self.mask {
            if m.len() != b * nk {
                candle_core::bail!("{}: mask of {} for {b}×{nk} keys", self.name(), m.len())
            }
        }
        let dh = d / self.heads;
        let mut out = vec![0f32; b * nq * d];
        let dst = SharedOut(out.as_mut_ptr());
        // Scaling q first (Nq·dh values) costs less than scaling the scores (Nq·Nk).
        let q: Vec<f32> = q.iter().map(|x| x * self.scale).collect();
        (0..b * self.heads).into_par_iter().for_each_init(
            || vec![0f32; nq * nk],
            |scores, job| {
                let (bi, h) = (job / self.heads, job % self.heads);
                let col = h * dh;
                let qh = q[bi * nq * d + col..].as_ptr();
                let kh = k[bi * nk * d + col..].as_ptr();
                let vh = v[bi * nk * d + col..].as_ptr();
                let (nk_, d_) = (nk as isize, d as isize);
                // SAFETY: q, k and v hold b·n·d values and these blocks stay inside them;
                // `scores` holds nq·nk; this task writes only its head's columns of `out`
                // (b·nq·d values).
                unsafe {
                    // scores = q_h · k_hᵀ: k_hᵀ[i, j] = k[j, col + i].
                    gemm_one_thread(
                        (nq, nk, dh),
                        (scores.as_mut_ptr(), nk_, false),
                        (qh, d_, 1),
                        (kh, 1, d_),
                    );
                }
                let mask = self.mask.as_ref().map(|m| &m[bi * nk..(bi + 1) * nk]);
                for row in scores.chunks_exact_mut(nk) {
                    if let Some(m) = mask {
                        row.iter_mut().zip(m).for_each(|(s, m)| *s += m);
                    }
                    softmax_in_place(row);
                }
                // out[b, :, col..col + dh] = P · v_h.
                // SAFETY: as above.
                unsafe {
                    gemm_one_thread(
                        (nq, dh, nk),
                        ({ dst }.0.add(bi * nq * d + col), d_, false),
                        (scores.as_ptr(), nk_, 1),
                        (vh, d_, 1),
                    );
                }
            },
        );
        Ok((CpuStorage::F32(out), ql.shape().clone()))
    }
}

/// Inference attention over `[B, N, D]` projections with `heads` heads (see
/// [`FrozenAttention`]); `mask` additive, `[B, 1, 1, Nk]`. No backward pass: the caller uses
/// it only where nothing needs a gradient.
pub fn frozen_attention(
    q: &Tensor,
    k: &Tensor,
    v: &Tensor,
    heads: usize,
    scale: f64,
    mask: Option<&Tensor>,
) -> Result<Tensor> {
    let mask = match mask {
        Some(m) => Some(m.flatten_all()?.to_vec1::<f32>()?),
        None => None,
    };
    let op = FrozenAttention {
        heads,
        scale: scale as f32,
        mask,
    };
    q.contiguous()?
        .apply_op3_no_bwd(&k.contiguous()?, &v.contiguous()?, &op)
}
