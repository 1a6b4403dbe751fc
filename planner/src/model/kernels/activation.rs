//! The exact GELU `x·Φ(x)` and softmax over the last dimension, with fused backward passes.

use super::{
    erf_f32, exp_f32, f32_slice, fast_path, lanes_fold, lanes_sum2, last_dim, map2_f32, map_f32,
    rows,
};
use candle_core::{CpuStorage, CustomOp1, CustomOp2, Layout, Result, Shape, Tensor, D};

/// 1 / √(2π).
const FRAC_1_SQRT_2PI: f32 = 0.398_942_3;

/// Φ(x), the standard normal distribution function.
#[inline(always)]
fn normal_cdf(x: f32) -> f32 {
    0.5 * (1.0 + erf_f32(x * std::f32::consts::FRAC_1_SQRT_2))
}

/// The exact GELU of one value.
#[inline(always)]
pub(super) fn gelu(x: f32) -> f32 {
    x * normal_cdf(x)
}

struct GeluErf;

impl CustomOp1 for GeluErf {
    fn name(&self) -> &'static str {
        "navone-gelu-erf"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = f32_slice(s, l, self.name())?;
        let y = map_f32(x, gelu);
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
        let out = map2_f32(x, g, |x, g| {
            g * (normal_cdf(x) + x * FRAC_1_SQRT_2PI * exp_f32(-0.5 * x * x))
        });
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

/// Softmax of one row, in place.
pub(super) fn softmax_in_place(row: &mut [f32]) {
    let m = lanes_fold(row, f32::NEG_INFINITY, f32::max);
    row.iter_mut().for_each(|v| *v = exp_f32(*v - m));
    let inv = 1.0 / lanes_fold(row, 0.0, |a, b| a + b);
    row.iter_mut().for_each(|v| *v *= inv);
}

pub(super) struct SoftmaxLastDim;

impl CustomOp1 for SoftmaxLastDim {
    fn name(&self) -> &'static str {
        "navone-softmax-last-dim"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = f32_slice(s, l, self.name())?;
        let n = last_dim(l);
        let mut out = vec![0f32; x.len()];
        rows(&mut out, x, n, |(o, i)| {
            o.copy_from_slice(i);
            softmax_in_place(o);
        });
        Ok((CpuStorage::F32(out), l.shape().clone()))
    }

    fn bwd(&self, _arg: &Tensor, res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(
            res.apply_op2_no_bwd(&grad.contiguous()?, &SoftmaxGrad)?,
        ))
    }
}

/// `∂x = y ⊙ (g − Σ g ⊙ y)` per last-dimension row, from `(y, g)`.
pub(super) struct SoftmaxGrad;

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
        // The output starts as g and is rewritten row by row.
        let mut out = g.to_vec();
        rows(&mut out, y, last_dim(yl), |(o, y)| {
            let dot = lanes_sum2(o, y, |g, y| g * y);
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
