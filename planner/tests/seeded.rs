//! Seeded training: the same seed gives the same run (weights and dropout masks), another
//! seed another one. Its own test binary, so that no other test draws dropout seeds from the
//! process's counter meanwhile.

mod common;

use candle_core::{DType, Device, Tensor};
use navone_planner::model::checkpoint;
use navone_planner::model::ModelInput;
use navone_planner::train::losses::{objective, start_target};
use navone_planner::train::optim::{trainable_vars, AdamW};

/// The losses of `steps` training steps of a fresh model from `seed`, with dropout on.
fn losses_of_a_short_run(seed: u64, steps: usize) -> Vec<f32> {
    let c = common::micro_config(0.3);
    let dev = Device::Cpu;
    navone_planner::model::seeded::seed_dropout(seed);
    let m = checkpoint::init(&c, seed, &dev).unwrap();
    let (b, g) = (2, 32);
    let ramp = |n: usize, k: f32| {
        Tensor::arange(0u32, n as u32, &dev)
            .unwrap()
            .to_dtype(DType::F32)
            .unwrap()
            .affine(k as f64, 0.0)
            .unwrap()
            .sin()
            .unwrap()
    };
    let input = ModelInput {
        rgb: ramp(b * 3 * g * g, 0.37)
            .abs()
            .unwrap()
            .reshape((b, 3, g, g))
            .unwrap(),
        occ: Tensor::ones((b, 1, g, g), DType::F32, &dev).unwrap(),
        sem: Tensor::full(2u32, (b, g, g), &dev).unwrap(),
        position: Tensor::new(&[[0.2f32, 0.5], [0.3, 0.4]], &dev).unwrap(),
        rotation: Tensor::new(&[[0f32, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]], &dev).unwrap(),
        text: ramp(b * 5 * 16, 0.11).reshape((b, 5, 16)).unwrap(),
        text_mask: Tensor::ones((b, 5), DType::F32, &dev).unwrap(),
    };
    let target = ramp(b * g * g, 0.05)
        .abs()
        .unwrap()
        .reshape((b, 1, g, g))
        .unwrap();
    let (st, sm) = start_target(g, g, 16.5, 4.5);
    let t4 = |v: Vec<f32>| Tensor::from_vec(v, (b, 1, g, g), &dev).unwrap();
    let (st, sm) = (t4([st.clone(), st].concat()), t4([sm.clone(), sm].concat()));
    let mut opt = AdamW::new(trainable_vars(&m.vars), 0.01).unwrap();
    (0..steps)
        .map(|_| {
            let logits = m.model.forward(&input, true).unwrap();
            let terms = objective(&logits, &target, &target, &st, &sm).unwrap();
            let grads = terms.total.backward().unwrap();
            opt.update(&grads, 1e-3).unwrap();
            terms.total.to_scalar().unwrap()
        })
        .collect()
}

#[test]
fn the_same_seed_reproduces_a_run_and_another_seed_does_not() {
    let a = losses_of_a_short_run(5, 4);
    assert_eq!(a, losses_of_a_short_run(5, 4), "same seed, another run");
    assert_ne!(a, losses_of_a_short_run(6, 4));
}
