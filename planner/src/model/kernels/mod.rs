//! CPU kernels, with their backward passes, for the ops where candle's generic CPU path is
//! slow or records no gradient: the exact (erf) GELU and softmax (`activation`), attention
//! as one graph node (`attention`), the small K×K convolutions of the decoder head and the
//! loss filters (`conv`; candle's conv2d goes through an im2col buffer K² times the input and
//! its backward through a naive transposed convolution), biases broadcast over rows or
//! channels (`broadcast`), layer and batch normalisation (`norm`), and the linear layers of
//! a model that only infers (`packed`, with the CPU's peak rate for them in `peak`). Each is a `CustomOp` on
//! contiguous f32 CPU tensors; on other devices or dtypes the same function is computed
//! with candle's own ops. This module holds what they share: slice access, a vectorisable
//! `exp` and `erf`, and row-wise loops.

mod activation;
mod attention;
mod broadcast;
mod conv;
mod depth_mix;
mod norm;
mod packed;
mod peak;
#[cfg(test)]
mod tests;
mod upsample;

pub use activation::{gelu_erf, softmax_last_dim};
pub use attention::{attention, frozen_attention};
pub use broadcast::{add_channels, add_rows, mul_rows};
pub use conv::conv_same;
pub use depth_mix::frozen_depth_mix;
pub use norm::{batch_norm_train, layer_norm};
pub use packed::{bf16_supported, with_packing, PackedLinear, Packing};
pub use peak::peak_gflops;
pub use upsample::{scatter_affine_relu, GridLayout};

use candle_core::{bail, CpuStorage, DType, Device, Layout, Result, Tensor};
use rayon::prelude::*;

/// Runs `f` on a worker thread of rayon's global pool (in place when already on one).
/// candle's CPU ops, gemm and these kernels split their loops with rayon; called from a
/// thread outside the pool, each of a forward pass's hundreds of small ops is handed to a
/// worker while the caller sleeps, and the wake-ups cost more than the arithmetic of a small
/// network (the tiny forward pass on one thread: 60 ms from the main thread, 35 ms on a
/// worker). Inside the pool the ops' parallel loops run on the caller.
pub fn on_workers<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    rayon::scope(|_| f())
}

/// A pointer to an output that rayon's threads write in disjoint parts.
#[derive(Clone, Copy)]
struct SharedOut(*mut f32);
// SAFETY: each user hands every thread its own part of the buffer.
unsafe impl Send for SharedOut {}
unsafe impl Sync for SharedOut {}

/// `c = a·b` (`accumulate`: `c += a·b`) on the calling thread, for `a` `[m, k]` and `b`
/// `[k, n]` with (row, column) strides and `c` `[m, n]` with unit column stride and row
/// stride `c_rs`.
///
/// # Safety
/// Every element these shapes and strides address lies in the buffer behind its pointer.
unsafe fn gemm_one_thread(
    (m, n, k): (usize, usize, usize),
    (c, c_rs, accumulate): (*mut f32, isize, bool),
    (a, a_rs, a_cs): (*const f32, isize, isize),
    (b, b_rs, b_cs): (*const f32, isize, isize),
) {
    gemm::gemm(
        m,
        n,
        k,
        c,
        1,
        c_rs,
        accumulate,
        a,
        a_cs,
        a_rs,
        b,
        b_cs,
        b_rs,
        if accumulate { 1.0 } else { 0.0 },
        1.0,
        false,
        false,
        false,
        gemm::Parallelism::None,
    )
}

/// Work below this many elements stays on the calling thread.
const PARALLEL_MIN: usize = 1 << 15;

/// The whole f32 buffer of a storage.
fn f32_storage<'a>(s: &'a CpuStorage, op: &str) -> Result<&'a [f32]> {
    match s {
        CpuStorage::F32(v) => Ok(v),
        _ => bail!(
            "{op}: expected f32, got {:?}",
            candle_core::backend::BackendStorage::dtype(s)
        ),
    }
}

/// The values of a contiguous f32 tensor.
fn f32_slice<'a>(s: &'a CpuStorage, l: &Layout, op: &str) -> Result<&'a [f32]> {
    let v = f32_storage(s, op)?;
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => bail!("{op}: expected a contiguous tensor"),
    }
}

pub(crate) fn fast_path(x: &Tensor) -> bool {
    matches!(x.device(), Device::Cpu) && x.dtype() == DType::F32
}

/// Whether nothing here needs a gradient (no variable, nothing computed from one) and all is
/// on the CPU fast path: the case of a model rebuilt for inference, which the fused
/// inference kernels (no backward pass) serve.
pub(crate) fn untracked(ts: &[&Tensor]) -> bool {
    ts.iter().all(|t| !t.track_op() && fast_path(t))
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
    let shifted = t + MAGIC;
    let n = shifted - MAGIC;
    let f = t - n;
    let p = 1.0
        + f * (std::f32::consts::LN_2
            + f * (0.240_226_5
                + f * (0.055_504_11
                    + f * (0.009_618_129 + f * (0.001_333_355 + f * 0.000_154_035)))));
    // n sits in the low mantissa bits of `shifted`: integer ops only (a float-to-int `as`
    // saturates, which keeps the loop scalar).
    let n_int = shifted.to_bits().wrapping_sub(MAGIC.to_bits());
    p * f32::from_bits(n_int.wrapping_add(127) << 23)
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

/// `f` applied element by element to `a` and `b` (of one length), in parallel for large inputs.
fn map2_f32(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32 + Sync) -> Vec<f32> {
    let mut out = vec![0f32; a.len()];
    let run = |((o, a), b): ((&mut [f32], &[f32]), &[f32])| {
        for ((o, &a), &b) in o.iter_mut().zip(a).zip(b) {
            *o = f(a, b);
        }
    };
    if a.len() < PARALLEL_MIN {
        run(((&mut out, a), b));
    } else {
        out.par_chunks_mut(PARALLEL_MIN)
            .zip(a.par_chunks(PARALLEL_MIN))
            .zip(b.par_chunks(PARALLEL_MIN))
            .for_each(run);
    }
    out
}

/// `f` applied element by element, in parallel for large inputs.
fn map_f32(x: &[f32], f: impl Fn(f32) -> f32 + Sync) -> Vec<f32> {
    map2_f32(x, x, |x, _| f(x))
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

/// `Σ f(a_i, b_i)` over two slices of one length, in 8 interleaved lanes (see
/// [`lanes_fold`]).
#[inline(always)]
fn lanes_sum2(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32) -> f32 {
    let mut acc = [0f32; 8];
    let (ac, bc) = (a.chunks_exact(8), b.chunks_exact(8));
    let rest: f32 = ac
        .remainder()
        .iter()
        .zip(bc.remainder())
        .map(|(&a, &b)| f(a, b))
        .sum();
    for (a, b) in ac.zip(bc) {
        for ((s, &a), &b) in acc.iter_mut().zip(a).zip(b) {
            *s += f(a, b);
        }
    }
    acc.iter().sum::<f32>() + rest
}

/// `Σ f(v_i)` in 8 interleaved lanes.
#[inline(always)]
fn lanes_sum(v: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    lanes_sum2(v, v, |v, _| f(v))
}

/// The length of a layout's last dimension (1 for a scalar).
fn last_dim(l: &Layout) -> usize {
    l.shape().dims().last().copied().unwrap_or(1).max(1)
}

/// Two per-channel results laid out as the rows of a `[2, C]` tensor.
fn two_rows(pairs: &[(f32, f32)]) -> Vec<f32> {
    pairs
        .iter()
        .map(|p| p.0)
        .chain(pairs.iter().map(|p| p.1))
        .collect()
}

/// Visits the `H·W` planes of channel `c` of a `[B, C, H, W]` buffer.
fn channel_planes(
    x: &[f32],
    c: usize,
    channels: usize,
    plane: usize,
) -> impl Iterator<Item = &[f32]> {
    x.chunks_exact(plane).skip(c).step_by(channels)
}
