//! The Attention Residuals depth mix for inference, token by token in one pass:
//! `Σ_i softmax_i(q · RMSNorm(v_i)) · v_i`. The training path builds it from candle ops over
//! whole tensors — the normalised keys, a product and a sum per source, a concatenation,
//! a softmax, and a multiply and an add per source — each a pass over memory; the paper
//! encoder's twelve mixes of up to thirteen sources made about 12 ms of a 340 ms forward
//! pass. Here each token's rows of the sources are read while they are in cache: once for
//! the logits (the query product and the mean square, which gives `RMSNorm` without
//! storing it) and once for the weighted sum.

use super::{activation::softmax_in_place, f32_slice};
use candle_core::{bail, Result, Storage, Tensor};
use rayon::prelude::*;

const OP: &str = "navone-depth-mix";

/// Token rows per parallel task.
const ROWS: usize = 8;

/// `ε` of `RMSNorm` (as `layers::rms_normalise`).
const RMS_EPS: f32 = 1e-6;

/// The depth mix of `sources` (each `[B, N, D]`, contiguous f32 on the CPU) under the query
/// `q`, `[D]` (one for every token) or `[N, D]` (one per token). No backward pass: for
/// tensors that need no gradient (the caller checks).
pub fn frozen_depth_mix(sources: &[Tensor], q: &Tensor) -> Result<Tensor> {
    let Some(first) = sources.first() else {
        bail!("{OP}: no sources")
    };
    let (b, n, d) = first.dims3()?;
    let guards = sources
        .iter()
        .map(|s| {
            if s.dims() != first.dims() {
                bail!(
                    "{OP}: sources of shapes {:?} and {:?}",
                    first.dims(),
                    s.dims()
                )
            }
            Ok(s.storage_and_layout())
        })
        .collect::<Result<Vec<_>>>()?;
    let values = guards
        .iter()
        .map(|(s, l)| match &**s {
            Storage::Cpu(c) => f32_slice(c, l, OP),
            _ => bail!("{OP}: expected CPU tensors"),
        })
        .collect::<Result<Vec<_>>>()?;
    let per_token = match q.dims() {
        &[qd] if qd == d => false,
        &[qn, qd] if qn == n && qd == d => true,
        other => bail!("{OP}: query of shape {other:?}; expected [{d}] or [{n}, {d}]"),
    };
    let (qs, ql) = q.storage_and_layout();
    let qv = match &*qs {
        Storage::Cpu(c) => f32_slice(c, ql, OP)?,
        _ => bail!("{OP}: expected a CPU query"),
    };
    let mut out = vec![0f32; b * n * d];
    out.par_chunks_mut(ROWS * d)
        .enumerate()
        .for_each(|(block, rows)| {
            let mut weights = vec![0f32; values.len()];
            for (r, row) in rows.chunks_exact_mut(d).enumerate() {
                let t = block * ROWS + r;
                let q = if per_token {
                    &qv[(t % n) * d..][..d]
                } else {
                    &qv[..d]
                };
                for (w, v) in weights.iter_mut().zip(&values) {
                    let (dot, squares) = dot_and_squares(q, &v[t * d..][..d]);
                    *w = dot / (squares / d as f32 + RMS_EPS).sqrt();
                }
                softmax_in_place(&mut weights);
                for (&w, v) in weights.iter().zip(&values) {
                    for (o, &x) in row.iter_mut().zip(&v[t * d..][..d]) {
                        *o += w * x;
                    }
                }
            }
        });
    Tensor::from_vec(out, (b, n, d), first.device())
}

/// `(q · v, v · v)` in sixteen lanes (SIMD).
fn dot_and_squares(q: &[f32], v: &[f32]) -> (f32, f32) {
    const LANES: usize = 16;
    let (mut dot, mut sq) = ([0f32; LANES], [0f32; LANES]);
    let (qc, vc) = (q.chunks_exact(LANES), v.chunks_exact(LANES));
    let (qt, vt) = (qc.remainder(), vc.remainder());
    for (q, v) in qc.zip(vc) {
        for k in 0..LANES {
            dot[k] += q[k] * v[k];
            sq[k] += v[k] * v[k];
        }
    }
    let tail = qt.iter().zip(vt);
    let dot_tail: f32 = tail.clone().map(|(q, v)| q * v).sum();
    let sq_tail: f32 = vt.iter().map(|v| v * v).sum();
    (
        dot.iter().sum::<f32>() + dot_tail,
        sq.iter().sum::<f32>() + sq_tail,
    )
}
