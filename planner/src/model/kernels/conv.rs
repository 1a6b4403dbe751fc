//! Same-size K×K convolutions with small channel counts, and their two gradients.

use super::{f32_slice, fast_path, lanes_sum2};
use candle_core::{bail, CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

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

    /// For tap row `ky`: the input row `y + ky − K/2` that output row `y` reads, if inside.
    fn source_row(&self, y: usize, ky: usize) -> Option<usize> {
        (y + ky).checked_sub(self.k / 2).filter(|&s| s < self.h)
    }

    /// For tap column `kx`: the output columns `x0..x1` whose input column `x + kx − K/2` is
    /// inside, and the input column of `x0`.
    fn columns(&self, kx: usize) -> (usize, usize, usize) {
        let p = self.k / 2;
        let (x0, x1) = (
            p.saturating_sub(kx),
            (self.w + p).saturating_sub(kx).min(self.w),
        );
        (x0, x1, x0 + kx - p)
    }
}

/// One output plane: `out[y, x] = Σ_{c, ky, kx} w[c, ky, kx] · x[c, y + ky − p, x + kx − p]`.
fn conv_plane(d: &ConvDims, x: &[f32], w: &[f32], out: &mut [f32]) {
    let (h, wd, k) = (d.h, d.w, d.k);
    for y in 0..h {
        let o_row = &mut out[y * wd..(y + 1) * wd];
        for c in 0..d.c_in {
            for ky in 0..k {
                let Some(sy) = d.source_row(y, ky) else {
                    continue;
                };
                let i_row = &x[(c * h + sy) * wd..(c * h + sy + 1) * wd];
                for kx in 0..k {
                    let wv = w[(c * k + ky) * k + kx];
                    let (x0, x1, shift) = d.columns(kx);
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
        let mut out = vec![0f32; c_out * c_in * k * k];
        out.par_chunks_mut(k * k).enumerate().for_each(|(i, taps)| {
            let (o, c) = (i / c_in, i % c_in);
            for bi in 0..b {
                let g_plane = &g[(bi * c_out + o) * h * wd..(bi * c_out + o + 1) * h * wd];
                let x_plane = &x[(bi * c_in + c) * h * wd..(bi * c_in + c + 1) * h * wd];
                for y in 0..h {
                    let g_row = &g_plane[y * wd..(y + 1) * wd];
                    for ky in 0..k {
                        let Some(sy) = d.source_row(y, ky) else {
                            continue;
                        };
                        let x_row = &x_plane[sy * wd..(sy + 1) * wd];
                        for kx in 0..k {
                            let (x0, x1, shift) = d.columns(kx);
                            taps[ky * k + kx] += lanes_sum2(
                                &g_row[x0..x1],
                                &x_row[shift..shift + x1 - x0],
                                |a, b| a * b,
                            );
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
