//! CPU kernels, with their backward passes, for the ops where candle's generic CPU path is
//! slow or records no gradient: the exact (erf) GELU, softmax over the last dimension, and
//! the small K×K convolutions of the decoder head and the loss filters (candle's conv2d goes
//! through an im2col buffer K² times the input and its backward through a naive transposed
//! convolution). Each is a `CustomOp` on contiguous f32 CPU tensors; on other devices or
//! dtypes the same function is computed with candle's own ops.

use candle_core::{
    bail, CpuStorage, CustomOp1, CustomOp2, CustomOp3, DType, Device, Layout, Result, Shape,
    Tensor, D,
};
use rayon::prelude::*;

/// Work below this many elements stays on the calling thread.
const PARALLEL_MIN: usize = 1 << 15;

fn f32_slice<'a>(s: &'a CpuStorage, l: &Layout, op: &str) -> Result<&'a [f32]> {
    let CpuStorage::F32(v) = s else {
        bail!(
            "{op}: expected f32, got {:?}",
            candle_core::backend::BackendStorage::dtype(s)
        )
    };
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => bail!("{op}: expected a contiguous tensor"),
    }
}

fn fast_path(x: &Tensor) -> bool {
    matches!(x.device(), Device::Cpu) && x.dtype() == DType::F32
}

/// `e^x` for f32 in a form the compiler vectorises: `2^n · 2^f` with `n = round(x·log₂e)`,
/// `2^f` a degree-6 polynomial on [−½, ½] (relative error below 2e-7); inputs are clamped to
/// [−87, 88], so the result is finite and underflows to about 1e-38.
#[inline(always)]
fn exp_f32(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    let t = x * std::f32::consts::LOG2_E;
    // Round to nearest by the 1.5·2²³ trick (`round()` is a library call that blocks
    // vectorisation).
    const MAGIC: f32 = 12_582_912.0;
    let n = (t + MAGIC) - MAGIC;
    let f = t - n;
    let p = 1.0
        + f * (std::f32::consts::LN_2
            + f * (0.240_226_5
                + f * (0.055_504_11
                    + f * (0.009_618_129 + f * (0.001_333_355 + f * 0.000_154_035)))));
    p * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// erf(x), Abramowitz & Stegun 7.1.26 (absolute error below 1.5e-7).
#[inline(always)]
fn erf_f32(x: f32) -> f32 {
    let a = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * a);
    let poly = t
        * (0.254_829_6
            + t * (-0.284_496_74 + t * (1.421_413_7 + t * (-1.453_152 + t * 1.061_405_4))));
    let y = 1.0 - poly * exp_f32(-a * a);
    y.copysign(x)
}

fn map_f32(x: &[f32], f: impl Fn(f32) -> f32 + Sync) -> Vec<f32> {
    let mut out = vec![0f32; x.len()];
    let run = |(o, i): (&mut [f32], &[f32])| {
        for (o, &i) in o.iter_mut().zip(i) {
            *o = f(i);
        }
    };
    if x.len() < PARALLEL_MIN {
        run((&mut out, x));
    } else {
        out.par_chunks_mut(PARALLEL_MIN)
            .zip(x.par_chunks(PARALLEL_MIN))
            .for_each(run);
    }
    out
}

const FRAC_1_SQRT_2: f32 = std::f32::consts::FRAC_1_SQRT_2;
/// 1 / √(2π).
const FRAC_1_SQRT_2PI: f32 = 0.398_942_3;

struct GeluErf;

impl CustomOp1 for GeluErf {
    fn name(&self) -> &'static str {
        "navone-gelu-erf"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = f32_slice(s, l, self.name())?;
        let y = map_f32(x, |x| 0.5 * x * (1.0 + erf_f32(x * FRAC_1_SQRT_2)));
        Ok((CpuStorage::F32(y), l.shape().clone()))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(
            arg.apply_op2_no_bwd(&grad.contiguous()?, &GeluErfGrad)?,
        ))
    }
}

/// `g · d/dx x·Φ(x) = g · (Φ(x) + x·φ(x))` from `(x, g)`.
struct GeluErfGrad;

impl CustomOp2 for GeluErfGrad {
    fn name(&self) -> &'static str {
        "navone-gelu-erf-grad"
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
        let mut out = vec![0f32; x.len()];
        let run = |((o, x), g): ((&mut [f32], &[f32]), &[f32])| {
            for ((o, &x), &g) in o.iter_mut().zip(x).zip(g) {
                let slope = 0.5 * (1.0 + erf_f32(x * FRAC_1_SQRT_2))
                    + x * FRAC_1_SQRT_2PI * exp_f32(-0.5 * x * x);
                *o = g * slope;
            }
        };
        out.par_chunks_mut(PARALLEL_MIN)
            .zip(x.par_chunks(PARALLEL_MIN))
            .zip(g.par_chunks(PARALLEL_MIN))
            .for_each(run);
        Ok((CpuStorage::F32(out), xl.shape().clone()))
    }
}

/// The exact GELU `x·Φ(x)` (PyTorch's `nn.GELU()`), differentiable.
pub fn gelu_erf(x: &Tensor) -> Result<Tensor> {
    if fast_path(x) {
        x.contiguous()?.apply_op1(GeluErf)
    } else {
        x.gelu_erf()
    }
}

struct SoftmaxLastDim;

impl CustomOp1 for SoftmaxLastDim {
    fn name(&self) -> &'static str {
        "navone-softmax-last-dim"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = f32_slice(s, l, self.name())?;
        let n = l.shape().dims().last().copied().unwrap_or(1).max(1);
        let mut out = vec![0f32; x.len()];
        let row = |(o, i): (&mut [f32], &[f32])| {
            let m = lanes_fold(i, f32::NEG_INFINITY, f32::max);
            for (o, &i) in o.iter_mut().zip(i) {
                *o = exp_f32(i - m);
            }
            let inv = 1.0 / lanes_fold(o, 0.0, |a, b| a + b);
            o.iter_mut().for_each(|o| *o *= inv);
        };
        rows(&mut out, x, n, row);
        Ok((CpuStorage::F32(out), l.shape().clone()))
    }

    fn bwd(&self, _arg: &Tensor, res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(
            res.apply_op2_no_bwd(&grad.contiguous()?, &SoftmaxGrad)?,
        ))
    }
}

/// Applies `f` to each pair of `n`-long rows, in parallel for large inputs.
fn rows(out: &mut [f32], x: &[f32], n: usize, f: impl Fn((&mut [f32], &[f32])) + Sync + Send) {
    if x.len() < PARALLEL_MIN {
        out.chunks_mut(n).zip(x.chunks(n)).for_each(f);
    } else {
        let per = (PARALLEL_MIN / n).max(1) * n;
        out.par_chunks_mut(per)
            .zip(x.par_chunks(per))
            .for_each(|(o, i)| o.chunks_mut(n).zip(i.chunks(n)).for_each(&f));
    }
}

/// A fold over 8 interleaved lanes, which the compiler vectorises (a single running value
/// is a serial dependency it may not reorder).
#[inline(always)]
fn lanes_fold(v: &[f32], init: f32, f: impl Fn(f32, f32) -> f32) -> f32 {
    let mut acc = [init; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, &x) in acc.iter_mut().zip(c) {
            *a = f(*a, x);
        }
    }
    let mut r = acc.into_iter().fold(init, &f);
    for &x in rest {
        r = f(r, x);
    }
    r
}

/// `∂x = y ⊙ (g − Σ g ⊙ y)` per last-dimension row, from `(y, g)`.
struct SoftmaxGrad;

impl CustomOp2 for SoftmaxGrad {
    fn name(&self) -> &'static str {
        "navone-softmax-grad"
    }

    fn cpu_fwd(
        &self,
        ys: &CpuStorage,
        yl: &Layout,
        gs: &CpuStorage,
        gl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (y, g) = (
            f32_slice(ys, yl, self.name())?,
            f32_slice(gs, gl, self.name())?,
        );
        let n = yl.shape().dims().last().copied().unwrap_or(1).max(1);
        // The output starts as g and is rewritten row by row.
        let mut out = g.to_vec();
        rows(&mut out, y, n, |(o, y)| {
            let mut acc = [0f32; 8];
            let (oc, yc) = (o.chunks_exact(8), y.chunks_exact(8));
            let (orest, yrest) = (oc.remainder(), yc.remainder());
            for (a, b) in oc.zip(yc) {
                for ((s, &g), &y) in acc.iter_mut().zip(a).zip(b) {
                    *s += g * y;
                }
            }
            let dot =
                acc.iter().sum::<f32>() + orest.iter().zip(yrest).map(|(g, y)| g * y).sum::<f32>();
            for (o, &y) in o.iter_mut().zip(y) {
                *o = y * (*o - dot);
            }
        });
        Ok((CpuStorage::F32(out), yl.shape().clone()))
    }
}

/// Softmax over the last dimension, differentiable (candle's fused one records no backward).
pub fn softmax_last_dim(x: &Tensor) -> Result<Tensor> {
    if fast_path(x) {
        x.contiguous()?.apply_op1(SoftmaxLastDim)
    } else {
        candle_nn::ops::softmax(x, D::Minus1)
    }
}

/// Shapes of a same-size convolution: input `[B, C_in, H, W]`, weight `[C_out, C_in, K, K]`.
#[derive(Clone, Copy)]
struct ConvDims {
    b: usize,
    c_in: usize,
    c_out: usize,
    h: usize,
    w: usize,
    k: usize,
}

impl ConvDims {
    fn of(x: &Shape, w: &Shape) -> Result<Self> {
        let (b, c_in, h, wd) = x.dims4()?;
        let (c_out, wc, k, k2) = w.dims4()?;
        if wc != c_in || k != k2 || k % 2 == 0 {
            bail!(
                "conv: input {:?} and weight {:?} do not make a same-size odd-kernel convolution",
                x.dims(),
                w.dims()
            )
        }
        Ok(Self {
            b,
            c_in,
            c_out,
            h,
            w: wd,
            k,
        })
    }

    /// For tap column `kx`: the output columns whose input column `x + kx − K/2` is inside.
    fn columns(&self, kx: usize) -> (usize, usize) {
        let p = self.k / 2;
        (
            p.saturating_sub(kx),
            (self.w + p).saturating_sub(kx).min(self.w),
        )
    }
}

/// One output plane: `out[y, x] = Σ_{c, ky, kx} w[c, ky, kx] · x[c, y + ky − p, x + kx − p]`.
fn conv_plane(d: &ConvDims, x: &[f32], w: &[f32], out: &mut [f32]) {
    let (h, wd, k, p) = (d.h, d.w, d.k, d.k / 2);
    for y in 0..h {
        let o_row = &mut out[y * wd..(y + 1) * wd];
        for c in 0..d.c_in {
            for ky in 0..k {
                let Some(sy) = (y + ky).checked_sub(p).filter(|&s| s < h) else {
                    continue;
                };
                let i_row = &x[(c * h + sy) * wd..(c * h + sy + 1) * wd];
                for kx in 0..k {
                    let wv = w[(c * k + ky) * k + kx];
                    let (x0, x1) = d.columns(kx);
                    let shift = x0 + kx - p;
                    for (o, &i) in o_row[x0..x1].iter_mut().zip(&i_row[shift..shift + x1 - x0]) {
                        *o += wv * i;
                    }
                }
            }
        }
    }
}

fn conv_forward(d: &ConvDims, x: &[f32], w: &[f32]) -> Vec<f32> {
    let (plane_in, plane) = (d.c_in * d.h * d.w, d.h * d.w);
    let mut out = vec![0f32; d.b * d.c_out * plane];
    let weights = d.c_in * d.k * d.k;
    out.par_chunks_mut(plane).enumerate().for_each(|(i, o)| {
        let (b, co) = (i / d.c_out, i % d.c_out);
        conv_plane(
            d,
            &x[b * plane_in..(b + 1) * plane_in],
            &w[co * weights..(co + 1) * weights],
            o,
        );
    });
    out
}

/// Same-size K×K convolution (stride 1, zero padding K/2, no bias).
struct Conv;

impl CustomOp2 for Conv {
    fn name(&self) -> &'static str {
        "navone-conv"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        ws: &CpuStorage,
        wl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let d = ConvDims::of(xl.shape(), wl.shape())?;
        let out = conv_forward(
            &d,
            f32_slice(xs, xl, self.name())?,
            f32_slice(ws, wl, self.name())?,
        );
        Ok((CpuStorage::F32(out), Shape::from((d.b, d.c_out, d.h, d.w))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        let gx = if x.track_op() {
            // The input's gradient is the same convolution of the output's gradient with the
            // kernel flipped in space and its channel axes swapped.
            let (c_out, c_in, k, _) = w.dims4()?;
            let wv = w.flatten_all()?.to_vec1::<f32>()?;
            let mut flipped = vec![0f32; wv.len()];
            for o in 0..c_out {
                for c in 0..c_in {
                    for ky in 0..k {
                        for kx in 0..k {
                            flipped[((c * c_out + o) * k + (k - 1 - ky)) * k + (k - 1 - kx)] =
                                wv[((o * c_in + c) * k + ky) * k + kx];
                        }
                    }
                }
            }
            let wt = Tensor::from_vec(flipped, (c_in, c_out, k, k), w.device())?;
            Some(grad.apply_op2_no_bwd(&wt, &Conv)?)
        } else {
            None
        };
        let gw = if w.track_op() {
            Some(grad.apply_op2_no_bwd(x, &ConvWeightGrad { k: w.dim(2)? })?)
        } else {
            None
        };
        Ok((gx, gw))
    }
}

/// The kernel's gradient of [`Conv`]: `gw[o, c, ky, kx] = Σ g[b, o, y, x] · x[b, c, y + ky −
/// p, x + kx − p]`; its first argument is the output gradient, its second the input.
struct ConvWeightGrad {
    k: usize,
}

impl CustomOp2 for ConvWeightGrad {
    fn name(&self) -> &'static str {
        "navone-conv-weight-grad"
    }

    fn cpu_fwd(
        &self,
        gs: &CpuStorage,
        gl: &Layout,
        xs: &CpuStorage,
        xl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (b, c_out, h, wd) = gl.shape().dims4()?;
        let (_, c_in, _, _) = xl.shape().dims4()?;
        let k = self.k;
        let d = ConvDims {
            b,
            c_in,
            c_out,
            h,
            w: wd,
            k,
        };
        let (g, x) = (
            f32_slice(gs, gl, self.name())?,
            f32_slice(xs, xl, self.name())?,
        );
        let p = k / 2;
        let mut out = vec![0f32; c_out * c_in * k * k];
        out.par_chunks_mut(k * k).enumerate().for_each(|(i, taps)| {
            let (o, c) = (i / c_in, i % c_in);
            for bi in 0..b {
                let g_plane = &g[(bi * c_out + o) * h * wd..(bi * c_out + o + 1) * h * wd];
                let x_plane = &x[(bi * c_in + c) * h * wd..(bi * c_in + c + 1) * h * wd];
                for y in 0..h {
                    let g_row = &g_plane[y * wd..(y + 1) * wd];
                    for ky in 0..k {
                        let Some(sy) = (y + ky).checked_sub(p).filter(|&s| s < h) else {
                            continue;
                        };
                        let x_row = &x_plane[sy * wd..(sy + 1) * wd];
                        for kx in 0..k {
                            let (x0, x1) = d.columns(kx);
                            let shift = x0 + kx - p;
                            let dot: f32 = g_row[x0..x1]
                                .iter()
                                .zip(&x_row[shift..shift + x1 - x0])
                                .map(|(a, b)| a * b)
                                .sum();
                            taps[ky * k + kx] += dot;
                        }
                    }
                }
            }
        });
        Ok((CpuStorage::F32(out), Shape::from((c_out, c_in, k, k))))
    }
}

/// Same-size K×K convolution (K odd, stride 1, zero padding K/2) of `x` `[B, C_in, H, W]`
/// with `w` `[C_out, C_in, K, K]`, differentiable in both; no bias.
pub fn conv_same(x: &Tensor, w: &Tensor) -> Result<Tensor> {
    if fast_path(x) && fast_path(w) {
        x.contiguous()?.apply_op2(&w.contiguous()?, Conv)
    } else {
        let k = w.dim(2)?;
        x.conv2d(w, k / 2, 1, 1, 1)
    }
}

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

impl Attention {
    /// The attention weights and the dropout mask (0 or 1/(1 − p)), if any.
    fn weights(&self, q: &Tensor, k: &Tensor) -> Result<(Tensor, Option<Tensor>)> {
        // The scale goes on q, a factor Nk/d smaller than the scores.
        let mut s = (q * self.scale)?.matmul(&k.t()?)?;
        if let Some(m) = &self.mask {
            s = s.broadcast_add(m)?;
        }
        let p = s.contiguous()?.apply_op1_no_bwd(&SoftmaxLastDim)?;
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
        let (p, _) = {
            let mut s = (q.matmul(&k.t()?)? * scale)?;
            if let Some(m) = mask {
                s = s.broadcast_add(m)?;
            }
            (candle_nn::ops::softmax(&s, D::Minus1)?, ())
        };
        let p = match dropout {
            Some((prob, _)) => candle_nn::ops::dropout(&p, prob)?,
            None => p,
        };
        p.matmul(v)
    }
}

/// `y + b` where `b` is broadcast either over the leading rows of `y` (its shape is `y`'s
/// trailing dimensions: a linear layer's bias, positional embeddings over the batch) or over
/// the planes of an NCHW `y` (a per-channel bias). candle computes the gradient of such a
/// broadcast by a reduction over leading dimensions that is an order of magnitude slower
/// than this row sum.
#[derive(Clone, Copy)]
enum Broadcast {
    /// `y` is `[rows, k]` with `k = b.len()`.
    Rows,
    /// `y` is `[B, C, H·W]` with `C = b.len()`.
    Channels { plane: usize },
}

/// What a broadcast op does with `b`.
#[derive(Clone, Copy, PartialEq)]
enum Combine {
    Add,
    Mul,
}

struct AddBroadcast(Broadcast, Combine);

impl AddBroadcast {
    /// The `i`-th contiguous block of `y` and the part of `b` it adds.
    fn block(&self, k: usize) -> usize {
        match self.0 {
            Broadcast::Rows => k,
            Broadcast::Channels { plane } => plane,
        }
    }
}

impl CustomOp2 for AddBroadcast {
    fn name(&self) -> &'static str {
        "navone-add-broadcast"
    }

    fn cpu_fwd(
        &self,
        ys: &CpuStorage,
        yl: &Layout,
        bs: &CpuStorage,
        bl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (y, b) = (
            f32_slice(ys, yl, self.name())?,
            f32_slice(bs, bl, self.name())?,
        );
        let block = self.block(b.len());
        let mut out = y.to_vec();
        let combine = self.1;
        let apply = move |o: &mut f32, b: f32| match combine {
            Combine::Add => *o += b,
            Combine::Mul => *o *= b,
        };
        let run = |(i, o): (usize, &mut [f32])| match self.0 {
            Broadcast::Rows => o.iter_mut().zip(b).for_each(|(o, &b)| apply(o, b)),
            Broadcast::Channels { .. } => {
                let v = b[i % b.len()];
                o.iter_mut().for_each(|o| apply(o, v));
            }
        };
        if out.len() < PARALLEL_MIN {
            out.chunks_mut(block).enumerate().for_each(run);
        } else {
            out.par_chunks_mut(block).enumerate().for_each(run);
        }
        Ok((CpuStorage::F32(out), yl.shape().clone()))
    }

    fn bwd(
        &self,
        y: &Tensor,
        b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        let sum = BroadcastSum(self.0, b.elem_count());
        let (gy, gb) = match self.1 {
            Combine::Add => (grad.clone(), grad.apply_op1_no_bwd(&sum)?),
            Combine::Mul => (
                grad.apply_op2_no_bwd(&b.detach(), &AddBroadcast(self.0, Combine::Mul))?,
                (&grad * y.detach())?.apply_op1_no_bwd(&sum)?,
            ),
        };
        Ok((Some(gy), Some(gb.reshape(b.shape())?)))
    }
}

/// The gradient of [`AddBroadcast`]'s `b`: the sum of the output gradient over what `b`
/// was broadcast over.
struct BroadcastSum(Broadcast, usize);

impl CustomOp1 for BroadcastSum {
    fn name(&self) -> &'static str {
        "navone-broadcast-sum"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let g = f32_slice(s, l, self.name())?;
        let k = self.1;
        let out = match self.0 {
            Broadcast::Rows => {
                let mut acc = vec![0f32; k];
                for row in g.chunks_exact(k) {
                    acc.iter_mut().zip(row).for_each(|(a, g)| *a += g);
                }
                acc
            }
            Broadcast::Channels { plane } => (0..k)
                .map(|c| {
                    channel_planes(g, c, k, plane)
                        .map(|p| lanes_fold(p, 0.0, |a, b| a + b))
                        .sum()
                })
                .collect(),
        };
        Ok((CpuStorage::F32(out), Shape::from(k)))
    }
}

fn rows_op(y: &Tensor, b: &Tensor, combine: Combine) -> Result<Tensor> {
    let k = b.elem_count();
    if fast_path(y) && fast_path(b) && y.dims().ends_with(b.dims()) {
        y.contiguous()?
            .apply_op2(&b.contiguous()?, AddBroadcast(Broadcast::Rows, combine))
    } else if combine == Combine::Add || k == 0 {
        y.broadcast_add(b)
    } else {
        y.broadcast_mul(b)
    }
}

/// `y + b` with `b` broadcast over `y`'s leading dimensions (`b`'s shape is `y`'s trailing
/// dimensions), differentiable in both.
pub fn add_rows(y: &Tensor, b: &Tensor) -> Result<Tensor> {
    rows_op(y, b, Combine::Add)
}

/// `y ⊙ b` with `b` broadcast over `y`'s leading dimensions, differentiable in both.
pub fn mul_rows(y: &Tensor, b: &Tensor) -> Result<Tensor> {
    rows_op(y, b, Combine::Mul)
}

/// `y + b` for `y` `[B, C, H, W]` and a per-channel `b` `[C]`, differentiable in both.
pub fn add_channels(y: &Tensor, b: &Tensor) -> Result<Tensor> {
    let (_, c, h, w) = y.dims4()?;
    if fast_path(y) && fast_path(b) {
        y.contiguous()?.apply_op2(
            &b.contiguous()?,
            AddBroadcast(Broadcast::Channels { plane: h * w }, Combine::Add),
        )
    } else {
        y.broadcast_add(&b.reshape((1, c, 1, 1))?)
    }
}

/// Layer normalisation over the last dimension `(x − μ)/√(σ² + ε)·w + b` from `(x, w, b)`.
struct LayerNormOp {
    eps: f32,
}

/// Mean and 1/σ of one row.
fn row_stats(x: &[f32], eps: f32) -> (f32, f32) {
    let n = x.len() as f32;
    let mean = lanes_fold(x, 0.0, |a, b| a + b) / n;
    let mut acc = [0f32; 8];
    let chunks = x.chunks_exact(8);
    let rest: f32 = chunks
        .remainder()
        .iter()
        .map(|v| (v - mean) * (v - mean))
        .sum();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += (v - mean) * (v - mean);
        }
    }
    let var = (acc.iter().sum::<f32>() + rest) / n;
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
        let d = xl.shape().dims().last().copied().unwrap_or(1).max(1);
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

/// Visits the `H·W` planes of channel `c` of a `[B, C, H, W]` buffer.
fn channel_planes(
    x: &[f32],
    c: usize,
    channels: usize,
    plane: usize,
) -> impl Iterator<Item = &[f32]> {
    x.chunks_exact(plane).skip(c).step_by(channels)
}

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
                    .map(|p| {
                        let mut acc = [0f32; 8];
                        let chunks = p.chunks_exact(8);
                        let rest: f32 = chunks.remainder().iter().map(|v| (v - mean).powi(2)).sum();
                        for ch in chunks {
                            for (a, &v) in acc.iter_mut().zip(ch) {
                                *a += (v - mean) * (v - mean);
                            }
                        }
                        (acc.iter().sum::<f32>() + rest) as f64
                    })
                    .sum();
                (mean, (sq / n) as f32)
            })
            .collect();
        let mut out: Vec<f32> = stats.iter().map(|s| s.0).collect();
        out.extend(stats.iter().map(|s| s.1));
        Ok((CpuStorage::F32(out), Shape::from((2, channels))))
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
                    let (mut a, mut b) = ([0f32; 8], [0f32; 8]);
                    let (xc, gc) = (xp.chunks_exact(8), gp.chunks_exact(8));
                    for (&xv, &gv) in xc.remainder().iter().zip(gc.remainder()) {
                        a[0] += gv * (xv - mean) * inv;
                        b[0] += gv;
                    }
                    for (xc, gc) in xc.zip(gc) {
                        for l in 0..8 {
                            a[l] += gc[l] * (xc[l] - mean) * inv;
                            b[l] += gc[l];
                        }
                    }
                    gx += a.iter().sum::<f32>() as f64;
                    gs += b.iter().sum::<f32>() as f64;
                }
                (gx as f32, gs as f32)
            })
            .collect();
        let mut out: Vec<f32> = sums.iter().map(|s| s.0).collect();
        out.extend(sums.iter().map(|s| s.1));
        Ok((CpuStorage::F32(out), Shape::from((2, channels))))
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

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Var;

    fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar()
            .unwrap()
    }

    fn randn(shape: &[usize]) -> Var {
        Var::randn(0f32, 1.5, shape, &Device::Cpu).unwrap()
    }

    #[test]
    fn exp_and_erf_match_the_library_functions() {
        for i in -4000..=4000 {
            let x = i as f32 * 0.01;
            let e = (x as f64).exp();
            // The f32 range reduction x·log₂e loses about |x| ulps of relative accuracy.
            let tolerance = 3e-7 * (x.abs() as f64).max(1.0);
            assert!(((exp_f32(x) as f64 - e) / e).abs() < tolerance, "exp({x})");
            let erf = erf_f32(x) as f64;
            let reference = candle_core::cpu::erf::erf_f64(x as f64);
            assert!((erf - reference).abs() < 3e-7, "erf({x})");
        }
    }

    #[test]
    fn gelu_and_softmax_match_candle_with_their_gradients() {
        let x = randn(&[3, 5, 70]);
        type Op = fn(&Tensor) -> Result<Tensor>;
        let ops: [(Op, Op); 2] = [
            (gelu_erf, |t| t.gelu_erf()),
            (softmax_last_dim, |t| candle_nn::ops::softmax(t, D::Minus1)),
        ];
        for (fast, reference) in ops {
            let w = Tensor::randn(0f32, 1.0, (3, 5, 70), &Device::Cpu).unwrap();
            let a = fast(x.as_tensor()).unwrap();
            let b = reference(x.as_tensor()).unwrap();
            assert!(max_diff(&a, &b) < 1e-6);
            let ga = (a * &w).unwrap().sum_all().unwrap().backward().unwrap();
            let gb = (b * &w).unwrap().sum_all().unwrap().backward().unwrap();
            let (ga, gb) = (ga.get(&x).unwrap(), gb.get(&x).unwrap());
            assert!(max_diff(ga, gb) < 1e-5);
        }
    }

    #[test]
    fn convolution_matches_candle_in_value_and_both_gradients() {
        for (c_in, c_out, k) in [(3, 2, 3), (1, 1, 3), (4, 5, 1), (2, 3, 5)] {
            let x = randn(&[2, c_in, 9, 11]);
            let w = randn(&[c_out, c_in, k, k]);
            let a = conv_same(x.as_tensor(), w.as_tensor()).unwrap();
            let b = x.as_tensor().conv2d(w.as_tensor(), k / 2, 1, 1, 1).unwrap();
            assert!(max_diff(&a, &b) < 1e-4);
            let m = Tensor::randn(0f32, 1.0, a.shape(), &Device::Cpu).unwrap();
            let ga = (a * &m).unwrap().sum_all().unwrap().backward().unwrap();
            let gb = (b * &m).unwrap().sum_all().unwrap().backward().unwrap();
            for v in [&x, &w] {
                assert!(max_diff(ga.get(v).unwrap(), gb.get(v).unwrap()) < 1e-3);
            }
        }
    }

    /// Value and the gradients of every input of `fast` against `reference`.
    fn check_grads(
        inputs: &[&Var],
        fast: &dyn Fn() -> Result<Tensor>,
        reference: &dyn Fn() -> Result<Tensor>,
        tolerance: f32,
    ) {
        let (a, b) = (fast().unwrap(), reference().unwrap());
        assert!(
            max_diff(&a, &b) < tolerance,
            "values differ by {}",
            max_diff(&a, &b)
        );
        let m = Tensor::randn(0f32, 1.0, a.shape(), &Device::Cpu).unwrap();
        let ga = (a * &m).unwrap().sum_all().unwrap().backward().unwrap();
        let gb = (b * &m).unwrap().sum_all().unwrap().backward().unwrap();
        for (i, v) in inputs.iter().enumerate() {
            let d = max_diff(ga.get(v).unwrap(), gb.get(v).unwrap());
            assert!(d < tolerance, "gradient of input {i} differs by {d}");
        }
    }

    #[test]
    fn broadcasts_layer_norm_batch_norm_and_attention_match_candle() {
        let y = randn(&[3, 4, 6]);
        let rows = randn(&[4, 6]);
        let channels = randn(&[4]);
        let y4 = randn(&[2, 4, 3, 5]);
        check_grads(
            &[&y, &rows],
            &|| add_rows(y.as_tensor(), rows.as_tensor()),
            &|| y.as_tensor().broadcast_add(rows.as_tensor()),
            1e-5,
        );
        check_grads(
            &[&y, &rows],
            &|| mul_rows(y.as_tensor(), rows.as_tensor()),
            &|| y.as_tensor().broadcast_mul(rows.as_tensor()),
            1e-5,
        );
        check_grads(
            &[&y4, &channels],
            &|| add_channels(y4.as_tensor(), channels.as_tensor()),
            &|| {
                y4.as_tensor()
                    .broadcast_add(&channels.as_tensor().reshape((1, 4, 1, 1))?)
            },
            1e-5,
        );
        let (w, b) = (randn(&[6]), randn(&[6]));
        check_grads(
            &[&y, &w, &b],
            &|| layer_norm(y.as_tensor(), w.as_tensor(), b.as_tensor(), 1e-6),
            &|| candle_nn::ops::layer_norm_slow(y.as_tensor(), w.as_tensor(), b.as_tensor(), 1e-6),
            1e-4,
        );
        let (bw, bb) = (randn(&[4]), randn(&[4]));
        check_grads(
            &[&y4, &bw, &bb],
            &|| Ok(batch_norm_train(y4.as_tensor(), bw.as_tensor(), bb.as_tensor(), 1e-5)?.0),
            &|| {
                // candle-nn's training-mode batch norm.
                let bn = candle_nn::BatchNorm::new(
                    4,
                    Tensor::zeros(4, DType::F32, &Device::Cpu)?,
                    Tensor::ones(4, DType::F32, &Device::Cpu)?,
                    bw.as_tensor().clone(),
                    bb.as_tensor().clone(),
                    1e-5,
                )?;
                bn.forward_train(y4.as_tensor())
            },
            1e-4,
        );
        let (q, k, v) = (
            randn(&[2, 3, 5, 4]),
            randn(&[2, 3, 7, 4]),
            randn(&[2, 3, 7, 4]),
        );
        let mask = Tensor::from_vec(
            (0..14)
                .map(|i| if i % 7 == 6 { -1e9f32 } else { 0.0 })
                .collect(),
            (2, 1, 1, 7),
            &Device::Cpu,
        )
        .unwrap();
        check_grads(
            &[&q, &k, &v],
            &|| {
                attention(
                    q.as_tensor(),
                    k.as_tensor(),
                    v.as_tensor(),
                    0.5,
                    Some(&mask),
                    None,
                )
            },
            &|| {
                let s = (q.as_tensor().matmul(&k.as_tensor().t()?)? * 0.5)?.broadcast_add(&mask)?;
                candle_nn::ops::softmax(&s, D::Minus1)?.matmul(v.as_tensor())
            },
            1e-4,
        );
        // With dropout, the backward pass drops what the forward pass dropped: the gradient
        // matches finite differences of the same seeded forward.
        let drop = Some((0.3f32, 7u64));
        let out = attention(q.as_tensor(), k.as_tensor(), v.as_tensor(), 0.5, None, drop).unwrap();
        let g = out.sum_all().unwrap().backward().unwrap();
        let gv: Vec<f32> = g.get(&v).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        let base = v
            .as_tensor()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let eps = 1e-2f32;
        let mut bumped = base.clone();
        bumped[5] += eps;
        let vb = Tensor::from_vec(bumped, v.shape(), &Device::Cpu).unwrap();
        let f = |v: &Tensor| -> f32 {
            attention(q.as_tensor(), k.as_tensor(), v, 0.5, None, drop)
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar()
                .unwrap()
        };
        let numeric = (f(&vb) - f(v.as_tensor())) / eps;
        assert!((numeric - gv[5]).abs() < 1e-2, "{numeric} vs {}", gv[5]);
    }
}
