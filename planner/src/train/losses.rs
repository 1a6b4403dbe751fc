//! The training objective (paper §4.5, Appendix B):
//! `L = L_path + α·L_goal + λ·(β1·L_grad + β2·L_start + β3·L_erosion)` with α = 5, λ = 0.1,
//! (β1, β2, β3) = (0.2, 0.5, 0.3). BCE is the stable `relu(x) − x·t + log(1 + e^−|x|)`;
//! `L_grad` is the mean Sobel gradient magnitude of P_path; `L_start` the MSE inside radius
//! r_s = 8 cells of the start against `max(0, 1 − d/r_s)`; `L_erosion` the mean of
//! `ReLU(P − Erode₃(P) − 0.3)` with a 3×3 averaging kernel. Filters are convolutions with
//! constant kernels (`kernels::conv_same`; candle's pooling has no backward here).

use crate::model::kernels::conv_same;
use candle_core::{Result, Tensor};

pub const ALPHA: f64 = 5.0;
pub const LAMBDA: f64 = 0.1;
pub const BETA: [f64; 3] = [0.2, 0.5, 0.3];
pub const START_RADIUS: f64 = 8.0;
pub const EROSION_TOLERANCE: f64 = 0.3;

/// Mean binary cross-entropy of logits `x` against targets `t` in [0, 1].
pub fn bce_with_logits(x: &Tensor, t: &Tensor) -> Result<Tensor> {
    let stable = ((x.relu()? - (x * t)?)? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?)?;
    stable.mean_all()
}

/// Mean Sobel gradient magnitude of `p` `[B, 1, H, W]` (zero padding).
pub fn gradient_loss(p: &Tensor) -> Result<Tensor> {
    let sobel = Tensor::from_vec(
        vec![
            -1f32, 0., 1., -2., 0., 2., -1., 0., 1., // x
            -1., -2., -1., 0., 0., 0., 1., 2., 1., // y
        ],
        (2, 1, 3, 3),
        p.device(),
    )?;
    let g = conv_same(p, &sobel)?;
    (g.sqr()?.sum_keepdim(1)? + 1e-8)?.sqrt()?.mean_all()
}

/// MSE of `p` `[B, 1, H, W]` against `target` inside `mask` (both `[B, 1, H, W]`), averaged
/// over the masked cells.
pub fn start_loss(p: &Tensor, target: &Tensor, mask: &Tensor) -> Result<Tensor> {
    let se = (p - target)?.sqr()?.mul(mask)?.sum_all()?;
    se / mask.sum_all()?.to_scalar::<f32>()?.max(1.0) as f64
}

/// Mean of `ReLU(P − Erode₃(P) − τ)`, `Erode₃` the 3×3 average (zero padding).
pub fn erosion_loss(p: &Tensor) -> Result<Tensor> {
    let avg = conv_same(
        p,
        &Tensor::from_vec(vec![1f32 / 9.0; 9], (1, 1, 3, 3), p.device())?,
    )?;
    ((p - avg)? - EROSION_TOLERANCE)?.relu()?.mean_all()
}

/// The start target and mask of one sample on an `h`×`w` grid: `max(0, 1 − d/r_s)` inside
/// radius r_s of the start cell centre `(row, col)`.
pub fn start_target(h: usize, w: usize, row: f64, col: f64) -> (Vec<f32>, Vec<f32>) {
    let mut target = vec![0f32; h * w];
    let mut mask = vec![0f32; h * w];
    for r in 0..h {
        for c in 0..w {
            let d = (r as f64 + 0.5 - row).hypot(c as f64 + 0.5 - col);
            if d <= START_RADIUS {
                target[r * w + c] = (1.0 - d / START_RADIUS).max(0.0) as f32;
                mask[r * w + c] = 1.0;
            }
        }
    }
    (target, mask)
}

/// Every term of one batch's loss.
pub struct LossTerms {
    pub path: Tensor,
    pub goal: Tensor,
    pub grad: Tensor,
    pub start: Tensor,
    pub erosion: Tensor,
    pub total: Tensor,
}

/// The objective on logits `[B, 2, H, W]`; targets, start target and mask `[B, 1, H, W]`.
pub fn objective(
    logits: &Tensor,
    path_t: &Tensor,
    goal_t: &Tensor,
    start_t: &Tensor,
    start_mask: &Tensor,
) -> Result<LossTerms> {
    let path_logits = logits.narrow(1, 0, 1)?;
    let goal_logits = logits.narrow(1, 1, 1)?;
    let path = bce_with_logits(&path_logits, path_t)?;
    let goal = bce_with_logits(&goal_logits, goal_t)?;
    let p = candle_nn::ops::sigmoid(&path_logits)?;
    let grad = gradient_loss(&p)?;
    let start = start_loss(&p, start_t, start_mask)?;
    let erosion = erosion_loss(&p)?;
    let continuity = ((grad.affine(BETA[0], 0.0)? + start.affine(BETA[1], 0.0)?)?
        + erosion.affine(BETA[2], 0.0)?)?;
    let total = ((&path + goal.affine(ALPHA, 0.0)?)? + continuity.affine(LAMBDA, 0.0)?)?;
    Ok(LossTerms {
        path,
        goal,
        grad,
        start,
        erosion,
        total,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn t(v: &[f32], shape: (usize, usize, usize, usize)) -> Tensor {
        Tensor::from_vec(v.to_vec(), shape, &Device::Cpu).unwrap()
    }

    fn s(x: Tensor) -> f32 {
        x.to_scalar().unwrap()
    }

    #[test]
    fn bce_matches_hand_values_and_survives_large_logits() {
        // x = 0, t = 1: log 2. x = 2, t = 0: 2 + log(1 + e^-2). x = -3, t = 1: 3 + log(1 + e^-3).
        let x = t(&[0.0, 2.0, -3.0, 1000.0], (1, 1, 1, 4));
        let y = t(&[1.0, 0.0, 1.0, 1.0], (1, 1, 1, 4));
        let want = ((2f32).ln()
            + 2.0
            + (1.0 + (-2f32).exp()).ln()
            + 3.0
            + (1.0 + (-3f32).exp()).ln()
            + 0.0)
            / 4.0;
        let got = s(bce_with_logits(&x, &y).unwrap());
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }

    /// Mean of `sqrt(gx² + gy²)` with zero padding, by plain loops.
    fn sobel_magnitude_mean(v: &[f32], h: usize, w: usize) -> f64 {
        let at = |r: i64, c: i64| -> f64 {
            if r < 0 || c < 0 || r >= h as i64 || c >= w as i64 {
                0.0
            } else {
                v[r as usize * w + c as usize] as f64
            }
        };
        let mut sum = 0.0;
        for r in 0..h as i64 {
            for c in 0..w as i64 {
                let gx = (at(r - 1, c + 1) + 2.0 * at(r, c + 1) + at(r + 1, c + 1))
                    - (at(r - 1, c - 1) + 2.0 * at(r, c - 1) + at(r + 1, c - 1));
                let gy = (at(r + 1, c - 1) + 2.0 * at(r + 1, c) + at(r + 1, c + 1))
                    - (at(r - 1, c - 1) + 2.0 * at(r - 1, c) + at(r - 1, c + 1));
                sum += (gx * gx + gy * gy + 1e-8).sqrt();
            }
        }
        sum / (h * w) as f64
    }

    #[test]
    fn sobel_gradient_of_a_ramp() {
        // p = column / 4 on a 3×5 map: interior cells have gx = 8·(1/4) = 2, gy = 0.
        let v: Vec<f32> = (0..15).map(|i| (i % 5) as f32 / 4.0).collect();
        let p = t(&v, (1, 1, 3, 5));
        let sobel_x = Tensor::from_vec(
            vec![-1f32, 0., 1., -2., 0., 2., -1., 0., 1.],
            (1, 1, 3, 3),
            &Device::Cpu,
        )
        .unwrap();
        let gx = conv_same(&p, &sobel_x).unwrap();
        let mid: Vec<f32> = gx.flatten_all().unwrap().to_vec1().unwrap();
        assert!((mid[7] - 2.0).abs() < 1e-6);
        // The whole mean includes the zero-padded border: against a direct sum of both
        // Sobel terms over the padded map (2.27; the x term alone would give 1.67).
        let got = s(gradient_loss(&p).unwrap());
        let want = sobel_magnitude_mean(&v, 3, 5);
        assert!((got as f64 - want).abs() < 1e-5, "{got} vs {want}");
        assert!((want - 2.27).abs() < 0.01, "{want}");
        assert!(s(gradient_loss(&t(&[0.0; 25], (1, 1, 5, 5))).unwrap()) < 1e-3);
    }

    #[test]
    fn start_and_erosion_terms() {
        // Start at the centre of cell (0, 0) of a 1×3 map: d = 0, 1, 2 → target 1, 7/8, 6/8.
        let (target, mask) = start_target(1, 3, 0.5, 0.5);
        assert_eq!(mask, vec![1.0; 3]);
        assert!((target[1] - 0.875).abs() < 1e-6 && (target[2] - 0.75).abs() < 1e-6);
        let p = t(&[1.0, 0.5, 0.0], (1, 1, 1, 3));
        let got = s(start_loss(&p, &t(&target, (1, 1, 1, 3)), &t(&mask, (1, 1, 1, 3))).unwrap());
        let want = (0.0 + 0.375f32.powi(2) + 0.75f32.powi(2)) / 3.0;
        assert!((got - want).abs() < 1e-6);
        // A single bright cell in a 3×3 zero map: P − avg = 1 − 1/9 at the centre, minus 0.3.
        let mut v = [0f32; 9];
        v[4] = 1.0;
        let got = s(erosion_loss(&t(&v, (1, 1, 3, 3))).unwrap());
        assert!((got - (1.0 - 1.0 / 9.0 - 0.3) / 9.0).abs() < 1e-6);
        // A uniform map far from the border has no erosion penalty.
        assert!(s(erosion_loss(&t(&[0.5; 9], (1, 1, 3, 3))).unwrap()) < 1e-6);
    }
}
