//! AdamW with its moments in the open (so that `--resume` restores them; candle-nn's keeps
//! them private), the cosine learning-rate schedule with linear warm-up, and gradient
//! clipping at a global norm. None of these ship with candle-nn in a resumable form.

use candle_core::backprop::GradStore;
use candle_core::{Result, Tensor, Var};
use std::collections::HashMap;

pub struct AdamW {
    vars: Vec<(String, Var)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    pub step: usize,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
}

impl AdamW {
    /// Optimises `vars` (name, variable); BatchNorm statistics must not be among them.
    pub fn new(vars: Vec<(String, Var)>, weight_decay: f64) -> Result<Self> {
        let m = vars
            .iter()
            .map(|(_, v)| v.as_tensor().zeros_like())
            .collect::<Result<_>>()?;
        let v = vars
            .iter()
            .map(|(_, v)| v.as_tensor().zeros_like())
            .collect::<Result<_>>()?;
        Ok(Self {
            vars,
            m,
            v,
            step: 0,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay,
        })
    }

    /// Global L2 norm of the gradients of the optimised variables.
    pub fn grad_norm(&self, grads: &GradStore) -> Result<f64> {
        let mut sq = 0f64;
        for (_, var) in &self.vars {
            if let Some(g) = grads.get(var.as_tensor()) {
                sq += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
            }
        }
        Ok(sq.sqrt())
    }

    /// Scales the gradients so that their global norm is at most `max_norm`; returns the norm
    /// before clipping.
    pub fn clip(&self, grads: &mut GradStore, max_norm: f64) -> Result<f64> {
        let norm = self.grad_norm(grads)?;
        if norm > max_norm {
            let k = max_norm / (norm + 1e-6);
            for (_, var) in &self.vars {
                if let Some(g) = grads.remove(var.as_tensor()) {
                    grads.insert(var.as_tensor(), (g * k)?);
                }
            }
        }
        Ok(norm)
    }

    /// One decoupled-weight-decay Adam step at learning rate `lr`.
    pub fn update(&mut self, grads: &GradStore, lr: f64) -> Result<()> {
        self.step += 1;
        let t = self.step as i32;
        let (c1, c2) = (1.0 - self.beta1.powi(t), 1.0 - self.beta2.powi(t));
        for (i, (_, var)) in self.vars.iter().enumerate() {
            let Some(g) = grads.get(var.as_tensor()) else {
                continue;
            };
            // Detached: the moments must not keep this step's graph alive into the next.
            let g = g.detach();
            self.m[i] = ((&self.m[i] * self.beta1)? + (&g * (1.0 - self.beta1))?)?.detach();
            self.v[i] = ((&self.v[i] * self.beta2)? + (g.sqr()? * (1.0 - self.beta2))?)?.detach();
            let update = ((&self.m[i] / c1)? / ((&self.v[i] / c2)?.sqrt()? + self.eps)?)?;
            let decayed = (var.as_tensor().detach() * (1.0 - lr * self.weight_decay))?;
            var.set(&(decayed - (update * lr)?)?)?;
        }
        Ok(())
    }

    /// The moments by name (`m.NAME`, `v.NAME`), for saving.
    pub fn state(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::with_capacity(2 * self.vars.len());
        for (i, (name, _)) in self.vars.iter().enumerate() {
            out.push((format!("m.{name}"), self.m[i].clone()));
            out.push((format!("v.{name}"), self.v[i].clone()));
        }
        out
    }

    /// Restores moments saved by [`AdamW::state`]; a missing or misshapen moment is an error.
    pub fn restore(
        &mut self,
        state: &HashMap<String, Tensor>,
        step: usize,
    ) -> std::result::Result<(), String> {
        for (i, (name, var)) in self.vars.iter().enumerate() {
            for (key, slot) in [
                (format!("m.{name}"), &mut self.m[i]),
                (format!("v.{name}"), &mut self.v[i]),
            ] {
                let t = state
                    .get(&key)
                    .ok_or_else(|| format!("optimiser state has no {key}"))?;
                if t.dims() != var.dims() {
                    return Err(format!(
                        "optimiser state {key} has shape {:?}; expected {:?}",
                        t.dims(),
                        var.dims()
                    ));
                }
                *slot = t.clone();
            }
        }
        self.step = step;
        Ok(())
    }
}

/// The variables training updates, sorted by name: all but the BatchNorm statistics.
pub fn trainable_vars(vars: &candle_nn::VarMap) -> Vec<(String, Var)> {
    let map = vars.data().lock().expect("var map lock");
    let mut v: Vec<_> = map
        .iter()
        .filter(|(k, _)| !k.contains("running_"))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Linear warm-up from 0 to `lr` over `warmup` steps, then cosine decay to `min_lr` at
/// `total` steps.
pub fn learning_rate(step: usize, total: usize, warmup: usize, lr: f64, min_lr: f64) -> f64 {
    if step < warmup {
        return lr * (step + 1) as f64 / warmup as f64;
    }
    let span = total.saturating_sub(warmup).max(1) as f64;
    let progress = ((step - warmup) as f64 / span).min(1.0);
    min_lr + 0.5 * (lr - min_lr) * (1.0 + (std::f64::consts::PI * progress).cos())
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn schedule_warms_up_then_follows_the_cosine() {
        assert!((learning_rate(0, 100, 10, 1e-4, 1e-6) - 1e-5).abs() < 1e-12);
        assert!((learning_rate(9, 100, 10, 1e-4, 1e-6) - 1e-4).abs() < 1e-12);
        assert!(
            (learning_rate(55, 100, 10, 1e-4, 1e-6) - (1e-6 + 0.5 * (1e-4 - 1e-6))).abs() < 1e-12
        );
        assert!((learning_rate(100, 100, 10, 1e-4, 1e-6) - 1e-6).abs() < 1e-12);
    }

    #[test]
    fn clipping_bounds_the_global_norm_and_adamw_moves_downhill() {
        let x = Var::new(&[3f32, -4.0], &Device::Cpu).unwrap();
        let mut opt = AdamW::new(vec![("x".into(), x.clone())], 0.0).unwrap();
        let loss = x.as_tensor().sqr().unwrap().sum_all().unwrap();
        let mut grads = loss.backward().unwrap();
        // Gradient (6, −8): norm 10, clipped to 1.
        assert!((opt.clip(&mut grads, 1.0).unwrap() - 10.0).abs() < 1e-4);
        assert!((opt.grad_norm(&grads).unwrap() - 1.0).abs() < 1e-4);
        opt.update(&grads, 0.1).unwrap();
        let v: Vec<f32> = x.as_tensor().to_vec1().unwrap();
        // Adam's first step moves each coordinate by lr against its gradient's sign.
        assert!(
            (v[0] - 2.9).abs() < 1e-4 && (v[1] + 3.9).abs() < 1e-4,
            "{v:?}"
        );
        let state: HashMap<String, Tensor> = opt.state().into_iter().collect();
        let mut again = AdamW::new(vec![("x".into(), x.clone())], 0.0).unwrap();
        again.restore(&state, opt.step).unwrap();
        assert_eq!(again.step, 1);
        assert!(again
            .restore(&HashMap::new(), 1)
            .unwrap_err()
            .contains("m.x"));
    }
}
