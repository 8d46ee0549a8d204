//! Adam whose state is saved with a checkpoint, so a resumed run takes the
//! steps an uninterrupted one would have taken.
//!
//! The update is candle's `AdamW` without weight decay, the same operations
//! in the same order (the first and second moment estimates with bias
//! correction). Two things differ: the variables are kept in name order, so
//! a gradient norm sums them in the same order in every process (a `VarMap`
//! hands them out in hash order), and the moments and the step count can be
//! taken out and put back ([`AdamState`], saved by [`super::state`]).

use candle_core::{backprop::GradStore, DType, Device, Result, Tensor, Var};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPS: f64 = 1e-8;

struct Slot {
    name: String,
    var: Var,
    first_moment: Var,
    second_moment: Var,
}

pub struct Adam {
    slots: Vec<Slot>,
    step_t: usize,
    lr: f64,
}

impl Adam {
    /// Over every variable of `varmap`, in name order.
    pub fn new(varmap: &VarMap, lr: f64) -> Result<Self> {
        let mut named: Vec<(String, Var)> = varmap
            .data()
            .lock()
            .expect("the var map's lock")
            .iter()
            .filter(|(_, v)| v.dtype().is_float())
            .map(|(n, v)| (n.clone(), v.clone()))
            .collect();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let slots = named
            .into_iter()
            .map(|(name, var)| {
                let zeros = || Var::zeros(var.shape(), var.dtype(), var.device());
                Ok(Slot {
                    first_moment: zeros()?,
                    second_moment: zeros()?,
                    name,
                    var,
                })
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            slots,
            step_t: 0,
            lr,
        })
    }

    /// The variables, in name order.
    pub fn vars(&self) -> impl Iterator<Item = &Var> {
        self.slots.iter().map(|s| &s.var)
    }

    pub fn learning_rate(&self) -> f64 {
        self.lr
    }

    pub fn set_learning_rate(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// Steps taken so far.
    pub fn steps(&self) -> usize {
        self.step_t
    }

    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.step_t += 1;
        let lr = self.lr;
        let scale_m = 1f64 / (1f64 - BETA1.powi(self.step_t as i32));
        let scale_v = 1f64 / (1f64 - BETA2.powi(self.step_t as i32));
        for s in &self.slots {
            let Some(g) = grads.get(&s.var) else {
                continue;
            };
            let next_m = ((s.first_moment.as_tensor() * BETA1)? + (g * (1.0 - BETA1))?)?;
            let next_v = ((s.second_moment.as_tensor() * BETA2)? + (g.sqr()? * (1.0 - BETA2))?)?;
            let m_hat = (&next_m * scale_m)?;
            let v_hat = (&next_v * scale_v)?;
            let adjusted = (m_hat / (v_hat.sqrt()? + EPS)?)?;
            let next_theta = (s.var.as_tensor() - (adjusted * lr)?)?;
            s.first_moment.set(&next_m)?;
            s.second_moment.set(&next_v)?;
            s.var.set(&next_theta)?;
        }
        Ok(())
    }

    /// The moments and the step count, to be saved with a checkpoint.
    pub fn state(&self) -> Result<AdamState> {
        let moments = self
            .slots
            .iter()
            .map(|s| {
                let flat = |v: &Var| v.as_tensor().to_dtype(DType::F32)?.flatten_all()?.to_vec1();
                Ok(Moments {
                    name: s.name.clone(),
                    shape: s.var.dims().to_vec(),
                    first: flat(&s.first_moment)?,
                    second: flat(&s.second_moment)?,
                })
            })
            .collect::<Result<_>>()?;
        Ok(AdamState {
            steps: self.step_t,
            moments,
        })
    }

    /// Takes a state [`Adam::state`] gave, of an optimiser over the same
    /// variables (names and shapes); nothing is changed otherwise.
    pub fn restore(&mut self, state: &AdamState) -> Result<()> {
        let names: Vec<&str> = self.slots.iter().map(|s| s.name.as_str()).collect();
        let theirs: Vec<&str> = state.moments.iter().map(|m| m.name.as_str()).collect();
        if names != theirs {
            return Err(candle_core::Error::Msg(format!(
                "the saved optimiser state is of another network ({} variables, this one has {})",
                theirs.len(),
                names.len()
            )));
        }
        let mut tensors = Vec::with_capacity(self.slots.len());
        for (s, m) in self.slots.iter().zip(&state.moments) {
            if m.shape != s.var.dims() {
                return Err(candle_core::Error::Msg(format!(
                    "the saved optimiser state has {} as {:?}, the network {:?}",
                    m.name,
                    m.shape,
                    s.var.dims()
                )));
            }
            let t = |v: &[f32]| {
                Tensor::from_slice(v, m.shape.as_slice(), &Device::Cpu)?.to_dtype(s.var.dtype())
            };
            tensors.push((t(&m.first)?, t(&m.second)?));
        }
        for (s, (m, v)) in self.slots.iter().zip(tensors) {
            s.first_moment.set(&m)?;
            s.second_moment.set(&v)?;
        }
        self.step_t = state.steps;
        Ok(())
    }
}

/// [`Adam`]'s state, in its variables' name order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdamState {
    pub steps: usize,
    pub moments: Vec<Moments>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Moments {
    pub name: String,
    pub shape: Vec<usize>,
    pub first: Vec<f32>,
    pub second: Vec<f32>,
}

#[cfg(test)]
mod tests {
    use candle_core::{DType, Device, Tensor};
    use candle_nn::{Optimizer, VarBuilder, VarMap};

    use super::Adam;

    fn quadratic_loss(varmap: &VarMap) -> Tensor {
        let vars = varmap.all_vars();
        let mut loss = Tensor::zeros((), DType::F32, &Device::Cpu).unwrap();
        for v in vars {
            let target = (v.as_tensor().ones_like().unwrap() * 0.7).unwrap();
            let d = (v.as_tensor() - target).unwrap();
            loss = (loss + d.sqr().unwrap().sum_all().unwrap()).unwrap();
        }
        loss
    }

    fn two_vars() -> VarMap {
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        vb.get_with_hints((3, 2), "b.w", candle_nn::Init::Const(0.1))
            .unwrap();
        vb.get_with_hints(4, "a.w", candle_nn::Init::Const(-0.3))
            .unwrap();
        varmap
    }

    fn values(varmap: &VarMap) -> Vec<Vec<f32>> {
        let data = varmap.data().lock().unwrap();
        let mut names: Vec<&String> = data.keys().collect();
        names.sort();
        names
            .iter()
            .map(|n| {
                data[*n]
                    .as_tensor()
                    .flatten_all()
                    .unwrap()
                    .to_vec1()
                    .unwrap()
            })
            .collect()
    }

    /// The same update as candle's AdamW without weight decay, to the bit.
    #[test]
    fn it_takes_the_steps_of_candles_adamw() {
        let (ours, theirs) = (two_vars(), two_vars());
        let mut a = Adam::new(&ours, 0.05).unwrap();
        let mut b = candle_nn::AdamW::new(
            theirs.all_vars(),
            candle_nn::ParamsAdamW {
                lr: 0.05,
                weight_decay: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        for _ in 0..20 {
            a.step(&quadratic_loss(&ours).backward().unwrap()).unwrap();
            b.step(&quadratic_loss(&theirs).backward().unwrap())
                .unwrap();
        }
        assert_eq!(values(&ours), values(&theirs));
        assert_ne!(values(&ours), values(&two_vars()), "it moved");
    }

    /// Ten steps, or five, the state taken out, put into a fresh optimiser
    /// and five more: the same variables to the bit.
    #[test]
    fn a_restored_state_goes_on_as_if_never_stopped() {
        let straight = two_vars();
        let mut a = Adam::new(&straight, 0.05).unwrap();
        for _ in 0..10 {
            a.step(&quadratic_loss(&straight).backward().unwrap())
                .unwrap();
        }
        let split = two_vars();
        let mut b = Adam::new(&split, 0.05).unwrap();
        for _ in 0..5 {
            b.step(&quadratic_loss(&split).backward().unwrap()).unwrap();
        }
        let state = b.state().unwrap();
        let mut c = Adam::new(&split, 0.05).unwrap();
        c.restore(&state).unwrap();
        assert_eq!(c.steps(), 5);
        for _ in 0..5 {
            c.step(&quadratic_loss(&split).backward().unwrap()).unwrap();
        }
        assert_eq!(values(&straight), values(&split));

        // Another network's state is refused whole.
        let other = VarMap::new();
        VarBuilder::from_varmap(&other, DType::F32, &Device::Cpu)
            .get_with_hints(4, "a.w", candle_nn::Init::Const(0.0))
            .unwrap();
        let mut d = Adam::new(&other, 0.05).unwrap();
        let err = d.restore(&state).unwrap_err().to_string();
        assert!(err.contains("another network"), "{err}");
        assert_eq!(d.steps(), 0);
    }
}
