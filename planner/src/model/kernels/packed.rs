//! Linear layers of a model that only infers, on weights packed once at load: `y = x·Wᵀ + b`
//! (optionally followed by the exact GELU) with `W` stored as panels of [`NR`] output
//! columns, each panel its `in × NR` values in the order the product reads them. gemm packs
//! its right-hand side on every call, which for the few rows of an instruction's tokens
//! costs as much as the product (the text encoder reached 40–60 GFLOP/s in gemm's kernels);
//! here a tile of up to [`MR`] rows by `NR` columns keeps its sums in registers, starts from
//! the bias, streams one panel and writes its outputs once, GELU applied on the way out.
//! Panels are split between rayon's threads; rows go in chunks of [`MC`] that stay in cache
//! while the thread's panels pass. The tile runs on 512-bit vectors where the CPU has
//! AVX-512 (a row's 16 sums in one register, 12 rows a tile), on 256-bit ones with AVX2 and
//! FMA (6 rows), chosen at run time; elsewhere the same loops run on plain floats. On a
//! 2-core Zen 5 the AVX2 tile left the paper network 1.6× slower than gemm's AVX-512 kernels
//! had been (787–821 against 482–510 ms).

use super::{activation, f32_slice, SharedOut};
use candle_core::{bail, CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

/// Output columns per panel: two AVX2 registers of f32, or one AVX-512 register.
pub const NR: usize = 16;
/// Rows per tile at most, AVX-512's: 12 accumulators of its 32 registers, enough independent
/// sums to keep both FMA units busy through their latency. AVX2 and the scalar loops take 6
/// (12 accumulators of AVX2's 16 registers).
pub const MR: usize = 12;
/// Rows per chunk: a chunk's inputs stay in L2 while the panels stream past.
pub const MC: usize = 96;

/// Multiply-adds per thread below which a product stays on the calling thread.
const MACS_PER_THREAD: usize = 1 << 20;

const OP: &str = "navone-packed-linear";

/// A linear layer's weight and bias, packed for [`PackedLinear::forward`].
pub struct PackedLinear {
    k: usize,
    n: usize,
    /// `n.div_ceil(NR)` panels of `k × NR` values; columns past `n` are zero.
    panels: Vec<f32>,
    /// `n` biases, zero-padded to whole panels.
    bias: Vec<f32>,
}

impl PackedLinear {
    /// Packs a `[out, in]` weight (any layout) and its `[out]` bias.
    pub fn new(weight: &Tensor, bias: Option<&Tensor>) -> Result<Self> {
        let (n, k) = weight.dims2()?;
        let w = weight.flatten_all()?.to_vec1::<f32>()?;
        let padded = n.div_ceil(NR) * NR;
        let mut b = match bias {
            Some(b) => b.flatten_all()?.to_vec1::<f32>()?,
            None => vec![0.0; n],
        };
        if b.len() != n {
            bail!("{OP}: {n} outputs but {} biases", b.len())
        }
        b.resize(padded, 0.0);
        let mut panels = vec![0f32; padded * k];
        for (o, row) in w.chunks_exact(k.max(1)).enumerate().take(n) {
            let (p, j) = (o / NR, o % NR);
            let panel = &mut panels[p * k * NR..(p + 1) * k * NR];
            for (kk, &v) in row.iter().enumerate() {
                panel[kk * NR + j] = v;
            }
        }
        Ok(Self {
            k,
            n,
            panels,
            bias: b,
        })
    }

    /// Output features.
    pub fn out_dim(&self) -> usize {
        self.n
    }

    /// `GELU?(x·Wᵀ + b)` for a contiguous f32 CPU `x` `[rows, in]`; no backward pass.
    pub fn forward(&self, x: &Tensor, gelu: bool) -> Result<Tensor> {
        x.contiguous()?.apply_op1_no_bwd(&Apply { w: self, gelu })
    }

    /// `out[rows, n] = GELU?(x[rows, k]·Wᵀ + b)`, panels split between the pool's threads.
    fn product(&self, x: &[f32], out: &mut [f32], gelu: bool, kernel: Kernel) {
        let rows = out.len() / self.n.max(1);
        let panels = self.n.div_ceil(NR);
        if rows == 0 || self.n == 0 {
            return;
        }
        let threads = rayon::current_num_threads()
            .min(rows * self.n * self.k / MACS_PER_THREAD)
            .clamp(1, panels);
        let per = panels.div_ceil(threads);
        let dst = SharedOut(out.as_mut_ptr());
        (0..panels.div_ceil(per)).into_par_iter().for_each(|t| {
            let (p0, p1) = (t * per, ((t + 1) * per).min(panels));
            for r0 in (0..rows).step_by(MC) {
                let chunk = MC.min(rows - r0);
                for p in p0..p1 {
                    // SAFETY: `out` holds rows×n values; this thread writes only columns of
                    // its panels p0..p1, of rows r0..r0+chunk.
                    unsafe { self.panel(x, ({ dst }.0, r0, chunk), p, gelu, kernel) };
                }
            }
        });
    }

    /// One panel's columns for `chunk` rows from `r0`, in tiles of at most the kernel's
    /// height of near-equal size (20 rows in tiles of 6: four of 5, not three of 6 and one
    /// of 2).
    ///
    /// # Safety
    /// `out` holds the product's rows×n values, rows r0..r0+chunk exist.
    unsafe fn panel(
        &self,
        x: &[f32],
        (out, r0, chunk): (*mut f32, usize, usize),
        p: usize,
        gelu: bool,
        kernel: Kernel,
    ) {
        let tiles = chunk.div_ceil(kernel.rows());
        let (base, extra) = (chunk / tiles, chunk % tiles);
        let cols = NR.min(self.n - p * NR);
        let len = self.k * NR;
        let panel = &self.panels[p * len..(p + 1) * len];
        // The first tile streams the next panel into cache while it works: the weights of a
        // text encoder (42 MB) outgrow the cache, and a tile of 5 rows reads its panel faster
        // than one core fetches from memory.
        let next = self.panels.get((p + 1) * len..(p + 2) * len);
        let bias = &self.bias[p * NR..(p + 1) * NR];
        let mut r = r0;
        for t in 0..tiles {
            let m = base + usize::from(t < extra);
            let tile = Tile {
                k: self.k,
                a: &x[r * self.k..(r + m) * self.k],
                panel,
                bias,
                out: out.add(r * self.n + p * NR),
                ldo: self.n,
                cols,
                gelu,
                prefetch: if t == 0 { next } else { None },
            };
            tile.run(m, kernel);
            r += m;
        }
    }
}

struct Apply<'a> {
    w: &'a PackedLinear,
    gelu: bool,
}

impl CustomOp1 for Apply<'_> {
    fn name(&self) -> &'static str {
        OP
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = f32_slice(s, l, OP)?;
        let (rows, k) = l.shape().dims2()?;
        if k != self.w.k {
            bail!("{OP}: input has {k} features, the weight {}", self.w.k)
        }
        let mut out = vec![0f32; rows * self.w.n];
        self.w.product(x, &mut out, self.gelu, Kernel::detect());
        Ok((CpuStorage::F32(out), Shape::from((rows, self.w.n))))
    }
}

/// Which tile a CPU runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kernel {
    Scalar,
    Avx2,
    Avx512,
}

impl Kernel {
    /// The widest this CPU has.
    fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx512f") {
                return Kernel::Avx512;
            }
            if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                return Kernel::Avx2;
            }
        }
        Kernel::Scalar
    }

    /// Rows a tile of this kernel holds at most.
    fn rows(self) -> usize {
        match self {
            Kernel::Avx512 => MR,
            Kernel::Scalar | Kernel::Avx2 => 6,
        }
    }
}

/// One tile: `m` rows of `a` (`m × k`, row-major) times a panel, onto its bias, written to
/// `cols` columns of `out` (row stride `ldo`).
struct Tile<'a> {
    k: usize,
    a: &'a [f32],
    panel: &'a [f32],
    bias: &'a [f32],
    out: *mut f32,
    ldo: usize,
    cols: usize,
    gelu: bool,
    /// A panel to bring into cache, one line per step of `k`.
    prefetch: Option<&'a [f32]>,
}

impl Tile<'_> {
    /// # Safety
    /// `out` addresses `m` rows of `cols` values at stride `ldo`, owned by this caller.
    unsafe fn run(&self, m: usize, kernel: Kernel) {
        macro_rules! rows {
            ($($m:literal)*) => {
                match m {
                    $($m => match kernel {
                        #[cfg(target_arch = "x86_64")]
                        Kernel::Avx512 => self.avx512::<$m>(),
                        #[cfg(target_arch = "x86_64")]
                        Kernel::Avx2 => self.avx2::<$m>(),
                        _ => self.scalar::<$m>(),
                    },)*
                    _ => unreachable!("a tile has 1 to {MR} rows"),
                }
            };
        }
        rows!(1 2 3 4 5 6 7 8 9 10 11 12)
    }

    /// Writes a row's sums (GELU applied when asked) to its `cols` outputs.
    ///
    /// # Safety
    /// As [`Tile::run`].
    unsafe fn store(&self, r: usize, sums: &mut [f32; NR]) {
        if self.gelu {
            sums.iter_mut().for_each(|v| *v = activation::gelu(*v));
        }
        std::ptr::copy_nonoverlapping(sums.as_ptr(), self.out.add(r * self.ldo), self.cols);
    }

    /// # Safety
    /// As [`Tile::run`].
    unsafe fn scalar<const M: usize>(&self) {
        let mut acc = [[0f32; NR]; M];
        for row in &mut acc {
            row.copy_from_slice(self.bias);
        }
        for (kk, b) in self.panel.chunks_exact(NR).enumerate() {
            for (r, row) in acc.iter_mut().enumerate() {
                let a = self.a[r * self.k + kk];
                for (s, &w) in row.iter_mut().zip(b) {
                    *s += a * w;
                }
            }
        }
        for (r, row) in acc.iter_mut().enumerate() {
            self.store(r, row);
        }
    }

    /// # Safety
    /// As [`Tile::run`], on a CPU with AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn avx2<const M: usize>(&self) {
        use std::arch::x86_64::*;
        let (bias, panel, a) = (self.bias.as_ptr(), self.panel.as_ptr(), self.a.as_ptr());
        let b = [_mm256_loadu_ps(bias), _mm256_loadu_ps(bias.add(8))];
        let mut acc = [b; M];
        for kk in 0..self.k {
            let w0 = _mm256_loadu_ps(panel.add(kk * NR));
            let w1 = _mm256_loadu_ps(panel.add(kk * NR + 8));
            if let Some(next) = self.prefetch {
                _mm_prefetch::<_MM_HINT_T0>(next.as_ptr().add(kk * NR).cast());
            }
            for (r, sums) in acc.iter_mut().enumerate() {
                let x = _mm256_broadcast_ss(&*a.add(r * self.k + kk));
                sums[0] = _mm256_fmadd_ps(x, w0, sums[0]);
                sums[1] = _mm256_fmadd_ps(x, w1, sums[1]);
            }
        }
        let mut row = [0f32; NR];
        for (r, sums) in acc.iter().enumerate() {
            _mm256_storeu_ps(row.as_mut_ptr(), sums[0]);
            _mm256_storeu_ps(row.as_mut_ptr().add(8), sums[1]);
            self.store(r, &mut row);
        }
    }

    /// # Safety
    /// As [`Tile::run`], on a CPU with AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn avx512<const M: usize>(&self) {
        use std::arch::x86_64::*;
        let (panel, a) = (self.panel.as_ptr(), self.a.as_ptr());
        let mut acc = [_mm512_loadu_ps(self.bias.as_ptr()); M];
        for kk in 0..self.k {
            let w = _mm512_loadu_ps(panel.add(kk * NR));
            if let Some(next) = self.prefetch {
                _mm_prefetch::<_MM_HINT_T0>(next.as_ptr().add(kk * NR).cast());
            }
            for (r, sums) in acc.iter_mut().enumerate() {
                let x = _mm512_set1_ps(*a.add(r * self.k + kk));
                *sums = _mm512_fmadd_ps(x, w, *sums);
            }
        }
        let mut row = [0f32; NR];
        for (r, sums) in acc.iter().enumerate() {
            _mm512_storeu_ps(row.as_mut_ptr(), *sums);
            self.store(r, &mut row);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    /// `x·Wᵀ + b` in f64, row by row.
    fn reference(x: &[f32], w: &[f32], b: &[f32], (rows, k, n): (usize, usize, usize)) -> Vec<f32> {
        let mut y = vec![0f32; rows * n];
        for r in 0..rows {
            for o in 0..n {
                let dot: f64 = (0..k)
                    .map(|i| f64::from(x[r * k + i]) * f64::from(w[o * k + i]))
                    .sum();
                y[r * n + o] = (dot + f64::from(b[o])) as f32;
            }
        }
        y
    }

    /// Every kernel this CPU runs, down to the scalar one.
    fn kernels() -> Vec<Kernel> {
        let all = [Kernel::Avx512, Kernel::Avx2, Kernel::Scalar];
        let best = all.iter().position(|&k| k == Kernel::detect()).unwrap();
        // A CPU with AVX-512 but no AVX2 and FMA does not exist.
        all[best..].to_vec()
    }

    fn values(len: usize, seed: u32) -> Vec<f32> {
        (0..len as u32)
            .map(|i| ((i.wrapping_mul(2_654_435_761) ^ seed) % 1000) as f32 / 500.0 - 1.0)
            .collect()
    }

    #[test]
    fn every_tile_height_and_a_ragged_last_panel_give_the_product() {
        let dev = Device::Cpu;
        // Rows cover tiles of 1–12 and more than one chunk; 37 outputs leave a panel of 5.
        let sizes = [
            (1, 7, 37),
            (5, 16, 16),
            (11, 5, 16),
            (20, 33, 37),
            (MC + 13, 9, 40),
        ];
        for (rows, k, n) in sizes {
            let (x, w, b) = (values(rows * k, 1), values(n * k, 2), values(n, 3));
            let want = reference(&x, &w, &b, (rows, k, n));
            let wt = Tensor::from_vec(w, (n, k), &dev).unwrap();
            let bt = Tensor::from_vec(b, n, &dev).unwrap();
            let packed = PackedLinear::new(&wt, Some(&bt)).unwrap();
            let mut vector: Option<Vec<f32>> = None;
            for kernel in kernels() {
                let mut got = vec![f32::NAN; rows * n];
                packed.product(&x, &mut got, false, kernel);
                // The vector tiles run the same fused multiply-adds in the same order.
                if kernel != Kernel::Scalar {
                    let first = vector.get_or_insert_with(|| got.clone());
                    assert_eq!(
                        *first, got,
                        "{rows}×{k}×{n}: {kernel:?} against a wider tile"
                    );
                }
                let diff = got
                    .iter()
                    .zip(&want)
                    .map(|(g, w)| (g - w).abs())
                    .fold(0f32, f32::max);
                assert!(diff < 1e-4, "{rows}×{k}×{n}, {kernel:?}: {diff}");
            }
        }
    }

    #[test]
    fn a_column_major_weight_packs_as_its_values_and_gelu_follows_the_bias() {
        let dev = Device::Cpu;
        let (rows, k, n) = (3, 8, 20);
        let w = Tensor::from_vec(values(n * k, 4), (n, k), &dev).unwrap();
        let x = Tensor::from_vec(values(rows * k, 5), (rows, k), &dev).unwrap();
        let b = Tensor::from_vec(values(n, 6), n, &dev).unwrap();
        let column_major = w.t().unwrap().contiguous().unwrap().t().unwrap();
        let plain = PackedLinear::new(&w, Some(&b)).unwrap();
        let from_cm = PackedLinear::new(&column_major, Some(&b)).unwrap();
        assert_eq!(plain.panels, from_cm.panels);
        let linear = x
            .matmul(&w.t().unwrap())
            .unwrap()
            .broadcast_add(&b)
            .unwrap();
        let gelu = linear.gelu_erf().unwrap();
        let got = plain.forward(&x, true).unwrap();
        let diff = (got - gelu).unwrap().abs().unwrap().max_all().unwrap();
        assert!(diff.to_scalar::<f32>().unwrap() < 1e-5);
        let e = plain
            .forward(&x.narrow(1, 0, 7).unwrap(), false)
            .unwrap_err();
        assert!(e.to_string().contains("7 features"), "{e}");
    }
}
