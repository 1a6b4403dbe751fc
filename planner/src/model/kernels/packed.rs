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
//!
//! Weights can instead be packed as bf16 ([`Packing::Bf16`]): a panel step is then a pair of
//! inputs, each column's two bf16 in one 32-bit lane, which AVX512-BF16's `vdpbf16ps`
//! multiplies and adds into f32 sums (32 multiply-adds an instruction, twice AVX-512's FMA).
//! The input is rounded to bf16 pairs once a product; sums, bias, GELU and output stay f32.

use super::{activation, f32_slice, SharedOut};
use candle_core::{bail, CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;
use std::cell::Cell;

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

/// How a layer's weights are stored and multiplied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Packing {
    #[default]
    F32,
    /// bf16 weights and inputs, f32 sums: only on a CPU with AVX512-BF16 ([`bf16_supported`]).
    Bf16,
}

thread_local! {
    static PACKING: Cell<Packing> = const { Cell::new(Packing::F32) };
}

/// Runs `f` with the layers it makes packed as `packing`: a model's loader sets it around
/// the model's constructors, which make their linear layers deep down and know nothing of
/// precision. Outside such a scope layers pack f32.
pub fn with_packing<R>(packing: Packing, f: impl FnOnce() -> R) -> R {
    struct Restore(Packing);
    impl Drop for Restore {
        fn drop(&mut self) {
            PACKING.set(self.0);
        }
    }
    let _restore = Restore(PACKING.replace(packing));
    f()
}

/// Whether this CPU multiplies bf16 (AVX512-BF16's `vdpbf16ps`).
pub fn bf16_supported() -> bool {
    Kernel::detect_bf16() == Kernel::Avx512Bf16
}

/// A layer's weights as the tiles read them.
enum Weights {
    /// `n.div_ceil(NR)` panels of `k × NR` values.
    F32(Vec<f32>),
    /// `n.div_ceil(NR)` panels of `k.div_ceil(2) × NR` pairs: inputs `2i` (low half) and
    /// `2i + 1` of a column in one `u32`, the last pair of an odd `k` ending in zero.
    Bf16(Vec<u32>),
}

/// A linear layer's weight and bias, packed for [`PackedLinear::forward`].
pub struct PackedLinear {
    k: usize,
    n: usize,
    /// Columns past `n` are zero.
    weights: Weights,
    /// `n` biases, zero-padded to whole panels.
    bias: Vec<f32>,
}

impl PackedLinear {
    /// Packs a `[out, in]` weight (any layout) and its `[out]` bias, as the enclosing
    /// [`with_packing`] says (f32 outside one).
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
        let rows = w.chunks_exact(k.max(1)).take(n);
        let weights = match PACKING.get() {
            Packing::F32 => Weights::F32(panels(rows, k, padded, |row, i| row[i])),
            Packing::Bf16 => Weights::Bf16(panels(rows, k.div_ceil(2), padded, |row, i| {
                bf16_pair(row, 2 * i)
            })),
        };
        Ok(Self {
            k,
            n,
            weights,
            bias: b,
        })
    }

    /// Output features.
    pub fn out_dim(&self) -> usize {
        self.n
    }

    /// How the weights are stored.
    pub fn packing(&self) -> Packing {
        match self.weights {
            Weights::F32(_) => Packing::F32,
            Weights::Bf16(_) => Packing::Bf16,
        }
    }

    /// `GELU?(x·Wᵀ + b)` for a contiguous f32 CPU `x` `[rows, in]`; no backward pass.
    pub fn forward(&self, x: &Tensor, gelu: bool) -> Result<Tensor> {
        x.contiguous()?.apply_op1_no_bwd(&Apply { w: self, gelu })
    }

    /// `out[rows, n] = GELU?(x[rows, k]·Wᵀ + b)` on the widest tile this CPU runs.
    fn product(&self, x: &[f32], out: &mut [f32], gelu: bool) {
        let kernel = match self.weights {
            Weights::F32(_) => Kernel::detect(),
            Weights::Bf16(_) => Kernel::detect_bf16(),
        };
        self.product_on(x, out, gelu, kernel)
    }

    /// [`product`](Self::product) on `kernel`'s tile (one for the weights' packing).
    fn product_on(&self, x: &[f32], out: &mut [f32], gelu: bool, kernel: Kernel) {
        match &self.weights {
            Weights::F32(panels) => self.run(x, panels, self.k, out, (gelu, kernel)),
            Weights::Bf16(panels) => {
                let pairs = bf16_rows(x, self.k, kernel);
                self.run(&pairs, panels, self.k.div_ceil(2), out, (gelu, kernel))
            }
        }
    }

    /// The product of `steps`-long rows `x` and `panels`, panels split between the pool's
    /// threads.
    fn run<T: Step>(
        &self,
        x: &[T],
        panels: &[T],
        steps: usize,
        out: &mut [f32],
        how: (bool, Kernel),
    ) {
        let rows = out.len() / self.n.max(1);
        let count = self.n.div_ceil(NR);
        if rows == 0 || self.n == 0 {
            return;
        }
        let threads = rayon::current_num_threads()
            .min(rows * self.n * self.k / MACS_PER_THREAD)
            .clamp(1, count);
        let per = count.div_ceil(threads);
        let dst = SharedOut(out.as_mut_ptr());
        let w = Panels {
            all: panels,
            steps,
            bias: &self.bias,
            n: self.n,
        };
        (0..count.div_ceil(per)).into_par_iter().for_each(|t| {
            let (p0, p1) = (t * per, ((t + 1) * per).min(count));
            for r0 in (0..rows).step_by(MC) {
                let chunk = MC.min(rows - r0);
                for p in p0..p1 {
                    // SAFETY: `out` holds rows×n values; this thread writes only columns of
                    // its panels p0..p1, of rows r0..r0+chunk.
                    unsafe { w.panel(x, ({ dst }.0, r0, chunk), p, how) };
                }
            }
        });
    }
}

/// `count / NR` panels of `steps × NR` values, `value(row, step)` of each weight row, zero
/// past the last row.
fn panels<T: Copy + Default>(
    rows: impl Iterator<Item = impl AsRef<[f32]>>,
    steps: usize,
    count: usize,
    value: impl Fn(&[f32], usize) -> T,
) -> Vec<T> {
    let mut out = vec![T::default(); count * steps];
    for (o, row) in rows.enumerate() {
        let (p, j) = (o / NR, o % NR);
        let panel = &mut out[p * steps * NR..(p + 1) * steps * NR];
        for i in 0..steps {
            panel[i * NR + j] = value(row.as_ref(), i);
        }
    }
    out
}

/// `v[i]` and `v[i + 1]` (zero past the end) rounded to bf16, the first in the low half.
fn bf16_pair(v: &[f32], i: usize) -> u32 {
    let bits = |x: Option<&f32>| u32::from(x.map_or(0, |&x| half::bf16::from_f32(x).to_bits()));
    bits(v.get(i)) | bits(v.get(i + 1)) << 16
}

/// The `k`-long rows of `x` as bf16 pairs, `k.div_ceil(2)` a row.
fn bf16_rows(x: &[f32], k: usize, kernel: Kernel) -> Vec<u32> {
    let steps = k.div_ceil(2);
    let mut out = vec![0u32; x.len() / k.max(1) * steps];
    for (row, dst) in x
        .chunks_exact(k.max(1))
        .zip(out.chunks_exact_mut(steps.max(1)))
    {
        let done = match kernel {
            // SAFETY: the kernel is only detected on a CPU with AVX512-BF16.
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512Bf16 => unsafe { bf16_row_avx512(row, dst) },
            _ => 0,
        };
        for (i, d) in dst.iter_mut().enumerate().skip(done / 2) {
            *d = bf16_pair(row, 2 * i);
        }
    }
    out
}

/// Rounds whole 32-value blocks of `row` into `dst` as bf16 pairs; returns the values done.
///
/// # Safety
/// The CPU has AVX512-BF16; `dst` holds at least `row.len() / 2` pairs.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
unsafe fn bf16_row_avx512(row: &[f32], dst: &mut [u32]) -> usize {
    use std::arch::x86_64::*;
    let blocks = row.len() / 32;
    for b in 0..blocks {
        let src = row.as_ptr().add(32 * b);
        // The second operand's 16 values come first.
        let v = _mm512_cvtne2ps_pbh(_mm512_loadu_ps(src.add(16)), _mm512_loadu_ps(src));
        let v: __m512i = std::mem::transmute(v);
        _mm512_storeu_si512(dst.as_mut_ptr().add(16 * b).cast(), v);
    }
    32 * blocks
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
        self.w.product(x, &mut out, self.gelu);
        Ok((CpuStorage::F32(out), Shape::from((rows, self.w.n))))
    }
}

/// Which tile a CPU runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kernel {
    Scalar,
    Avx2,
    Avx512,
    /// bf16 pairs through `vdpbf16ps`.
    Avx512Bf16,
}

impl Kernel {
    /// The widest f32 tile this CPU has.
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

    /// The bf16 tile this CPU has: AVX512-BF16's, else plain floats on the same pairs.
    fn detect_bf16() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512bf16") {
                return Kernel::Avx512Bf16;
            }
        }
        Kernel::Scalar
    }

    /// Rows a tile of this kernel holds at most.
    fn rows(self) -> usize {
        match self {
            Kernel::Avx512 | Kernel::Avx512Bf16 => MR,
            Kernel::Scalar | Kernel::Avx2 => 6,
        }
    }
}

/// One layer's panels of `steps × NR` values, its biases and output width.
struct Panels<'a, T> {
    all: &'a [T],
    steps: usize,
    bias: &'a [f32],
    n: usize,
}

impl<T: Step> Panels<'_, T> {
    /// Panel `p`'s columns for `chunk` rows from `r0`, in tiles of at most the kernel's
    /// height of near-equal size (20 rows in tiles of 6: four of 5, not three of 6 and one
    /// of 2).
    ///
    /// # Safety
    /// `out` holds the product's rows×n values, rows r0..r0+chunk exist.
    unsafe fn panel(
        &self,
        x: &[T],
        (out, r0, chunk): (*mut f32, usize, usize),
        p: usize,
        (gelu, kernel): (bool, Kernel),
    ) {
        let tiles = chunk.div_ceil(kernel.rows());
        let (base, extra) = (chunk / tiles, chunk % tiles);
        let len = self.steps * NR;
        // The first tile streams the next panel into cache while it works: the weights of a
        // text encoder (42 MB) outgrow the cache, and a tile of 5 rows reads its panel faster
        // than one core fetches from memory.
        let next = self.all.get((p + 1) * len..(p + 2) * len);
        let mut r = r0;
        for t in 0..tiles {
            let m = base + usize::from(t < extra);
            let tile = Tile {
                k: self.steps,
                a: &x[r * self.steps..(r + m) * self.steps],
                panel: &self.all[p * len..(p + 1) * len],
                bias: &self.bias[p * NR..(p + 1) * NR],
                out: out.add(r * self.n + p * NR),
                ldo: self.n,
                cols: NR.min(self.n - p * NR),
                gelu,
                prefetch: if t == 0 { next } else { None },
            };
            T::tile(&tile, m, kernel);
            r += m;
        }
    }
}

/// What a panel step holds: one f32 input, or a pair of bf16 ones.
trait Step: Copy + Sync {
    /// Runs `m` rows of `tile` on `kernel` (one for this step's type).
    ///
    /// # Safety
    /// As [`Tile`]'s kernels.
    unsafe fn tile(tile: &Tile<Self>, m: usize, kernel: Kernel);
}

/// `$body` with the const `$M` set to `$m`, a tile's height from 1 to [`MR`].
macro_rules! by_height {
    ($m:expr, $M:ident => $body:expr) => {
        by_height!(@ $m, $M, $body, 1 2 3 4 5 6 7 8 9 10 11 12)
    };
    (@ $m:expr, $M:ident, $body:expr, $($h:literal)*) => {
        match $m {
            $($h => {
                const $M: usize = $h;
                $body
            })*
            _ => unreachable!("a tile has 1 to {MR} rows"),
        }
    };
}

impl Step for f32 {
    unsafe fn tile(tile: &Tile<f32>, m: usize, kernel: Kernel) {
        by_height!(m, M => match kernel {
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => tile.avx512::<M>(),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => tile.avx2::<M>(),
            _ => tile.scalar::<M>(),
        })
    }
}

impl Step for u32 {
    unsafe fn tile(tile: &Tile<u32>, m: usize, kernel: Kernel) {
        by_height!(m, M => match kernel {
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512Bf16 => tile.avx512_bf16::<M>(),
            _ => tile.scalar_bf16::<M>(),
        })
    }
}

/// One tile: `m` rows of `a` (`m × k` steps, row-major) times a panel, onto its bias,
/// written to `cols` columns of `out` (row stride `ldo`).
struct Tile<'a, T> {
    k: usize,
    a: &'a [T],
    panel: &'a [T],
    bias: &'a [f32],
    out: *mut f32,
    ldo: usize,
    cols: usize,
    gelu: bool,
    /// A panel to bring into cache, one line per step of `k`.
    prefetch: Option<&'a [T]>,
}

impl<T> Tile<'_, T> {
    /// Writes a row's sums (GELU applied when asked) to its `cols` outputs.
    ///
    /// # Safety
    /// `out` addresses `m` rows of `cols` values at stride `ldo`, owned by this caller.
    unsafe fn store(&self, r: usize, sums: &mut [f32; NR]) {
        if self.gelu {
            sums.iter_mut().for_each(|v| *v = activation::gelu(*v));
        }
        std::ptr::copy_nonoverlapping(sums.as_ptr(), self.out.add(r * self.ldo), self.cols);
    }

    /// Stores a 512-bit tile's rows of sums.
    ///
    /// # Safety
    /// As [`Tile::store`], on a CPU with AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn store_avx512(&self, acc: &[std::arch::x86_64::__m512]) {
        let mut row = [0f32; NR];
        for (r, sums) in acc.iter().enumerate() {
            std::arch::x86_64::_mm512_storeu_ps(row.as_mut_ptr(), *sums);
            self.store(r, &mut row);
        }
    }

    /// The tile's `M` rows of sums, each started from the bias, `step(sums, a, w)` applied for
    /// every step's input `a` of a row and the panel's `NR` values `w` of that step, then
    /// stored.
    ///
    /// # Safety
    /// As [`Tile::store`].
    unsafe fn scalar_with<const M: usize>(&self, step: impl Fn(&mut f32, T, &T))
    where
        T: Copy,
    {
        let mut acc = [[0f32; NR]; M];
        for row in &mut acc {
            row.copy_from_slice(self.bias);
        }
        for (kk, b) in self.panel.chunks_exact(NR).enumerate() {
            for (r, row) in acc.iter_mut().enumerate() {
                let a = self.a[r * self.k + kk];
                for (s, w) in row.iter_mut().zip(b) {
                    step(s, a, w);
                }
            }
        }
        for (r, row) in acc.iter_mut().enumerate() {
            self.store(r, row);
        }
    }
}

impl Tile<'_, f32> {
    /// # Safety
    /// As [`Tile::store`].
    unsafe fn scalar<const M: usize>(&self) {
        self.scalar_with::<M>(|s, a, &w| *s += a * w)
    }

    /// # Safety
    /// As [`Tile::store`], on a CPU with AVX2 and FMA.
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
    /// As [`Tile::store`], on a CPU with AVX-512F.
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
        self.store_avx512(&acc);
    }
}

impl Tile<'_, u32> {
    /// The bf16 pairs multiplied in f32, one product after the other.
    ///
    /// # Safety
    /// As [`Tile::store`].
    unsafe fn scalar_bf16<const M: usize>(&self) {
        // A bf16 is an f32's upper 16 bits.
        let value = |v: u32, shift: u32| f32::from_bits((v >> shift) << 16);
        self.scalar_with::<M>(|s, a, &w| {
            *s += value(a, 0) * value(w, 0);
            *s += value(a, 16) * value(w, 16);
        })
    }

    /// # Safety
    /// As [`Tile::store`], on a CPU with AVX512-BF16.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bf16")]
    unsafe fn avx512_bf16<const M: usize>(&self) {
        use std::arch::x86_64::*;
        let (panel, a) = (self.panel.as_ptr(), self.a.as_ptr());
        let mut acc = [_mm512_loadu_ps(self.bias.as_ptr()); M];
        for kk in 0..self.k {
            let w: __m512bh = std::mem::transmute(_mm512_loadu_si512(panel.add(kk * NR).cast()));
            if let Some(next) = self.prefetch {
                _mm_prefetch::<_MM_HINT_T0>(next.as_ptr().add(kk * NR).cast());
            }
            for (r, sums) in acc.iter_mut().enumerate() {
                let pair = _mm512_set1_epi32(*a.add(r * self.k + kk) as i32);
                *sums = _mm512_dpbf16_ps(*sums, std::mem::transmute::<__m512i, __m512bh>(pair), w);
            }
        }
        self.store_avx512(&acc);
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

    /// Every f32 kernel this CPU runs, down to the scalar one.
    fn kernels() -> Vec<Kernel> {
        let all = [Kernel::Avx512, Kernel::Avx2, Kernel::Scalar];
        let best = all.iter().position(|&k| k == Kernel::detect()).unwrap();
        // A CPU with AVX-512 but no AVX2 and FMA does not exist.
        all[best..].to_vec()
    }

    /// Every bf16 kernel this CPU runs: AVX512-BF16's where it has it, and plain floats.
    fn bf16_kernels() -> Vec<Kernel> {
        let mut all = vec![Kernel::detect_bf16(), Kernel::Scalar];
        all.dedup();
        all
    }

    /// Values rounded to bf16 and back.
    fn rounded(v: &[f32]) -> Vec<f32> {
        v.iter()
            .map(|&x| half::bf16::from_f32(x).to_f32())
            .collect()
    }

    fn max_diff(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max)
    }

    /// A `[n, k]` weight and its bias as a layer packed as `packing`.
    fn layer(w: Vec<f32>, b: Vec<f32>, (n, k): (usize, usize), packing: Packing) -> PackedLinear {
        let wt = Tensor::from_vec(w, (n, k), &Device::Cpu).unwrap();
        let bt = Tensor::from_vec(b, n, &Device::Cpu).unwrap();
        with_packing(packing, || PackedLinear::new(&wt, Some(&bt))).unwrap()
    }

    fn values(len: usize, seed: u32) -> Vec<f32> {
        (0..len as u32)
            .map(|i| ((i.wrapping_mul(2_654_435_761) ^ seed) % 1000) as f32 / 500.0 - 1.0)
            .collect()
    }

    #[test]
    fn every_tile_height_and_a_ragged_last_panel_give_the_product() {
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
            let packed = layer(w, b, (n, k), Packing::F32);
            let mut vector: Option<Vec<f32>> = None;
            for kernel in kernels() {
                let mut got = vec![f32::NAN; rows * n];
                packed.product_on(&x, &mut got, false, kernel);
                // The vector tiles run the same fused multiply-adds in the same order.
                if kernel != Kernel::Scalar {
                    let first = vector.get_or_insert_with(|| got.clone());
                    assert_eq!(
                        *first, got,
                        "{rows}×{k}×{n}: {kernel:?} against a wider tile"
                    );
                }
                let diff = max_diff(&got, &want);
                assert!(diff < 1e-4, "{rows}×{k}×{n}, {kernel:?}: {diff}");
            }
        }
    }

    #[test]
    fn bf16_tiles_give_the_product_of_the_rounded_values_on_odd_shapes() {
        // Odd inputs (a pair half zero), inputs past a 32-value block, ragged panels, tiles
        // of every height and more than one chunk.
        let sizes = [
            (1, 7, 37),
            (5, 16, 16),
            (11, 5, 17),
            (20, 33, 37),
            (13, 70, 40),
            (MC + 13, 65, 24),
        ];
        for (rows, k, n) in sizes {
            let (x, w, b) = (values(rows * k, 7), values(n * k, 8), values(n, 9));
            let exact = reference(&x, &w, &b, (rows, k, n));
            let want = reference(&rounded(&x), &rounded(&w), &b, (rows, k, n));
            let packed = layer(w, b, (n, k), Packing::Bf16);
            assert_eq!(packed.packing(), Packing::Bf16);
            for kernel in bf16_kernels() {
                let mut got = vec![f32::NAN; rows * n];
                packed.product_on(&x, &mut got, false, kernel);
                // f32 sums of exact products of bf16 values: only the order of the sums
                // differs from the reference.
                let diff = max_diff(&got, &want);
                assert!(diff < 1e-4, "{rows}×{k}×{n}, {kernel:?}: {diff}");
                // Against the f32 values: bf16's 8 bits of mantissa, |x|, |w| ≤ 1.
                let lost = max_diff(&got, &exact);
                let bound = k as f32 * 2.0 * 2f32.powi(-8);
                assert!(
                    lost > 0.0 && lost < bound,
                    "{rows}×{k}×{n}, {kernel:?}: {lost} against f32 (bound {bound})"
                );
            }
        }
    }

    #[test]
    fn the_vector_rounding_to_bf16_is_the_scalar_one() {
        let k = 75;
        let x: Vec<f32> = values(3 * k, 10)
            .iter()
            .enumerate()
            .map(|(i, v)| v * 10f32.powi(i as i32 % 7 - 3))
            .collect();
        let scalar = bf16_rows(&x, k, Kernel::Scalar);
        assert_eq!(scalar.len(), 3 * k.div_ceil(2));
        // Round to nearest, ties to even: 1 + 2⁻⁸ lies halfway and goes down to 1.
        let tie = bf16_rows(
            &[1.0 + 2f32.powi(-8), 1.0 + 3.0 * 2f32.powi(-8)],
            2,
            Kernel::Scalar,
        );
        assert_eq!(tie, [0x3F80 | 0x3F82 << 16]);
        // The last pair of an odd row ends in zero.
        assert_eq!(scalar[k.div_ceil(2) - 1] >> 16, 0);
        if Kernel::detect_bf16() == Kernel::Avx512Bf16 {
            assert_eq!(bf16_rows(&x, k, Kernel::Avx512Bf16), scalar);
        }
    }

    #[test]
    fn layers_pack_f32_outside_a_bf16_scope_and_after_it() {
        let w = Tensor::from_vec(values(8 * 4, 11), (8, 4), &Device::Cpu).unwrap();
        let inside = with_packing(Packing::Bf16, || {
            let nested = with_packing(Packing::F32, || PackedLinear::new(&w, None).unwrap());
            assert_eq!(nested.packing(), Packing::F32);
            PackedLinear::new(&w, None).unwrap()
        });
        assert_eq!(inside.packing(), Packing::Bf16);
        assert_eq!(PackedLinear::new(&w, None).unwrap().packing(), Packing::F32);
        // A CPU without AVX512-BF16 runs bf16 weights on plain floats.
        assert_eq!(
            bf16_supported(),
            Kernel::detect_bf16() == Kernel::Avx512Bf16
        );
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
        let (Weights::F32(p), Weights::F32(q)) = (&plain.weights, &from_cm.weights) else {
            panic!("f32 packing outside a bf16 scope");
        };
        assert_eq!(p, q);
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
