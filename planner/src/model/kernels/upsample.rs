//! The inference decoder stage after its matmul: the 2×2 stride-2 transposed convolution's
//! outputs scattered into the doubled grid with the bias, BatchNorm's running statistics and
//! ReLU applied in the same pass (training keeps them as separate differentiable ops). The
//! stage's input and its taps are pixel-major (`[B, h·w, 4C]`, one row of taps per input
//! cell, as the packed linear layer writes them); the doubled grid comes out pixel-major for
//! the next stage or channel-major for the convolution that ends the decoder.

use super::{f32_slice, SharedOut};
use candle_core::{bail, CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

/// The layout of the doubled grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GridLayout {
    /// `[B, 2h·2w, C]`: a row of channels per cell.
    PixelMajor,
    /// `[B, C, 2h, 2w]`: a plane per channel.
    ChannelMajor,
}

struct ScatterAffineRelu {
    h: usize,
    w: usize,
    /// Per output channel: `y ↦ max(0, scale·y + shift)`.
    scale: Vec<f32>,
    shift: Vec<f32>,
    layout: GridLayout,
}

impl ScatterAffineRelu {
    /// Channel `ch`'s value at tap `(dy, dx)` of input cell `cell`'s row `taps`.
    #[inline(always)]
    fn value(&self, taps: &[f32], ch: usize, dy: usize, dx: usize) -> f32 {
        (self.scale[ch] * taps[4 * ch + 2 * dy + dx] + self.shift[ch]).max(0.0)
    }

    /// One input row per task: input row `r` of batch element `bi`, read once, writes rows
    /// `2r` and `2r + 1` of every channel's plane (a task per plane would read all the taps
    /// once per channel).
    fn channel_major(&self, y: &[f32], out: &mut [f32]) {
        let (h, w, c) = (self.h, self.w, self.scale.len());
        let dst = SharedOut(out.as_mut_ptr());
        (0..out.len() / (4 * w * c))
            .into_par_iter()
            .for_each(|job| {
                let (bi, r) = (job / h, job % h);
                for x in 0..w {
                    let taps = &y[(bi * h * w + r * w + x) * 4 * c..][..4 * c];
                    for ch in 0..c {
                        let plane = (bi * c + ch) * 4 * h * w;
                        for dy in 0..2 {
                            let at = plane + (2 * r + dy) * 2 * w + 2 * x;
                            for dx in 0..2 {
                                // SAFETY: `at + dx` lies in plane (bi, ch), row 2r + dy, which
                                // only this task (bi, r) writes; `out` holds b·c·4hw values.
                                unsafe { *{ dst }.0.add(at + dx) = self.value(taps, ch, dy, dx) };
                            }
                        }
                    }
                }
            });
    }

    /// One output row per task: row `2r + dy` of batch element `bi`, every channel of each
    /// cell side by side.
    fn pixel_major(&self, y: &[f32], out: &mut [f32]) {
        let (h, w, c) = (self.h, self.w, self.scale.len());
        out.par_chunks_mut(2 * w * c)
            .enumerate()
            .for_each(|(job, o)| {
                let (bi, row) = (job / (2 * h), job % (2 * h));
                let (r, dy) = (row / 2, row % 2);
                for x in 0..w {
                    let taps = &y[(bi * h * w + r * w + x) * 4 * c..][..4 * c];
                    for dx in 0..2 {
                        let cell = &mut o[(2 * x + dx) * c..][..c];
                        for (ch, v) in cell.iter_mut().enumerate() {
                            *v = self.value(taps, ch, dy, dx);
                        }
                    }
                }
            });
    }
}

impl CustomOp1 for ScatterAffineRelu {
    fn name(&self) -> &'static str {
        "navone-upsample-scatter"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let y = f32_slice(s, l, self.name())?;
        let (b, hw, c4) = l.shape().dims3()?;
        let (h, w, c) = (self.h, self.w, self.scale.len());
        if c4 != 4 * c || hw != h * w {
            bail!(
                "{}: {:?} for {c} channels on {h}×{w}",
                self.name(),
                l.shape()
            )
        }
        let mut out = vec![0f32; b * c * 4 * h * w];
        let shape = match self.layout {
            GridLayout::ChannelMajor => {
                self.channel_major(y, &mut out);
                Shape::from((b, c, 2 * h, 2 * w))
            }
            GridLayout::PixelMajor => {
                self.pixel_major(y, &mut out);
                Shape::from((b, 4 * h * w, c))
            }
        };
        Ok((CpuStorage::F32(out), shape))
    }
}

/// `[B, h·w, 4C]` (a transposed 2×2 stride-2 convolution's taps for each input cell,
/// row-major cells, taps channel-major then dy then dx) → the doubled grid in `layout`, each
/// value mapped by `max(0, scale_c·y + shift_c)`. No backward pass.
pub fn scatter_affine_relu(
    y: &Tensor,
    (h, w): (usize, usize),
    (scale, shift): (Vec<f32>, Vec<f32>),
    layout: GridLayout,
) -> Result<Tensor> {
    if scale.len() != shift.len() {
        bail!("{} scales but {} shifts", scale.len(), shift.len())
    }
    let op = ScatterAffineRelu {
        h,
        w,
        scale,
        shift,
        layout,
    };
    y.contiguous()?.apply_op1_no_bwd(&op)
}
