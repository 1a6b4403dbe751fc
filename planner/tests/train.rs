//! Training: one batch can be overfitted (the objective, gradients and optimiser work
//! together), and a broken dataset is refused before training starts.

mod common;

use candle_core::{DType, Device, Tensor};
use navone_planner::model::checkpoint;
use navone_planner::model::ModelInput;
use navone_planner::train::losses::{objective, start_target};
use navone_planner::train::optim::{trainable_vars, AdamW};

#[test]
fn one_batch_is_overfitted() {
    let c = common::micro_config(0.0);
    let dev = Device::Cpu;
    let m = checkpoint::init(&c, 0, &dev).unwrap();
    let (b, g) = (2, 32);
    // A straight path along row 16 and a goal at its end; start at its beginning.
    let mut path = vec![0f32; b * g * g];
    let mut goal = vec![0f32; b * g * g];
    for k in 0..b {
        for col in 4..28 {
            path[k * g * g + 16 * g + col] = 1.0;
        }
        goal[k * g * g + 16 * g + 27] = 1.0;
    }
    let (st, sm) = start_target(g, g, 16.5, 4.5);
    let t4 = |v: Vec<f32>| Tensor::from_vec(v, (b, 1, g, g), &dev).unwrap();
    let input = ModelInput {
        rgb: Tensor::rand(0f32, 1.0, (b, 3, g, g), &dev).unwrap(),
        occ: Tensor::ones((b, 1, g, g), DType::F32, &dev).unwrap(),
        sem: Tensor::full(2u32, (b, g, g), &dev).unwrap(),
        position: Tensor::from_vec(
            vec![4.5f32 / 32.0, 16.5 / 32.0, 4.5 / 32.0, 16.5 / 32.0],
            (b, 2),
            &dev,
        )
        .unwrap(),
        rotation: Tensor::from_vec(vec![0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], (b, 4), &dev)
            .unwrap(),
        text: Tensor::randn(0f32, 1.0, (b, 5, 16), &dev).unwrap(),
        text_mask: Tensor::ones((b, 5), DType::F32, &dev).unwrap(),
    };
    let (path, goal) = (t4(path), t4(goal));
    let (st, sm) = (t4([st.clone(), st].concat()), t4([sm.clone(), sm].concat()));
    let mut opt = AdamW::new(trainable_vars(&m.vars), 0.0).unwrap();
    let mut first = None;
    let mut last = f32::NAN;
    for _ in 0..100 {
        let logits = m.model.forward(&input, true).unwrap();
        let terms = objective(&logits, &path, &goal, &st, &sm).unwrap();
        let mut grads = terms.total.backward().unwrap();
        opt.clip(&mut grads, 1.0).unwrap();
        opt.update(&grads, 3e-3).unwrap();
        last = terms.total.to_scalar().unwrap();
        first.get_or_insert(last);
    }
    let first = first.unwrap();
    assert!(last * 5.0 < first, "loss {first} → {last}");
}

#[test]
fn a_dataset_with_a_missing_scene_is_refused_before_training() {
    let d = tempfile::tempdir().unwrap();
    let layout = navone_runtime::DatasetLayout::new(d.path());
    std::fs::create_dir_all(d.path().join("episodes")).unwrap();
    let ep = r#"{"episodes": [{"episode_id": 1, "trajectory_id": 1, "scene_id": "nowhere",
        "start_position": [0, 0, 0], "start_rotation": [0, 0, 0, 1],
        "instruction": {"instruction_text": "go"}, "reference_path": [[0, 0, 0]],
        "goals": [{"position": [1, 0, 1], "radius": 3.0}], "info": {"geodesic_distance": 1.4}}]}"#;
    std::fs::write(layout.episodes_file("train").with_extension(""), ep).unwrap();
    std::fs::rename(
        layout.episodes_file("train").with_extension(""),
        layout.episodes_file("train"),
    )
    .unwrap();
    std::fs::write(layout.episodes_file("val_seen"), b"not gzip, not json").unwrap();
    let cfg = navone_planner::train::trainer::TrainConfig::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../configs/train/navone-tiny-route.ron"),
    )
    .unwrap();
    let mut cfg = cfg;
    cfg.model = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/model/tiny.ron");
    let out = d.path().join("run");
    let refusal = || {
        navone_planner::train::trainer::train(
            &cfg,
            d.path(),
            &out,
            false,
            &navone_planner::text::default_dir(),
        )
        .err()
        .unwrap()
        .to_string()
    };
    let e = refusal();
    assert!(e.contains("val_seen.json.gz"), "{e}");
    std::fs::remove_file(layout.episodes_file("val_seen")).unwrap();
    std::fs::copy(
        layout.episodes_file("train"),
        layout.episodes_file("val_seen"),
    )
    .unwrap();
    let e = refusal();
    assert!(e.contains("scene nowhere") && e.contains("map.ron"), "{e}");
    assert!(!out.join("last.safetensors").exists());
}
