//! `bench model`'s network rows: the forward pass alone, ours in f32 and in bf16 (where the
//! CPU multiplies bf16) beside PyTorch's f32 and bf16 autocast on the same weights, input and
//! thread count, in blocks that alternate in one run; how far each bf16 side's logits are
//! from f32; and each path's floor, the forward's FLOPs over its instruction's measured peak
//! ([`peak_gflops`]), beside the rate its packed layers reach.

use super::torch::TorchServer;
use anyhow::Result;
use candle_core::{Device, Tensor};
use navone_planner::eval::quantile;
use navone_planner::model::checkpoint::Loaded;
use navone_planner::model::kernels::PackedLinear;
use navone_planner::model::kernels::{
    bf16_supported, on_workers, peak_gflops, with_packing, Packing,
};
use navone_planner::model::{ModelInput, NavOne, Precision};
use std::fmt::Write;
use std::path::Path;
use std::time::Instant;

/// One arithmetic's forward passes, ours and PyTorch's.
pub struct Row {
    pub packing: Packing,
    /// Our forward times, ms.
    pub ours: Vec<f64>,
    /// PyTorch's (f32, or bf16 autocast for the bf16 row), ms; empty without PyTorch.
    pub torch: Vec<f64>,
    /// The largest |logit difference| of our forward from our f32 one.
    pub max_logit_diff: f64,
    /// The same of PyTorch's forward from our f32 logits.
    pub torch_max_logit_diff: Option<f64>,
    /// The largest |logit| of the f32 forward.
    pub logit_scale: f64,
    /// The packed layers' rate on the network's widest product, GFLOP/s.
    pub kernel_gflops: f64,
    /// The instruction's peak on the pool's threads, GFLOP/s (none without AVX-512).
    pub peak_gflops: Option<f64>,
    /// The forward's FLOPs at the peak, else at the packed layers' rate, ms.
    pub floor_ms: f64,
}

impl Row {
    pub fn name(&self) -> &'static str {
        match self.packing {
            Packing::F32 => "network f32",
            Packing::Bf16 => "network bf16",
        }
    }

    fn ours_ms(&self) -> f64 {
        quantile(&self.ours, 0.5)
    }

    fn torch_ms(&self) -> Option<f64> {
        (!self.torch.is_empty()).then(|| quantile(&self.torch, 0.5))
    }

    /// The row of `bench model --json`.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "name": self.name(),
            "ours_ms": self.ours_ms(),
            "ours_p99_ms": quantile(&self.ours, 0.99),
            "torch_ms": self.torch_ms(),
            "torch_p99_ms": self.torch_ms().map(|_| quantile(&self.torch, 0.99)),
            "ratio": self.torch_ms().map(|t| self.ours_ms() / t),
            "max_logit_diff": self.max_logit_diff,
            "torch_max_logit_diff": self.torch_max_logit_diff,
            "logit_scale": self.logit_scale,
            "kernel_gflops": self.kernel_gflops,
            "peak_gflops": self.peak_gflops,
            "floor_ms": self.floor_ms,
        })
    }
}

/// One side of the comparison while it runs.
struct Side {
    row: Row,
    model: NavOne,
    torch: Option<TorchServer>,
}

/// Times the network in f32 and, where the CPU has AVX512-BF16, in bf16: `reps` forwards of
/// each in blocks of `block`, PyTorch's beside each (with `dir` holding its files) when
/// `with_torch`. `flops` is one forward's.
pub fn compare(
    loaded: &Loaded,
    input: &ModelInput,
    (dir, with_torch): (&Path, bool),
    (reps, block): (usize, usize),
    flops: f64,
) -> Result<Vec<Row>> {
    let mut packings = vec![Packing::F32];
    if bf16_supported() {
        packings.push(Packing::Bf16);
    }
    let k = loaded.model.config.dim;
    let mut sides = Vec::new();
    for packing in packings {
        let precision = match packing {
            Packing::F32 => Precision::F32,
            Packing::Bf16 => Precision::Bf16,
        };
        let kernel_gflops = kernel_rate(packing, k)?;
        let peak_gflops = on_workers(|| peak_gflops(packing));
        let mut torch = match with_torch {
            true => Some(TorchServer::start(
                dir,
                rayon::current_num_threads(),
                packing == Packing::Bf16,
            )?),
            false => None,
        };
        let row = Row {
            packing,
            ours: Vec::new(),
            torch: Vec::new(),
            max_logit_diff: 0.0,
            torch_max_logit_diff: torch.as_mut().map(TorchServer::diff).transpose()?,
            logit_scale: 0.0,
            kernel_gflops,
            peak_gflops,
            floor_ms: flops / (peak_gflops.unwrap_or(kernel_gflops) * 1e9) * 1e3,
        };
        let model = loaded.inference(precision)?;
        sides.push(Side { row, model, torch });
    }
    let reference = forward(&sides[0].model, input)?;
    let scale = reference.abs()?.max_all()?.to_scalar::<f32>()?;
    for side in &mut sides {
        let logits = forward(&side.model, input)?;
        let diff = (logits - &reference)?
            .abs()?
            .max_all()?
            .to_scalar::<f32>()?;
        side.row.max_logit_diff = f64::from(diff);
        side.row.logit_scale = f64::from(scale);
    }
    for _ in 0..reps.div_ceil(block) {
        for side in &mut sides {
            forward(&side.model, input)?;
            for _ in 0..block {
                let t = Instant::now();
                forward(&side.model, input)?;
                side.row.ours.push(t.elapsed().as_secs_f64() * 1e3);
            }
            if let Some(t) = &mut side.torch {
                side.row.torch.extend(t.block(block)?);
            }
        }
    }
    Ok(sides.into_iter().map(|s| s.row).collect())
}

/// One forward pass on the pool's threads, as the planner runs it.
fn forward(model: &NavOne, input: &ModelInput) -> Result<Tensor> {
    Ok(on_workers(|| model.forward(input, false))?)
}

/// GFLOP/s of a packed layer from `k` to `4k` features on 256 rows (a ViT's first MLP
/// layer on 16×16 patches, the network's widest product): the median of 20.
fn kernel_rate(packing: Packing, k: usize) -> Result<f64> {
    let (rows, n) = (256, 4 * k);
    let dev = Device::Cpu;
    let w = Tensor::randn(0f32, 1.0, (n, k), &dev)?;
    let x = Tensor::randn(0f32, 1.0, (rows, k), &dev)?;
    let layer = with_packing(packing, || PackedLinear::new(&w, None))?;
    let mut times = Vec::new();
    for i in 0..21 {
        let t = Instant::now();
        std::hint::black_box(on_workers(|| layer.forward(&x, false))?);
        if i > 0 {
            times.push(t.elapsed().as_secs_f64());
        }
    }
    Ok(2.0 * (rows * k * n) as f64 / quantile(&times, 0.5) / 1e9)
}

/// The rows as `bench model` prints them; `planner` is how the planner above packed.
pub fn report(s: &mut String, rows: &[Row], planner: Packing) {
    let _ = writeln!(
        s,
        "  the network alone, {} forwards of each in alternating blocks, on {} ({} threads; the planner above ran {planner:?}):",
        rows.first().map_or(0, |r| r.ours.len()),
        cpu_name(),
        rayon::current_num_threads()
    );
    for r in rows {
        let (path, theirs) = match r.packing {
            Packing::F32 => ("AVX-512 FMA, or the widest f32 tile", "PyTorch f32"),
            Packing::Bf16 => ("AVX512-BF16 vdpbf16ps", "PyTorch bf16 autocast"),
        };
        let ours = r.ours_ms();
        let _ = write!(
            s,
            "    {} ({path}): ours {ours:.1} ms (p99 {:.1})",
            r.name(),
            quantile(&r.ours, 0.99)
        );
        if let Some(t) = r.torch_ms() {
            let _ = write!(
                s,
                " | {theirs} {t:.1} ms (p99 {:.1}) | ours / PyTorch = {:.2}",
                quantile(&r.torch, 0.99),
                ours / t
            );
        }
        let at = match r.peak_gflops {
            Some(p) => format!("the instruction's peak {p:.0} GFLOP/s"),
            None => "the packed layers' rate".into(),
        };
        let _ = writeln!(
            s,
            " | floor {:.1} ms at {at}: {:.2}× the floor; the packed layers alone {:.0} GFLOP/s (an MLP's first layer)",
            r.floor_ms,
            ours / r.floor_ms,
            r.kernel_gflops
        );
        if r.packing != Packing::F32 {
            let torch = r
                .torch_max_logit_diff
                .map_or(String::new(), |d| format!(", PyTorch's {d:.4}"));
            let _ = writeln!(
                s,
                "      largest |logit difference| from f32: ours {:.4}{torch} (logits up to {:.2})",
                r.max_logit_diff, r.logit_scale
            );
        }
    }
}

/// The CPU's model name (`/proc/cpuinfo`), or `an unknown CPU`.
pub fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|n| n.trim().to_string())
        })
        .unwrap_or_else(|| "an unknown CPU".into())
}
