//! The NavOne network: shapes, gradients reaching every trainable tensor, the text encoder
//! against the reference implementation, and checkpoints.

use candle_core::{DType, Device, Tensor};
use navone_planner::model::checkpoint::{self, CheckpointError};
use navone_planner::model::config::Modalities;
use navone_planner::model::{Attention, ModelConfig, ModelInput, Precision};
use navone_planner::text::{default_dir, TextEncoder};
use std::path::Path;

fn config(name: &str) -> ModelConfig {
    ModelConfig::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../configs/model")
            .join(name),
    )
    .unwrap()
}

fn random_input(c: &ModelConfig, b: usize, t: usize, seed: u64) -> ModelInput {
    let dev = Device::Cpu;
    let g = c.grid;
    let sem: Vec<u32> = (0..b * g * g)
        .map(|i| ((i as u64 * 2654435761 + seed) % 41) as u32)
        .collect();
    let mut mask = vec![1f32; b * t];
    mask[b * t - 1] = 0.0; // one padded token
    ModelInput {
        rgb: Tensor::rand(0f32, 1.0, (b, 3, g, g), &dev).unwrap(),
        occ: Tensor::rand(0f32, 1.0, (b, 1, g, g), &dev)
            .unwrap()
            .ge(0.5)
            .unwrap()
            .to_dtype(DType::F32)
            .unwrap(),
        sem: Tensor::from_vec(sem, (b, g, g), &dev).unwrap(),
        position: Tensor::rand(0f32, 1.0, (b, 2), &dev).unwrap(),
        rotation: Tensor::rand(-1f32, 1.0, (b, 4), &dev).unwrap(),
        text: Tensor::randn(0f32, 1.0, (b, t, c.text_dim), &dev).unwrap(),
        text_mask: Tensor::from_vec(mask, (b, t), &dev).unwrap(),
    }
}

#[test]
fn output_shapes_for_both_configs() {
    for name in ["tiny.ron", "paper.ron"] {
        let c = config(name);
        let m = checkpoint::init(&c, 0, &Device::Cpu).unwrap();
        let y = m.model.forward(&random_input(&c, 1, 7, 1), false).unwrap();
        assert_eq!(y.dims(), &[1, 2, c.grid, c.grid], "{name}");
    }
}

#[test]
fn every_trainable_tensor_receives_a_gradient() {
    let variants = [
        (Attention::Standard, Modalities::All),
        (Attention::ArFull, Modalities::All),
        (Attention::ArFullSq, Modalities::All),
        (Attention::ArFullSq, Modalities::Rgb),
        (Attention::ArFullSq, Modalities::Sem),
    ];
    for (attention, modalities) in variants {
        let mut c = config("tiny.ron");
        c.attention = attention;
        c.modalities = modalities;
        let m = checkpoint::init(&c, 0, &Device::Cpu).unwrap();
        let y = m.model.forward(&random_input(&c, 2, 6, 2), true).unwrap();
        let target = Tensor::rand(0f32, 1.0, y.dims(), &Device::Cpu).unwrap();
        let loss = (candle_nn::ops::sigmoid(&y).unwrap() - target)
            .unwrap()
            .sqr()
            .unwrap()
            .mean_all()
            .unwrap();
        let grads = loss.backward().unwrap();
        let mut checked = 0;
        for (name, t) in checkpoint::named_tensors(&m.vars) {
            if name.contains("running_") {
                continue; // BatchNorm statistics are not trained
            }
            let g = grads
                .get(&t)
                .unwrap_or_else(|| panic!("{attention:?} {modalities:?}: {name} has no gradient"));
            let s: f32 = g.abs().unwrap().sum_all().unwrap().to_scalar().unwrap();
            assert!(
                s > 0.0 && s.is_finite(),
                "{attention:?} {modalities:?}: {name} gradient is {s}"
            );
            checked += 1;
        }
        assert!(checked > 40, "{checked}");
    }
}

#[test]
fn text_encoder_matches_sentence_transformers() {
    let reference: serde_json::Value =
        serde_json::from_str(include_str!("fixtures/text_reference.json")).unwrap();
    let enc = TextEncoder::load(&default_dir(), 128, &Device::Cpu).unwrap();
    for (s, want) in reference["sentences"]
        .as_array()
        .unwrap()
        .iter()
        .zip(reference["embeddings"].as_array().unwrap())
    {
        let got = enc.sentence_embedding(s.as_str().unwrap()).unwrap();
        let want: Vec<f32> = want
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap() as f32)
            .collect();
        let dot: f32 = got.iter().zip(&want).map(|(a, b)| a * b).sum();
        let norm = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>().sqrt();
        let cos = dot / (norm(&got) * norm(&want));
        assert!(cos >= 0.9999, "{s}: cosine {cos}");
    }
}

#[test]
fn checkpoint_round_trip_is_bit_exact() {
    let c = config("tiny.ron");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.safetensors");
    let m = checkpoint::init(&c, 0, &Device::Cpu).unwrap();
    let x = random_input(&c, 1, 5, 3);
    // Move the BatchNorm statistics off their initial values first.
    m.model.forward(&x, true).unwrap();
    let before: Vec<f32> = m
        .model
        .forward(&x, false)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    checkpoint::save(&m.vars, &c, &p).unwrap();
    let back = checkpoint::load(&p, &Device::Cpu).unwrap();
    assert_eq!(back.model.config, c);
    let after: Vec<f32> = back
        .model
        .forward(&x, false)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    assert!(before
        .iter()
        .zip(&after)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
}

/// The largest |a − b| of two tensors of one shape.
fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .and_then(|d| d.abs()?.max_all()?.to_scalar::<f32>())
        .unwrap()
}

#[test]
fn the_bf16_copy_stays_within_0_05_of_the_f32_logits() {
    let c = config("tiny.ron");
    let m = checkpoint::init(&c, 0, &Device::Cpu).unwrap();
    let x = random_input(&c, 2, 6, 4);
    let f32 = m
        .inference(Precision::F32)
        .unwrap()
        .forward(&x, false)
        .unwrap();
    let bf16 = m
        .inference(Precision::Bf16)
        .unwrap()
        .forward(&x, false)
        .unwrap();
    let d = max_abs_diff(&f32, &bf16);
    assert!(d <= 0.05, "bf16 logits {d} from f32");
    // Without AVX512-BF16 the bf16 copy is the f32 one.
    if !navone_planner::model::kernels::bf16_supported() {
        assert_eq!(d, 0.0);
    } else {
        assert!(d > 0.0, "the bf16 copy computed in f32");
    }
}

#[test]
fn inference_copy_computes_the_same_logits_for_every_attention_variant() {
    for attention in [Attention::Standard, Attention::ArFull, Attention::ArFullSq] {
        let mut c = config("tiny.ron");
        c.attention = attention;
        let m = checkpoint::init(&c, 0, &Device::Cpu).unwrap();
        // Two samples: the inference decoder's pixel-major stages index the batch too.
        let x = random_input(&c, 2, 6, 4);
        m.model.forward(&x, true).unwrap();
        let trained = m.model.forward(&x, false).unwrap();
        let frozen = m
            .inference(Precision::F32)
            .unwrap()
            .forward(&x, false)
            .unwrap();
        let d = max_abs_diff(&trained, &frozen);
        assert!(d < 1e-5, "{attention:?}: {d}");
    }
}

#[test]
fn corrupt_or_mismatched_checkpoints_are_refused() {
    let c = config("tiny.ron");
    let dir = tempfile::tempdir().unwrap();
    let m = checkpoint::init(&c, 0, &Device::Cpu).unwrap();
    let p = dir.path().join("m.safetensors");
    checkpoint::save(&m.vars, &c, &p).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let cut = dir.path().join("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = checkpoint::load(&cut, &Device::Cpu).err().unwrap();
    assert!(
        matches!(e, CheckpointError::Format { .. }) && e.to_string().contains("cut.safetensors"),
        "{e}"
    );
    // The same tensors under a config with another width.
    let mut wide = c.clone();
    wide.dim = 64;
    wide.heads = 4;
    let mis = dir.path().join("mis.safetensors");
    std::fs::write(&mis, checkpoint::to_bytes(&m.vars, &wide, &[]).unwrap()).unwrap();
    let e = checkpoint::load(&mis, &Device::Cpu)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("mis.safetensors") && e.contains("has shape") && e.contains("expects"),
        "{e}"
    );
    // No config at all.
    let bare = dir.path().join("bare.safetensors");
    let tensors = checkpoint::named_tensors(&m.vars);
    safetensors::serialize_to_file(tensors.iter().map(|(k, t)| (k.as_str(), t)), None, &bare)
        .unwrap();
    let e = checkpoint::load(&bare, &Device::Cpu).err().unwrap();
    assert!(matches!(e, CheckpointError::NoConfig { .. }), "{e}");
}
