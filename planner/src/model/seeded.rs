//! Seeded randomness for training: a fresh model's weights and the attention dropout masks
//! drawn from the run's seed, so that the same command gives the same run. candle cannot
//! seed its CPU generator (`Device::set_seed` refuses), so both are drawn here.
//!
//! Each variable comes from its own generator, seeded by the run's seed and the variable's
//! name: the weights do not depend on the order in which layers are built. Dropout masks
//! take their seeds from one counter per process, started from the run's seed
//! ([`seed_dropout`]) and advanced once per masked attention call, in the (sequential)
//! order of the forward passes.

use candle_core::{DType, Device, Result, Shape, Tensor, Var};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};
use std::sync::atomic::{AtomicU64, Ordering};

/// A `VarBuilder` that creates missing variables in `vars`, drawn from `seed`.
pub fn var_builder(vars: &VarMap, seed: u64, device: &Device) -> VarBuilder<'static> {
    VarBuilder::from_backend(
        Box::new(Seeded {
            vars: vars.clone(),
            seed,
        }),
        DType::F32,
        device.clone(),
    )
}

/// `VarMap`'s behaviour (an existing variable is returned, a missing one created and kept)
/// with seeded draws.
struct Seeded {
    vars: VarMap,
    seed: u64,
}

impl SimpleBackend for Seeded {
    fn get(&self, s: Shape, name: &str, h: Init, dtype: DType, dev: &Device) -> Result<Tensor> {
        let mut data = self.vars.data().lock().expect("var map lock");
        if let Some(v) = data.get(name) {
            if v.shape() != &s {
                candle_core::bail!("shape mismatch on {name}: {s:?} <> {:?}", v.shape())
            }
            return Ok(v.as_tensor().clone());
        }
        let values = draw(&s, h, &mut generator(self.seed, name))?;
        let var = Var::from_tensor(&Tensor::from_vec(values, s, dev)?.to_dtype(dtype)?)?;
        let t = var.as_tensor().clone();
        data.insert(name.to_string(), var);
        Ok(t)
    }

    fn get_unchecked(&self, name: &str, _: DType, _: &Device) -> Result<Tensor> {
        candle_core::bail!("{name}: a seeded initialisation needs the variable's shape")
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.vars
            .data()
            .lock()
            .expect("var map lock")
            .contains_key(name)
    }
}

/// The generator of variable `name` under `seed` (FNV-1a of the name, mixed with the seed).
fn generator(seed: u64, name: &str) -> ChaCha8Rng {
    let h = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    });
    ChaCha8Rng::seed_from_u64(seed ^ h.rotate_left(17))
}

/// `shape`'s values under `init`, as candle's `Init::var` defines them.
fn draw(shape: &Shape, init: Init, rng: &mut impl Rng) -> Result<Vec<f32>> {
    let n = shape.elem_count();
    let normal = |mean: f64, std: f64, rng: &mut dyn rand::RngCore| -> Result<Vec<f32>> {
        let d = Normal::new(mean, std).map_err(|e| candle_core::Error::Msg(e.to_string()))?;
        Ok((0..n).map(|_| d.sample(rng) as f32).collect())
    };
    let uniform = |lo: f64, up: f64, rng: &mut dyn rand::RngCore| -> Result<Vec<f32>> {
        let d = Uniform::new(lo, up).map_err(|e| candle_core::Error::Msg(e.to_string()))?;
        Ok((0..n).map(|_| d.sample(rng) as f32).collect())
    };
    match init {
        Init::Const(c) => Ok(vec![c as f32; n]),
        Init::Randn { mean, stdev } => normal(mean, stdev, rng),
        Init::Uniform { lo, up } => uniform(lo, up, rng),
        Init::Kaiming {
            dist,
            fan,
            non_linearity,
        } => {
            let std = non_linearity.gain() / (fan.for_shape(shape) as f64).sqrt();
            match dist {
                candle_nn::init::NormalOrUniform::Normal => normal(0.0, std, rng),
                candle_nn::init::NormalOrUniform::Uniform => {
                    let bound = 3f64.sqrt() * std;
                    uniform(-bound, bound, rng)
                }
            }
        }
    }
}

static DROPOUT: AtomicU64 = AtomicU64::new(0);

/// Starts this process's dropout seeds from `seed` (a training run calls it once).
pub fn seed_dropout(seed: u64) {
    DROPOUT.store(seed, Ordering::Relaxed);
}

/// The seed of the next dropout mask (SplitMix64 of the counter).
pub fn next_dropout_seed() -> u64 {
    let mut z = DROPOUT
        .fetch_add(0x9E37_79B9_7F4A_7C15, Ordering::Relaxed)
        .wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn weights(seed: u64) -> Vec<f32> {
        let vars = VarMap::new();
        let vb = var_builder(&vars, seed, &Device::Cpu);
        let w = vb
            .get_with_hints(
                (8, 4),
                "layer.weight",
                candle_nn::init::DEFAULT_KAIMING_NORMAL,
            )
            .unwrap();
        assert!(
            vb.get_with_hints((8, 4), "layer.weight", Init::Const(0.0))
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap()
                == w.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            "an existing variable is returned as it is"
        );
        w.flatten_all().unwrap().to_vec1().unwrap()
    }

    #[test]
    fn the_same_seed_draws_the_same_weights_and_another_seed_others() {
        let (a, b, c) = (weights(3), weights(3), weights(4));
        assert_eq!(a, b);
        assert_ne!(a, c);
        // Kaiming normal on a fan-in of 4: standard deviation 1/2.
        let std = (a.iter().map(|x| x * x).sum::<f32>() / a.len() as f32).sqrt();
        assert!((0.25..1.0).contains(&std), "{std}");
    }
}
