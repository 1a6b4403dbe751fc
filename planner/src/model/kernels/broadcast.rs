//! Biases broadcast over rows or NCHW channels, with a fast gradient of the bias.

use super::{channel_planes, f32_slice, fast_path, lanes_fold, PARALLEL_MIN};
use candle_core::{CpuStorage, CustomOp1, CustomOp2, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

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
#[derive(Clone, Copy)]
enum Combine {
    Add,
    Mul,
}

/// `y` combined with `b` broadcast as described.
struct BroadcastOp(Broadcast, Combine);

impl BroadcastOp {
    /// The length of the contiguous blocks of `y` that each see all of `b` (rows) or one of
    /// its values (channel planes), for a `b` of `k` values.
    fn block(&self, k: usize) -> usize {
        match self.0 {
            Broadcast::Rows => k,
            Broadcast::Channels { plane } => plane,
        }
    }
}

impl CustomOp2 for BroadcastOp {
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
                grad.apply_op2_no_bwd(&b.detach(), &BroadcastOp(self.0, Combine::Mul))?,
                (&grad * y.detach())?.apply_op1_no_bwd(&sum)?,
            ),
        };
        Ok((Some(gy), Some(gb.reshape(b.shape())?)))
    }
}

/// The gradient of [`BroadcastOp`]'s `b`: the sum of the output gradient over what `b`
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
    if fast_path(y) && fast_path(b) && y.dims().ends_with(b.dims()) {
        return y
            .contiguous()?
            .apply_op2(&b.contiguous()?, BroadcastOp(Broadcast::Rows, combine));
    }
    match combine {
        Combine::Add => y.broadcast_add(b),
        Combine::Mul => y.broadcast_mul(b),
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
            BroadcastOp(Broadcast::Channels { plane: h * w }, Combine::Add),
        )
    } else {
        y.broadcast_add(&b.reshape((1, c, 1, 1))?)
    }
}
