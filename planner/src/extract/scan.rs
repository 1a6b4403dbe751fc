//! One pass over a probability map that checks every value is in [0, 1] and finds the
//! maximum and its first position, at memory bandwidth.

use super::ExtractError;

pub(super) fn bad_probability(what: &'static str, p: &[f32], width: usize) -> ExtractError {
    let i = p.iter().position(|v| !(0.0..=1.0).contains(v)).unwrap_or(0);
    ExtractError::BadProbability {
        what,
        row: i / width,
        col: i % width,
        value: p[i],
    }
}

/// One pass over a probability map: whether every value is in [0, 1], the maximum and the
/// index of its first occurrence.
///
/// It compares bit patterns: a non-negative float orders like its bits as an integer, and
/// NaN, negative values and values above 1 all have bits above those of 1.0. So one lane-wise
/// integer maximum per value (SIMD, sixteen lanes over blocks of 1024) gives both the check
/// and the maximum, and the pass runs at memory bandwidth; only the block that holds the
/// maximum is read again, for its position. A map that fails the check is looked at again
/// with float comparisons, which accept -0.0.
pub(crate) fn scan(p: &[f32]) -> (bool, f32, usize) {
    const ONE: u32 = 0x3f80_0000;
    const LANES: usize = 16;
    const BLOCK: usize = 1024;
    let (mut best, mut best_start) = (0u32, 0usize);
    let blocks = p.chunks_exact(BLOCK);
    let tail = blocks.remainder();
    for (j, block) in blocks.enumerate() {
        let mut max = [0u32; LANES];
        for lane in block.chunks_exact(LANES) {
            for k in 0..LANES {
                max[k] = max[k].max(lane[k].to_bits());
            }
        }
        let m = max.into_iter().fold(0, u32::max);
        if m > best || j == 0 {
            (best, best_start) = (m, j * BLOCK);
        }
    }
    let base = p.len() - tail.len();
    let tail_max = tail.iter().map(|v| v.to_bits()).fold(0, u32::max);
    if tail_max > best || base == 0 {
        (best, best_start) = (tail_max, base);
    }
    if best > ONE || p.is_empty() {
        return scan_floats(p);
    }
    let at = best_start
        + p[best_start..]
            .iter()
            .position(|v| v.to_bits() == best)
            .unwrap_or(0);
    (true, f32::from_bits(best), at)
}

/// [`scan`] with float comparisons, for the maps the bit check refuses.
pub(super) fn scan_floats(p: &[f32]) -> (bool, f32, usize) {
    let ok = p.iter().all(|v| (0.0..=1.0).contains(v));
    let (mut best, mut at) = (f32::NEG_INFINITY, 0);
    for (i, &v) in p.iter().enumerate() {
        if v > best {
            (best, at) = (v, i);
        }
    }
    (ok, best, at)
}
