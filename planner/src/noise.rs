//! The combined map noise of the paper's Appendix F, at level p: a fraction p of semantic
//! cells get a random class, a fraction p of occupancy cells flip, and RGB gets zero-mean
//! Gaussian noise of σ = p (RGB in [0, 1]). Used as training augmentation and at evaluation.

use navone_runtime::NUM_CATEGORIES;
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// Corrupts map layers in place: `sem` ids, `occ` 1 free / 0 obstacle, `rgb` in [0, 1].
pub fn corrupt(p: f64, sem: &mut [u32], occ: &mut [f32], rgb: &mut [f32], rng: &mut impl Rng) {
    if p <= 0.0 {
        return;
    }
    for s in sem.iter_mut() {
        if rng.random_bool(p.min(1.0)) {
            *s = rng.random_range(0..NUM_CATEGORIES as u32);
        }
    }
    for o in occ.iter_mut() {
        if rng.random_bool(p.min(1.0)) {
            *o = 1.0 - *o;
        }
    }
    let normal = Normal::new(0.0f32, p as f32).expect("σ > 0");
    for v in rgb.iter_mut() {
        *v = (*v + normal.sample(rng)).clamp(0.0, 1.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn noise_level_sets_the_corrupted_fraction() {
        let n = 20_000;
        let (mut sem, mut occ, mut rgb) = (vec![2u32; n], vec![1f32; n], vec![0.5f32; n]);
        corrupt(
            0.2,
            &mut sem,
            &mut occ,
            &mut rgb,
            &mut ChaCha8Rng::seed_from_u64(1),
        );
        let flipped = occ.iter().filter(|&&o| o == 0.0).count() as f64 / n as f64;
        assert!((flipped - 0.2).abs() < 0.02, "{flipped}");
        // Random labels hit the old class 1/41 of the time.
        let changed = sem.iter().filter(|&&s| s != 2).count() as f64 / n as f64;
        assert!((changed - 0.2 * 40.0 / 41.0).abs() < 0.02, "{changed}");
        let sd = (rgb.iter().map(|v| (v - 0.5).powi(2)).sum::<f32>() / n as f32).sqrt();
        assert!((sd - 0.2).abs() < 0.02, "{sd}");
        let (mut s2, mut o2, mut r2) = (vec![2u32; 10], vec![1f32; 10], vec![0.5f32; 10]);
        corrupt(
            0.0,
            &mut s2,
            &mut o2,
            &mut r2,
            &mut ChaCha8Rng::seed_from_u64(1),
        );
        assert!(
            s2.iter().all(|&s| s == 2)
                && o2.iter().all(|&o| o == 1.0)
                && r2.iter().all(|&v| v == 0.5)
        );
    }
}
