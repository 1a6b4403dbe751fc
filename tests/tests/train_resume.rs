//! A training run that stops and resumes continues the uninterrupted run's loss curve.

use navone_tests::{binary, run_ok, small_dataset};
use std::path::Path;
use std::process::Command;

fn train_config(dir: &Path, model: &Path, init: &Path, stop_after: usize) -> std::path::PathBuf {
    let p = dir.join(format!("train{stop_after}.ron"));
    std::fs::write(
        &p,
        format!(
            "(model: {model:?}, epochs: 1, batch_size: 4, lr: 0.001, min_lr: 0.000001, weight_decay: 0.05, \
             warmup_fraction: 0.1, clip_norm: 1.0, path_sigma: 1.0, goal_sigma: 1.5, checkpoint_every: 100, \
             val_every_epochs: 0, val_episodes: 0, max_minutes: 0, seed: 3, augment: true, \
             stop_after_steps: {stop_after}, init: Some({init:?}))"
        ),
    )
    .unwrap();
    p
}

fn losses(run: &Path) -> Vec<f64> {
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("summary.json")).unwrap()).unwrap();
    j["losses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

#[test]
fn resumed_training_continues_the_loss_curve() {
    let d = tempfile::tempdir().unwrap();
    let data = d.path().join("data");
    small_dataset(&data);
    // A small model without dropout, so that two runs from the same weights agree.
    let model = d.path().join("micro.ron");
    std::fs::write(
        &model,
        "(grid: 32, patch: 8, dim: 32, heads: 2, mlp_ratio: 2, cross_layers: 1, encoder_layers: 2, \
         attn_dropout: 0.0, sem_dim: 4, decoder_channels: [16, 16, 8], final_kernel: 3, \
         attention: ArFullSq, text_dim: 384, max_text_tokens: 64)",
    )
    .unwrap();
    let init = d.path().join("init.safetensors");
    let planner = || Command::new(binary("navone-planner"));
    run_ok(
        planner()
            .args(["init", "--model"])
            .arg(&model)
            .arg("--out")
            .arg(&init),
    );
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let train = |cfg: &Path, out: &Path, resume: bool| {
        let mut c = planner();
        c.current_dir(&workspace)
            .args(["train", "--config"])
            .arg(cfg)
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(out);
        if resume {
            c.arg("--resume");
        }
        run_ok(&mut c);
    };
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    train(&train_config(d.path(), &model, &init, 6), &a, false);
    train(&train_config(d.path(), &model, &init, 3), &b, false);
    train(&train_config(d.path(), &model, &init, 6), &b, true);
    let (full, tail) = (losses(&a), losses(&b));
    assert_eq!(full.len(), 6);
    assert_eq!(tail.len(), 3);
    for (x, y) in full[3..].iter().zip(&tail) {
        assert!(
            (x - y).abs() <= 1e-4 * x.abs().max(1.0),
            "uninterrupted {full:?} vs resumed {tail:?}"
        );
    }
}
