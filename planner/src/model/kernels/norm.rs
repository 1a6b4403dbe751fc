//! Layer normalisation over the last dimension and training-mode batch normalisation.

use super::{
    channel_planes, f32_slice, fast_path, lanes_fold, lanes_sum, lanes_sum2, last_dim, rows,
    two_rows,
};
use candle_core::{CpuStorage, CustomOp1, CustomOp2, CustomOp3, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

/// Layer normalisation over the last dimension `(x − μ)/√(σ² + ε)·w + b` from `(x, w, b)`.
struct LayerNormOp {
    eps: f32,
}

/// Mean and 1/σ of one row.
fn row_stats(x: &[f32], eps: f32) -> (f32, f32) {
    let n = x.len() as f32;
    let mean = lanes_fold(x, 0.0, |a, b| a + b) / n;
    let var = lanes_sum(x, |v| (v - mean) * (v - mean)) / n;
    (mean, 1.0 / (var + eps).sqrt())
}

impl CustomOp3 for LayerNormOp {
    fn name(&self) -> &'static str {
        "navone-layer-norm"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        ws: &CpuStorage,
        wl: &Layout,
        bs: &CpuStorage,
        bl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let x = f32_slice(xs, xl, self.name())?;
        let (w, b) = (
            f32_slice(ws, wl, self.name())?,
            f32_slice(bs, bl, self.name())?,
        );
        let mut out = vec![0f32; x.len()];
        rows(&mut out, x, w.len(), |(o, x)| {
            let (mean, rstd) = row_stats(x, self.eps);
            for (((o, &x), &w), &b) in o.iter_mut().zip(x).zip(w).zip(b) {
                *o = (x - mean) * rstd * w + b;
            }
        });
        Ok((CpuStorage::F32(out), xl.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        let dx = x.apply_op3_no_bwd(&grad, w, &LayerNormInputGrad { eps: self.eps })?;
        let dwb = x.apply_op2_no_bwd(&grad, &LayerNormParamGrad { eps: self.eps })?;
        Ok((Some(dx), Some(dwb.get(0)?), Some(dwb.get(1)?)))
    }
}

/// `∂x = (1/σ)·(ĝ − mean(ĝ) − x̂·mean(ĝ·x̂))` with `ĝ = g·w`, from `(x, g, w)`.
struct LayerNormInputGrad {
    eps: f32,
}

impl CustomOp3 for LayerNormInputGrad {
    fn name(&self) -> &'static str {
        "navone-layer-norm-input-grad"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        gs: &CpuStorage,
        gl: &Layout,
        ws: &CpuStorage,
        wl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (x, g) = (
            f32_slice(xs, xl, self.name())?,
            f32_slice(gs, gl, self.name())?,
        );
        let w = f32_slice(ws, wl, self.name())?;
        let d = w.len();
        let mut out = g.to_vec();
        let row = |(o, x): (&mut [f32], &[f32])| {
            let (mean, rstd) = row_stats(x, self.eps);
            let (mut sg, mut sgx) = (0f32, 0f32);
            for ((o, &x), &w) in o.iter_mut().zip(x).zip(w) {
                *o *= w;
                sg += *o;
                sgx += *o * (x - mean) * rstd;
            }
            let (mg, mgx) = (sg / d as f32, sgx / d as f32);
            for (o, &x) in o.iter_mut().zip(x) {
                *o = rstd * (*o - mg - (x - mean) * rstd * mgx);
            }
        };
        rows(&mut out, x, d, row);
        Ok((CpuStorage::F32(out), xl.shape().clone()))
    }
}

/// `[Σ g·x̂; Σ g]` over the rows, from `(x, g)`: the gradients of `w` and `b`.
struct LayerNormParamGrad {
    eps: f32,
}

impl CustomOp2 for LayerNormParamGrad {
    fn name(&self) -> &'static str {
        "navone-layer-norm-param-grad"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        gs: &CpuStorage,
        gl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (x, g) = (
            f32_slice(xs, xl, self.name())?,
            f32_slice(gs, gl, self.name())?,
        );
        let d = last_dim(xl);
        let mut out = vec![0f32; 2 * d];
        let (dw, db) = out.split_at_mut(d);
        for (x, g) in x.chunks_exact(d).zip(g.chunks_exact(d)) {
            let (mean, rstd) = row_stats(x, self.eps);
            for (((dw, db), &x), &g) in dw.iter_mut().zip(db.iter_mut()).zip(x).zip(g) {
                *dw += g * (x - mean) * rstd;
                *db += g;
            }
        }
        Ok((CpuStorage::F32(out), Shape::from((2, d))))
    }
}

/// Differentiable layer normalisation over the last dimension.
pub fn layer_norm(x: &Tensor, w: &Tensor, b: &Tensor, eps: f64) -> Result<Tensor> {
    if fast_path(x) {
        x.contiguous()?
            .apply_op3(w, b, LayerNormOp { eps: eps as f32 })
    } else {
        candle_nn::ops::layer_norm_slow(x, w, b, eps as f32)
    }
}

/// Per-channel mean and biased variance of `x` `[B, C, H, W]`, as `[2, C]`.
struct ChannelStats;

fn bn_dims(l: &Layout) -> Result<(usize, usize)> {
    let (_, c, h, w) = l.shape().dims4()?;
    Ok((c, h * w))
}

impl CustomOp1 for ChannelStats {
    fn name(&self) -> &'static str {
        "navone-channel-stats"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = f32_slice(s, l, self.name())?;
        let (channels, plane) = bn_dims(l)?;
        let n = (x.len() / channels).max(1) as f64;
        let stats: Vec<(f32, f32)> = (0..channels)
            .into_par_iter()
            .map(|c| {
                let sum: f64 = channel_planes(x, c, channels, plane)
                    .map(|p| lanes_fold(p, 0.0, |a, b| a + b) as f64)
                    .sum();
                let mean = (sum / n) as f32;
                let sq: f64 = channel_planes(x, c, channels, plane)
                    .map(|p| lanes_sum(p, |v| (v - mean) * (v - mean)) as f64)
                    .sum();
                (mean, (sq / n) as f32)
            })
            .collect();
        Ok((
            CpuStorage::F32(two_rows(&stats)),
            Shape::from((2, channels)),
        ))
    }
}

/// `(x − μ)·w/√(σ² + ε) + b` from `(x, [w; b], [μ; σ²])`.
struct BatchNormTrain {
    eps: f32,
}

/// Per-channel scale and shift of the normalisation: `y = x·scale + shift`.
fn bn_scale_shift(p: &[f32], channels: usize, eps: f32) -> Vec<(f32, f32)> {
    (0..channels)
        .map(|c| {
            let (w, b, mean, var) = (
                p[c],
                p[channels + c],
                p[2 * channels + c],
                p[3 * channels + c],
            );
            let scale = w / (var + eps).sqrt();
            (scale, b - mean * scale)
        })
        .collect()
}

impl CustomOp3 for BatchNormTrain {
    fn name(&self) -> &'static str {
        "navone-batch-norm"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        a_s: &CpuStorage,
        al: &Layout,
        ss: &CpuStorage,
        sl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let x = f32_slice(xs, xl, self.name())?;
        let (channels, plane) = bn_dims(xl)?;
        let mut p = f32_slice(a_s, al, self.name())?.to_vec();
        p.extend_from_slice(f32_slice(ss, sl, self.name())?);
        let ss = bn_scale_shift(&p, channels, self.eps);
        let mut out = vec![0f32; x.len()];
        out.par_chunks_mut(plane)
            .zip(x.par_chunks(plane))
            .enumerate()
            .for_each(|(i, (o, x))| {
                let (scale, shift) = ss[i % channels];
                for (o, &x) in o.iter_mut().zip(x) {
                    *o = x * scale + shift;
                }
            });
        Ok((CpuStorage::F32(out), xl.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        affine: &Tensor,
        stats: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        let params = Tensor::cat(&[affine, stats], 0)?;
        // [Σ g·x̂; Σ g] per channel: the gradients of w and b.
        let sums = x.apply_op3_no_bwd(&grad, &params, &BatchNormGradSums { eps: self.eps })?;
        let all = Tensor::cat(&[&params, &sums], 0)?;
        let dx = x.apply_op3_no_bwd(&grad, &all, &BatchNormInputGrad { eps: self.eps })?;
        Ok((Some(dx), Some(sums), None))
    }
}

struct BatchNormGradSums {
    eps: f32,
}

impl CustomOp3 for BatchNormGradSums {
    fn name(&self) -> &'static str {
        "navone-batch-norm-grad-sums"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        gs: &CpuStorage,
        gl: &Layout,
        ps: &CpuStorage,
        pl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (x, g) = (
            f32_slice(xs, xl, self.name())?,
            f32_slice(gs, gl, self.name())?,
        );
        let p = f32_slice(ps, pl, self.name())?;
        let (channels, plane) = bn_dims(xl)?;
        let sums: Vec<(f32, f32)> = (0..channels)
            .into_par_iter()
            .map(|c| {
                let (mean, var) = (p[2 * channels + c], p[3 * channels + c]);
                let inv = 1.0 / (var + self.eps).sqrt();
                let (mut gx, mut gs) = (0f64, 0f64);
                for (xp, gp) in
                    channel_planes(x, c, channels, plane).zip(channel_planes(g, c, channels, plane))
                {
                    gx += lanes_sum2(gp, xp, |g, x| g * (x - mean) * inv) as f64;
                    gs += lanes_fold(gp, 0.0, |a, b| a + b) as f64;
                }
                (gx as f32, gs as f32)
            })
            .collect();
        Ok((CpuStorage::F32(two_rows(&sums)), Shape::from((2, channels))))
    }
}

/// `∂x = (w/σ)·(g − Σg/n − x̂·Σ(g·x̂)/n)` from `(x, g, [w; b; μ; σ²; Σg·x̂; Σg])`.
struct BatchNormInputGrad {
    eps: f32,
}

impl CustomOp3 for BatchNormInputGrad {
    fn name(&self) -> &'static str {
        "navone-batch-norm-input-grad"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        gs: &CpuStorage,
        gl: &Layout,
        ps: &CpuStorage,
        pl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (x, g) = (
            f32_slice(xs, xl, self.name())?,
            f32_slice(gs, gl, self.name())?,
        );
        let p = f32_slice(ps, pl, self.name())?;
        let (channels, plane) = bn_dims(xl)?;
        let n = (x.len() / channels).max(1) as f32;
        let mut out = vec![0f32; x.len()];
        out.par_chunks_mut(plane)
            .zip(x.par_chunks(plane).zip(g.par_chunks(plane)))
            .enumerate()
            .for_each(|(i, (o, (x, g)))| {
                let c = i % channels;
                let at = |row: usize| p[row * channels + c];
                let (w, mean, var, sum_gx, sum_g) = (at(0), at(2), at(3), at(4), at(5));
                let inv = 1.0 / (var + self.eps).sqrt();
                let (k, mg, mgx) = (w * inv, sum_g / n, sum_gx / n);
                for ((o, &x), &g) in o.iter_mut().zip(x).zip(g) {
                    *o = k * (g - mg - (x - mean) * inv * mgx);
                }
            });
        Ok((CpuStorage::F32(out), xl.shape().clone()))
    }
}

/// Training-mode batch normalisation of `x` `[B, C, H, W]` over the batch and both spatial
/// axes, differentiable in `x`, `weight` and `bias`; also returns the batch mean and biased
/// variance `[C]` (detached) for the running statistics.
pub fn batch_norm_train(
    x: &Tensor,
    weight: &Tensor,
    bias: &Tensor,
    eps: f64,
) -> Result<(Tensor, Tensor, Tensor)> {
    let (b, c, h, w) = x.dims4()?;
    if fast_path(x) {
        let x = x.contiguous()?;
        let stats = x.apply_op1_no_bwd(&ChannelStats)?;
        let affine = Tensor::stack(&[weight, bias], 0)?;
        let y = x.apply_op3(&affine, &stats, BatchNormTrain { eps: eps as f32 })?;
        return Ok((y, stats.get(0)?, stats.get(1)?));
    }
    let x3 = x.reshape((b, c, h * w))?;
    let n = (b * h * w) as f64;
    let per_channel = |t: &Tensor| t.sum_keepdim(2)?.sum_keepdim(0);
    let mean = (per_channel(&x3)? / n)?;
    let centred = x3.broadcast_sub(&mean)?;
    let var = (per_channel(&centred.sqr()?)? / n)?;
    let scale = (&var + eps)?
        .sqrt()?
        .recip()?
        .broadcast_mul(&weight.reshape((1, c, 1))?)?;
    let y = centred
        .broadcast_mul(&scale)?
        .broadcast_add(&bias.reshape((1, c, 1))?)?
        .reshape((b, c, h, w))?;
    Ok((y, mean.detach().flatten_all()?, var.detach().flatten_all()?))
}
