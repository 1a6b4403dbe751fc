//! The inference decoder stage after its matmul: the 2×2 stride-2 transposed convolution's
//! outputs scattered into the doubled grid with the bias, BatchNorm's running statistics and
//! ReLU applied in the same pass (training keeps them as separate differentiable ops).

use super::f32_slice;
use candle_core::{bail, CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

struct ScatterAffineRelu {
    h: usize,
    w: usize,
    /// Per output channel: `y ↦ max(0, scale·y + shift)`.
    scale: Vec<f32>,
    shift: Vec<f32>,
}

impl CustomOp1 for ScatterAffineRelu {
    fn name(&self) -> &'static str {
        "navone-upsample-scatter"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let y = f32_slice(s, l, self.name())?;
        let (b, c4, hw) = l.shape().dims3()?;
        let (h, w, c) = (self.h, self.w, self.scale.len());
        if c4 != 4 * c || hw != h * w {
            bail!(
                "{}: {:?} for {c} channels on {h}×{w}",
                self.name(),
                l.shape()
            )
        }
        let plane = 4 * h * w;
        let mut out = vec![0f32; b * c * plane];
        // One output plane per task: channel ch of batch element bi reads rows 4ch..4ch+4
        // of y (the kernel's 2×2 taps, dy-major) and writes the doubled grid.
        out.par_chunks_mut(plane).enumerate().for_each(|(job, o)| {
            let (bi, ch) = (job / c, job % c);
            let (scale, shift) = (self.scale[ch], self.shift[ch]);
            for dy in 0..2 {
                for dx in 0..2 {
                    let tap = &y[(bi * c4 + 4 * ch + 2 * dy + dx) * hw..][..hw];
                    for r in 0..h {
                        let row = &mut o[(2 * r + dy) * 2 * w..][..2 * w];
                        for (x, &v) in tap[r * w..(r + 1) * w].iter().enumerate() {
                            row[2 * x + dx] = (scale * v + shift).max(0.0);
                        }
                    }
                }
            }
        });
        Ok((CpuStorage::F32(out), Shape::from((b, c, 2 * h, 2 * w))))
    }
}

/// `[B, 4C, h·w]` (a transposed 2×2 stride-2 convolution's taps, channel-major, dy then dx)
/// → `[B, C, 2h, 2w]`, each value mapped by `max(0, scale_c·y + shift_c)`. No backward pass.
pub fn scatter_affine_relu(
    y: &Tensor,
    (h, w): (usize, usize),
    scale: Vec<f32>,
    shift: Vec<f32>,
) -> Result<Tensor> {
    if scale.len() != shift.len() {
        bail!("{} scales but {} shifts", scale.len(), shift.len())
    }
    y.contiguous()?
        .apply_op1_no_bwd(&ScatterAffineRelu { h, w, scale, shift })
}
