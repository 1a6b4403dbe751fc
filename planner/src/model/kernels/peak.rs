//! The CPU's peak multiply-add rate for each packing's instruction (AVX-512 FMA for f32,
//! AVX512-BF16's `vdpbf16ps` for bf16): twelve independent sums in registers, no memory
//! traffic, on every thread of rayon's pool at once. A forward's FLOPs over this rate are its
//! floor, which `bench model` reports beside the time.

use super::packed::Packing;
use rayon::prelude::*;
use std::time::Instant;

/// Steps of twelve multiply-adds per thread: about 50 ms at 3 GHz.
const STEPS: usize = 10_000_000;

/// GFLOP/s of `packing`'s instruction on all the pool's threads, or `None` where the CPU
/// lacks it (bf16 without AVX512-BF16, f32 without AVX-512F).
pub fn peak_gflops(packing: Packing) -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    {
        let (has, flop_per_op) = match packing {
            Packing::F32 => (is_x86_feature_detected!("avx512f"), 32.0),
            Packing::Bf16 => (super::bf16_supported(), 64.0),
        };
        if !has {
            return None;
        }
        let threads = rayon::current_num_threads();
        let t = Instant::now();
        let sums: f32 = (0..threads)
            .into_par_iter()
            // SAFETY: the instruction was detected above.
            .map(|_| unsafe {
                match packing {
                    Packing::F32 => fma(STEPS),
                    Packing::Bf16 => dpbf16(STEPS),
                }
            })
            .sum();
        std::hint::black_box(sums);
        let ops = (threads * STEPS * 12) as f64;
        Some(ops * flop_per_op / t.elapsed().as_secs_f64() / 1e9)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = packing;
        None
    }
}

/// # Safety
/// The CPU has AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn fma(steps: usize) -> f32 {
    use std::arch::x86_64::*;
    let a = std::hint::black_box(_mm512_set1_ps(0.5));
    let mut acc = [_mm512_set1_ps(0.0); 12];
    for _ in 0..steps {
        for s in &mut acc {
            *s = _mm512_fmadd_ps(*s, a, a);
        }
    }
    acc.iter().map(|&s| _mm512_reduce_add_ps(s)).sum()
}

/// # Safety
/// The CPU has AVX512-BF16.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
unsafe fn dpbf16(steps: usize) -> f32 {
    use std::arch::x86_64::*;
    let a: __m512bh = std::mem::transmute(std::hint::black_box(_mm512_set1_epi32(0x3F00_3F00)));
    let mut acc = [_mm512_set1_ps(0.0); 12];
    for _ in 0..steps {
        for s in &mut acc {
            *s = _mm512_dpbf16_ps(*s, a, a);
        }
    }
    acc.iter().map(|&s| _mm512_reduce_add_ps(s)).sum()
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    /// A rate where the instruction is there (faster than one multiply-add a nanosecond),
    /// none where it is not.
    #[test]
    fn the_peak_is_measured_where_the_instruction_is() {
        for packing in [Packing::F32, Packing::Bf16] {
            let has = match packing {
                Packing::F32 => std::arch::is_x86_feature_detected!("avx512f"),
                Packing::Bf16 => super::super::bf16_supported(),
            };
            let rate = peak_gflops(packing);
            assert_eq!(rate.is_some(), has, "{packing:?}");
            assert!(rate.is_none_or(|r| r > 2.0), "{packing:?}: {rate:?}");
        }
    }
}
