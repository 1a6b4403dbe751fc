//! `navone-planner bench model`, `bench train` and `bench parity`: end-to-end planning time
//! split by stage (tokenise, text encoder, network, extractor) for a model config, the forward
//! pass's FLOPs and achieved rate next to this machine's measured matmul rate, peak memory,
//! the network alone beside PyTorch ([`network`](super::network)), the text encoder beside
//! sentence-transformers on the same sentences, a training step, and the largest logit
//! difference from the PyTorch rebuild (parity).

use super::torch::{torch, SentenceTimes, SentenceTransformers};
use anyhow::{Context, Result};
use candle_core::{DType, Device, Tensor};
use navone_planner::bench::BenchGrid;
use navone_planner::eval::quantile;
use navone_planner::extract::CostModel;
use navone_planner::infer::NavOnePlanner;
use navone_planner::inputs::{batch, pose_features, MapTensors};
use navone_planner::model::checkpoint;
use navone_planner::model::kernels::bf16_supported;
use navone_planner::model::{ModelConfig, ModelInput, Precision};
use navone_planner::planner::StageTimes;
use navone_planner::text::{default_dir, TextEncoder};
use navone_runtime::Pose;
use std::fmt::Write;
use std::path::Path;
use std::time::Instant;

/// Multiply-add FLOPs (×2) of one forward pass for `t` text tokens.
pub fn forward_flops(c: &ModelConfig, t: usize) -> f64 {
    let (n, d, r) = (c.tokens() as f64, c.dim as f64, c.mlp_ratio as f64);
    let t = t as f64;
    let patch = 2.0 * n * (c.in_channels() * c.patch * c.patch) as f64 * d;
    let text = 2.0 * t * c.text_dim as f64 * d;
    let cross = 2.0 * n * d * d * 2.0
        + 2.0 * 2.0 * t * d * d
        + 2.0 * 2.0 * n * t * d
        + 2.0 * 2.0 * n * r * d * d;
    let enc = 2.0 * 4.0 * n * d * d + 2.0 * 2.0 * n * n * d + 2.0 * 2.0 * n * r * d * d;
    let mut dec = 0.0;
    let (mut side, mut cin) = (c.side() as f64, d);
    for &cout in &c.decoder_channels {
        dec += 2.0 * side * side * cin * cout as f64 * 4.0;
        side *= 2.0;
        cin = cout as f64;
    }
    dec += 2.0 * side * side * cin * 2.0 * (c.final_kernel * c.final_kernel) as f64;
    patch + text + c.cross_layers as f64 * cross + c.encoder_layers as f64 * enc + dec
}

/// GFLOP/s of a 1024×768 by 768×3072 f32 matmul on this machine (median of 10).
pub fn matmul_rate() -> Result<f64> {
    let a = Tensor::randn(0f32, 1.0, (1024, 768), &Device::Cpu)?;
    let b = Tensor::randn(0f32, 1.0, (768, 3072), &Device::Cpu)?;
    a.matmul(&b)?;
    let mut times = Vec::new();
    for _ in 0..10 {
        let t = Instant::now();
        std::hint::black_box(a.matmul(&b)?);
        times.push(t.elapsed().as_secs_f64());
    }
    Ok(2.0 * 1024.0 * 768.0 * 3072.0 / quantile(&times, 0.5) / 1e9)
}

/// The start pose every bench plans from.
fn bench_start() -> Pose {
    Pose::from_yaw(1.0, 0.0, 1.0, 0.7)
}

/// `n` copies of the bench input (map, start, instruction) as one batch.
fn bench_input(config: &ModelConfig, text: &TextEncoder, n: usize) -> Result<ModelInput> {
    let dev = Device::Cpu;
    let map = BenchGrid::building(config.grid, 11).top_down_map();
    let maps = MapTensors::from_map(&map, &dev)?;
    let feats = text.encode(&vec![INSTRUCTION; n])?;
    Ok(batch(
        &vec![&maps; n],
        &vec![pose_features(&map, &bench_start()); n],
        &feats,
        &dev,
    )?)
}

const INSTRUCTION: &str = "Leave the bedroom, turn left down the hall, walk past the sofa and stop next to the fridge in the kitchen.";

/// Instructions for the new-instruction plans: each plan gets another one, so its text
/// features are never cached (a user asking for something new).
const NEW_INSTRUCTIONS: [&str; 6] = [
    "Exit the office and go along the corridor, then stop by the sink in the bathroom.",
    "Turn around, walk through the living room and wait next to the sofa.",
    "Go to the toilet in the washroom.",
    "Head out of the kitchen, take a left into the bedroom and stop beside the bed.",
    "Can you take me to the TV in the den?",
    "Walk past the dining table, continue into the hallway and halt near the plant.",
];

/// Writes `DIR/model.safetensors` (a fresh model) and `DIR/io.safetensors` (an input and
/// candle's logits) for `bench/navone_torch.py`; returns the input's text length and the
/// model itself, so that the caller times exactly what was written.
fn write_parity_files(
    config: &ModelConfig,
    text: &TextEncoder,
    dir: &Path,
) -> Result<(usize, checkpoint::Loaded)> {
    std::fs::create_dir_all(dir)?;
    let dev = Device::Cpu;
    let m = checkpoint::init(config, 0, &dev)?;
    // Parameters that start at zero or one (depth queries, spatial projection, BatchNorm
    // statistics) get random values, so that the comparison covers what they do.
    for (name, t) in checkpoint::named_tensors(&m.vars) {
        let var = &m.vars.data().lock().expect("var map lock")[&name];
        if name.contains("depth_query") || name.contains("spatial_query") {
            var.set(&Tensor::randn(0f32, 0.5, t.dims(), &dev)?)?;
        } else if name.contains("running_var") {
            var.set(&Tensor::rand(0.5f32, 2.0, t.dims(), &dev)?)?;
        } else if name.contains("running_mean") {
            var.set(&Tensor::randn(0f32, 0.2, t.dims(), &dev)?)?;
        }
    }
    let input = bench_input(config, text, 1)?;
    let logits = m.model.forward(&input, false)?;
    checkpoint::save(&m.vars, config, &dir.join("model.safetensors"))?;
    let io = [
        ("rgb", input.rgb.clone()),
        ("occ", input.occ.clone()),
        ("sem", input.sem.to_dtype(DType::I64)?),
        ("position", input.position.clone()),
        ("rotation", input.rotation.clone()),
        ("text", input.text.clone()),
        ("text_mask", input.text_mask.clone()),
        ("logits", logits),
    ];
    safetensors::serialize_to_file(
        io.iter().map(|(k, t)| (*k, t)),
        None,
        &dir.join("io.safetensors"),
    )?;
    Ok((input.text.dim(1)?, m))
}

/// Cosine similarity.
fn cosine(a: &[f32], b: &[f32]) -> f64 {
    let dot = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(p, q)| f64::from(p * q)).sum::<f64>();
    dot(a, b) / (dot(a, a) * dot(b, b)).sqrt()
}

/// `bench parity`: the largest logit difference between candle and PyTorch.
pub fn parity(config_path: &Path, dir: &Path) -> Result<String> {
    let config = ModelConfig::load(config_path)?;
    let text = TextEncoder::load(&default_dir(), config.max_text_tokens, &Device::Cpu)?;
    let (_, loaded) = write_parity_files(&config, &text, dir)?;
    let r = torch("parity", dir, 2, 1, &[])?;
    // Planners run the inference copy (fused kernels, column-major weights): the same
    // function as the training path, which is what PyTorch was compared with.
    let input = bench_input(&config, &text, 1)?;
    let io = candle_core::safetensors::load(dir.join("io.safetensors"), &Device::Cpu)?;
    let inference = loaded.inference(Precision::F32)?.forward(&input, false)?;
    let copy_diff = (inference - &io["logits"])?
        .abs()?
        .max_all()?
        .to_scalar::<f32>()?;
    Ok(format!(
        "{}: max |logit difference| candle vs PyTorch = {:.3e} (logits up to {:.3}); planners' inference copy vs candle's training path = {copy_diff:.3e}\n",
        config_path.display(),
        r["max_abs_diff"].as_f64().unwrap_or(f64::NAN),
        r["logit_scale"].as_f64().unwrap_or(f64::NAN)
    ))
}

/// The thread count candle uses: rayon's global pool (`RAYON_NUM_THREADS`, else every core).
fn threads() -> usize {
    rayon::current_num_threads()
}

/// `bench train`: the median time of one training step (forward in training mode, the
/// objective, backward, clipping, AdamW) on a batch of `batch` copies of the bench input
/// with random targets, here and in PyTorch with the same thread count.
pub fn train(config_path: &Path, batch_size: usize, reps: usize) -> Result<String> {
    use navone_planner::train::optim::{trainable_vars, AdamW};
    let config = ModelConfig::load(config_path)?;
    let dev = Device::Cpu;
    let threads = threads();
    let text = TextEncoder::load(&default_dir(), config.max_text_tokens, &dev)?;
    let dir = tempfile_dir()?;
    let (_, loaded) = write_parity_files(&config, &text, &dir)?;
    let input = bench_input(&config, &text, batch_size)?;
    let g = config.grid;
    let target = || Tensor::rand(0f32, 1.0, (batch_size, 1, g, g), &dev);
    let targets = [target()?, target()?, target()?, target()?];
    let mut opt = AdamW::new(trainable_vars(&loaded.vars), 0.05)?;
    let mut step = || -> Result<f64> {
        let t0 = Instant::now();
        navone_planner::train::trainer::step(
            &loaded.model,
            &mut opt,
            &input,
            targets.each_ref(),
            1.0,
            1e-4,
        )?;
        Ok(t0.elapsed().as_secs_f64() * 1e3)
    };
    step()?;
    let times = (0..reps).map(|_| step()).collect::<Result<Vec<_>>>()?;
    let ours = quantile(&times, 0.5);
    let r = torch(
        "train",
        &dir,
        threads,
        reps,
        &["--batch", &batch_size.to_string()],
    )?;
    let theirs = r["median_ms"].as_f64().unwrap_or(f64::NAN);
    std::fs::remove_dir_all(&dir).ok();
    let rate = |ms: f64| batch_size as f64 / (ms / 1e3);
    Ok(format!(
        "{} training step, batch {batch_size}, {threads} threads, median of {reps}:\n  candle {ours:.1} ms ({:.2} samples/s) | PyTorch {theirs:.1} ms ({:.2} samples/s) | candle / PyTorch time = {:.2}\n",
        config_path.display(),
        rate(ours),
        rate(theirs),
        ours / theirs
    ))
}

/// How long the planner waits before each plan of the idle case.
const IDLE: std::time::Duration = std::time::Duration::from_millis(200);

/// `bench model`: stage times of `reps` plans at the config's precision, FLOPs and rates,
/// then the network in f32 and bf16 beside PyTorch's ([`network`](super::network)); with
/// `json`, the rows also go to that file.
pub fn model(
    config_path: &Path,
    reps: usize,
    with_torch: bool,
    json: Option<&Path>,
) -> Result<String> {
    let config = ModelConfig::load(config_path)?;
    let dev = Device::Cpu;
    let threads = threads();
    let text = TextEncoder::load(&default_dir(), config.max_text_tokens, &dev)?;
    let dir = tempfile_dir()?;
    // The model the files were written from is the one timed.
    let (tokens, loaded) = write_parity_files(&config, &text, &dir)?;
    let input = bench_input(&config, &text, 1)?;
    let mut text_side = TextSide::new(&text, with_torch.then_some(threads))?;
    let precision = config.precision.or_env()?;
    let packing = precision.packing(bf16_supported());
    let mut planner = NavOnePlanner::new(loaded.inference(precision)?, text, dev)?;
    let map = BenchGrid::building(config.grid, 11).top_down_map();
    let start = bench_start();
    // Peak memory of inference: from here on (writing the comparison files serialised the
    // whole model once more).
    let peak_from_here = navone_runtime::memory::reset_peak_rss();
    planner.plan_map(&map, &start, INSTRUCTION, CostModel::Paper)?;
    const BLOCK: usize = 5;
    // The cases, in blocks: a new instruction on a new map (nothing kept), a new instruction
    // on a map prepared when it arrived, the same after the planner sat idle (a mission's
    // first plan: the instruction finds the planner waiting, and the cores come back from
    // idle at their own pace), replans of one instruction on a map the planner has not seen
    // (everything but the text encoder), and replans on the prepared map.
    let mut cases: [Vec<StageTimes>; 5] = Default::default();
    let mut prepare_ms = Vec::new();
    for b in 0..reps.div_ceil(BLOCK) {
        for i in 0..BLOCK {
            let text = NEW_INSTRUCTIONS[(b * BLOCK + i) % NEW_INSTRUCTIONS.len()];
            planner.plan_map(&map, &start, text, CostModel::Paper)?;
            cases[0].push(planner.last_times);
        }
        text_side.compare(b * BLOCK, BLOCK)?;
        // The map under a new number each block, so that each block times its preparation;
        // the block's plans on that number then reuse it.
        let seq = b as u64 + 1;
        prepare_ms.push(planner.prepare_map(&map, seq)?);
        for (case, idle) in [(1, false), (2, true)] {
            for i in 0..BLOCK {
                let text = NEW_INSTRUCTIONS[(b * BLOCK + i + 1) % NEW_INSTRUCTIONS.len()];
                if idle {
                    std::thread::sleep(IDLE);
                }
                planner.plan_on(&map, Some(seq), &start, text, CostModel::Paper)?;
                cases[case].push(planner.last_times);
            }
        }
        for (case, seq) in [(3, None), (4, Some(seq))] {
            for i in 0..=BLOCK {
                planner.plan_on(&map, seq, &start, INSTRUCTION, CostModel::Paper)?;
                if i > 0 {
                    cases[case].push(planner.last_times);
                }
            }
        }
    }
    let reps = cases[0].len();
    let median_of = |runs: &[StageTimes], f: &dyn Fn(&StageTimes) -> f64| {
        quantile(&runs.iter().map(f).collect::<Vec<_>>(), 0.5)
    };
    // The whole forward pass (visual tokens and the rest), text features cached.
    let network = median_of(&cases[3], &|t| t.visual_ms + t.network_ms);
    let flops = forward_flops(&config, tokens);
    let rate = matmul_rate()?;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} ({} threads, {reps} plans, medians, the network packed {:?})",
        config_path.display(),
        threads,
        packing
    );
    let _ = writeln!(
        s,
        "  a map prepared when it arrives (resample, visual tokens): {:.2} ms (p99 {:.2} ms)",
        quantile(&prepare_ms, 0.5),
        quantile(&prepare_ms, 0.99)
    );
    let idle = format!(
        "the same after {} ms idle (a mission's first plan)",
        IDLE.as_millis()
    );
    let names = [
        "a new instruction on a new map (nothing kept)",
        "a new instruction on a map prepared when it arrived",
        &idle,
        "a replan on a new map (text features cached)",
        "a replan on the prepared map (text features cached)",
    ];
    for (what, runs) in names.iter().zip(&cases) {
        let m = |f: &dyn Fn(&StageTimes) -> f64| median_of(runs, f);
        let _ = writeln!(
            s,
            "  {what}: tokenise {:.2} ms | text encoder {:.2} ms | map {:.2} ms | visual tokens {:.2} ms | network {:.2} ms | extractor {:.2} ms | total {:.2} ms (p99 {:.2} ms)",
            m(&|t| t.tokenize_ms),
            m(&|t| t.text_encoder_ms),
            m(&|t| t.map_ms),
            m(&|t| t.visual_ms),
            m(&|t| t.network_ms),
            m(&|t| t.extract_ms),
            m(&|t| t.total_ms()),
            quantile(&runs.iter().map(StageTimes::total_ms).collect::<Vec<_>>(), 0.99)
        );
    }
    text_side.report(&mut s, &cases[0], rate);
    let _ = writeln!(
        s,
        "  forward {:.2} GFLOP, {:.1} GFLOP/s achieved; f32 matmul 1024×768×3072 here: {:.1} GFLOP/s (floor {:.2} ms)",
        flops / 1e9,
        flops / (network / 1e3) / 1e9,
        rate,
        flops / (rate * 1e9) * 1e3
    );
    if let Some(mib) = navone_runtime::memory::peak_rss_mib() {
        let what = if peak_from_here {
            "while planning (weights, text encoder, activations)"
        } else {
            "of the whole run"
        };
        let _ = writeln!(s, "  peak resident memory {what}: {mib:.0} MiB");
    }
    drop(planner);
    let rows = super::network::compare(&loaded, &input, (&dir, with_torch), (reps, BLOCK), flops)?;
    super::network::report(&mut s, &rows, packing);
    std::fs::remove_dir_all(&dir).ok();
    if let Some(path) = json {
        let plans = names.iter().zip(&cases).map(|(name, runs)| {
            let total: Vec<f64> = runs.iter().map(StageTimes::total_ms).collect();
            serde_json::json!({
                "name": format!("plan: {name}"),
                "ours_ms": quantile(&total, 0.5),
                "ours_p99_ms": quantile(&total, 0.99),
            })
        });
        let doc = serde_json::json!({
            "config": config_path.display().to_string(),
            "threads": threads,
            "cpu": super::network::cpu_name(),
            "planner_precision": format!("{:?}", packing),
            "forward_gflop": flops / 1e9,
            "rows": rows.iter().map(super::network::Row::json).chain(plans).collect::<Vec<_>>(),
        });
        navone_runtime::atomic_file::write_json(path, &doc)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(s)
}

/// The text encoder's side of `bench model`: its FLOPs per new instruction, and
/// sentence-transformers on the same sentences, in blocks that alternate with the plans.
struct TextSide {
    /// Our sentence embedding and the encoder's FLOPs, per [`NEW_INSTRUCTIONS`] entry.
    ours: Vec<(Vec<f32>, f64)>,
    theirs: Option<SentenceTransformers>,
    measured: SentenceTimes,
    /// The lowest cosine between our embedding and theirs.
    min_cosine: f64,
}

impl TextSide {
    /// With `threads`, sentence-transformers runs beside (on that many threads).
    fn new(text: &TextEncoder, threads: Option<usize>) -> Result<Self> {
        let ours = NEW_INSTRUCTIONS
            .iter()
            .map(|s| {
                let t = text.token_ids(s)?.len();
                Ok((text.sentence_embedding(s)?, text.config.flops(t)))
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            ours,
            theirs: threads.map(SentenceTransformers::start).transpose()?,
            measured: SentenceTimes::default(),
            min_cosine: f64::INFINITY,
        })
    }

    /// sentence-transformers on the `n` new instructions from `first` (cyclic).
    fn compare(&mut self, first: usize, n: usize) -> Result<()> {
        let Some(st) = &mut self.theirs else {
            return Ok(());
        };
        let index = |i: usize| (first + i) % NEW_INSTRUCTIONS.len();
        let sentences: Vec<&str> = (0..n).map(|i| NEW_INSTRUCTIONS[index(i)]).collect();
        let t = st.encode(&sentences)?;
        for (i, e) in t.embeddings.iter().enumerate() {
            self.min_cosine = self.min_cosine.min(cosine(&self.ours[index(i)].0, e));
        }
        self.measured.encode_ms.extend(t.encode_ms);
        self.measured.forward_ms.extend(t.forward_ms);
        Ok(())
    }

    /// The encoder's lines: its rate and floor, and the ratios to sentence-transformers.
    fn report(&self, s: &mut String, fresh: &[StageTimes], rate: f64) {
        let flops = self.ours.iter().map(|o| o.1).sum::<f64>() / self.ours.len() as f64;
        let encoder: Vec<f64> = fresh.iter().map(|t| t.text_encoder_ms).collect();
        let with_tokens: Vec<f64> = fresh
            .iter()
            .map(|t| t.tokenize_ms + t.text_encoder_ms)
            .collect();
        let (enc, ours) = (quantile(&encoder, 0.5), quantile(&with_tokens, 0.5));
        let _ = writeln!(
            s,
            "  text encoder: {:.3} GFLOP a new instruction (mean), {:.1} GFLOP/s achieved (floor {:.2} ms at the matmul rate below)",
            flops / 1e9,
            flops / (enc / 1e3) / 1e9,
            flops / (rate * 1e9) * 1e3
        );
        if self.theirs.is_none() {
            return;
        }
        let (m, p99) = (&self.measured, |v: &[f64]| quantile(v, 0.99));
        let (st, fwd) = (quantile(&m.encode_ms, 0.5), quantile(&m.forward_ms, 0.5));
        let _ = writeln!(
            s,
            "  sentence-transformers on the same sentences, blocks alternating: encode() {st:.2} ms (p99 {:.2}), its BERT forward {fwd:.2} ms (p99 {:.2}) | ours tokenise + encoder {ours:.2} ms (p99 {:.2}): ours / encode() = {:.2}, our encoder / its forward = {:.2}; embeddings' 1 − cosine ≤ {:.1e}",
            p99(&m.encode_ms),
            p99(&m.forward_ms),
            p99(&with_tokens),
            ours / st,
            enc / fwd,
            1.0 - self.min_cosine
        );
    }
}

fn tempfile_dir() -> Result<std::path::PathBuf> {
    let d = std::env::temp_dir().join(format!("navone-bench-{}", std::process::id()));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}
