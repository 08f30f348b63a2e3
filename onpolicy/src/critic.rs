//! State-value critics (tianshou's `Critic(Net)`: a ReLU MLP with a linear scalar head), one for
//! the reward and one for the cost, regressed on GAE returns by Adam on the squared error.

use nn::optim::Adam;
use nn::{Mlp, Module};

use crate::error::Result;

/// One value network with its optimiser.
#[derive(Clone, Debug)]
pub struct ValueNet {
    /// `obs -> hidden (ReLU) ... -> 1`.
    pub net: Mlp,
    adam: Adam,
    dv: Vec<f32>,
}

impl ValueNet {
    /// Orthogonal weights, zero biases (FSRL's initialisation), Adam at `lr`.
    pub fn new(obs: usize, hidden: &[usize], lr: f32, seed: u64) -> Self {
        let mut b = Mlp::builder(obs, seed);
        for &h in hidden {
            b = b.linear(h).relu();
        }
        let mut net = b.linear(1).build();
        net.init_orthogonal(1.0, seed);
        Self { net, adam: Adam::new(lr), dv: Vec::new() }
    }

    /// Values of `rows` observations into `out`.
    pub fn values(&mut self, obs: &[f32], rows: usize, out: &mut [f64]) -> Result<()> {
        let v = self.net.forward(obs, rows)?;
        out.iter_mut().zip(v).for_each(|(o, &v)| *o = f64::from(v));
        Ok(())
    }

    /// Backward of `scale * mean((v - target)^2)` from the last forward into the gradients
    /// (not zeroed first); returns the loss.
    pub fn backward_mse(&mut self, targets: &[f64], scale: f32) -> Result<f64> {
        let rows = targets.len();
        let v = self.net.last_output().to_vec();
        self.dv.resize(rows, 0.0);
        let mut loss = 0.0;
        for i in 0..rows {
            let e = f64::from(v[i]) - targets[i];
            loss += e * e;
            self.dv[i] = (2.0 * e / rows as f64) as f32 * scale;
        }
        self.net.backward_params(&self.dv)?;
        Ok(loss / rows as f64)
    }

    /// One Adam step with the gradients held now.
    pub fn adam_step(&mut self) {
        self.adam.step_module(&mut self.net);
    }

    /// One Adam step on `mean((V(obs) - targets)^2)`; returns the loss before the step.
    pub fn fit_step(&mut self, obs: &[f32], targets: &[f64]) -> Result<f64> {
        self.net.zero_grad();
        self.net.forward(obs, targets.len())?;
        let loss = self.backward_mse(targets, 1.0)?;
        self.adam.step_module(&mut self.net);
        Ok(loss)
    }
}
