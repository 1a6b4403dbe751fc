//! The inference linear layer `y = x·Wᵀ + b` as one gemm call: the bias is written into the
//! output first and the product accumulated onto it, the weight is read in whatever layout it
//! is stored (column-major for a model rebuilt for inference), and the output's columns are
//! split between threads here rather than inside gemm. candle's matmul adds the bias in a
//! second pass over the output and lets gemm split each product across threads, which for
//! the paper model's `[256, 3072] · [3072, 768]` took twice as long on two threads as on one.

use super::{activation, f32_slice, f32_storage, gemm_one_thread, SharedOut};
use candle_core::{bail, CpuStorage, CustomOp2, CustomOp3, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

const OP: &str = "navone-frozen-linear";

/// Multiply-adds per thread below which a product stays on the calling thread.
const MACS_PER_THREAD: usize = 1 << 20;

/// With `gelu`, the exact GELU is applied to the output (the feed-forward block's first
/// layer), block by block while each is still in cache.
struct FrozenLinear {
    gelu: bool,
}

/// The raw slice of a 2-D f32 tensor (any strides) from its first element.
fn strided<'a>(s: &'a CpuStorage, l: &Layout, op: &str) -> Result<(&'a [f32], [isize; 2])> {
    let v = f32_storage(s, op)?;
    let &[r, c] = l.stride() else {
        bail!("{op}: expected a 2-D weight, got {:?}", l.shape())
    };
    Ok((&v[l.start_offset()..], [r as isize, c as isize]))
}

/// `out[rows, n] += x[rows, k] · w[n, k]ᵀ`, `w` with strides `ws` (row, column). With
/// enough work the output's columns (the weight's rows) are split between the pool's
/// threads: each packs only its share of the weight, where splitting the rows would have
/// every thread pack all of it.
fn gemm_split(
    out: &mut [f32],
    x: &[f32],
    (w, ws): (&[f32], [isize; 2]),
    (k, n): (usize, usize),
    gelu: bool,
) {
    let rows = x.len() / k.max(1);
    if rows == 0 || n == 0 || k == 0 {
        return;
    }
    let threads = rayon::current_num_threads()
        .min(rows * n * k / MACS_PER_THREAD)
        .min(n / 16)
        .max(1);
    // Column blocks of a multiple of 16 (one AVX-512 register of f32).
    let block = n.div_ceil(threads).div_ceil(16) * 16;
    let dst = SharedOut(out.as_mut_ptr());
    (0..n.div_ceil(block)).into_par_iter().for_each(|j| {
        let (c0, c1) = (j * block, ((j + 1) * block).min(n));
        // SAFETY: `out` holds rows×n values and `x` rows×k; this block writes columns
        // c0..c1 only. `w` holds the weight from its first element and its strides address
        // only its own elements (candle's layout of an n×k tensor); rows c0..c1 of it start
        // at c0·ws[0]. Wᵀ's row i (an input feature) is column i of W. The GELU pass reads
        // and writes the same block.
        unsafe {
            gemm_one_thread(
                (rows, c1 - c0, k),
                ({ dst }.0.add(c0), n as isize, true),
                (x.as_ptr(), k as isize, 1),
                (w.as_ptr().offset(c0 as isize * ws[0]), ws[1], ws[0]),
            );
            if gelu {
                for r in 0..rows {
                    let row = std::slice::from_raw_parts_mut({ dst }.0.add(r * n + c0), c1 - c0);
                    row.iter_mut().for_each(|v| *v = activation::gelu(*v));
                }
            }
        }
    });
}

fn forward(
    x: (&CpuStorage, &Layout),
    w: (&CpuStorage, &Layout),
    bias: Option<(&CpuStorage, &Layout)>,
    gelu: bool,
) -> Result<(CpuStorage, Shape)> {
    let xv = f32_slice(x.0, x.1, OP)?;
    let (rows, k) = x.1.shape().dims2()?;
    let (n, wk) = w.1.shape().dims2()?;
    if wk != k {
        bail!("{OP}: input has {k} features, the weight {wk}")
    }
    let (wv, ws) = strided(w.0, w.1, OP)?;
    // The output starts as the bias in every row (written once, not zeroed first).
    let mut out = match bias {
        Some((bs, bl)) => {
            let b = f32_slice(bs, bl, OP)?;
            if b.len() != n {
                bail!("{OP}: {n} outputs but {} biases", b.len())
            }
            let mut out = Vec::with_capacity(rows * n);
            for _ in 0..rows {
                out.extend_from_slice(b);
            }
            out
        }
        None => vec![0f32; rows * n],
    };
    gemm_split(&mut out, xv, (wv, ws), (k, n), gelu);
    Ok((CpuStorage::F32(out), Shape::from((rows, n))))
}

impl CustomOp2 for FrozenLinear {
    fn name(&self) -> &'static str {
        OP
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        ws: &CpuStorage,
        wl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        forward((xs, xl), (ws, wl), None, self.gelu)
    }
}

impl CustomOp3 for FrozenLinear {
    fn name(&self) -> &'static str {
        OP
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
        forward((xs, xl), (ws, wl), Some((bs, bl)), self.gelu)
    }
}

/// `x·Wᵀ + b` for `x` `[rows, in]` and `w` `[out, in]`, followed by the exact GELU when
/// `gelu`; without a backward pass: for weights that do not train and inputs that need no
/// gradient (the caller checks).
pub fn frozen_linear(x: &Tensor, w: &Tensor, b: Option<&Tensor>, gelu: bool) -> Result<Tensor> {
    let x = x.contiguous()?;
    let op = FrozenLinear { gelu };
    match b {
        Some(b) => x.apply_op3_no_bwd(w, &b.contiguous()?, &op),
        None => x.apply_op2_no_bwd(w, &op),
    }
}
