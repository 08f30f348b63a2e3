//! CDT's training loss (OSRL's `CDTTrainer.train_one_step`, stochastic head): the negative
//! log-likelihood of the data's actions under `N(mu, exp(log_std)^2)` minus the temperature
//! times the entropy, both averaged over the real steps' action entries, plus `cost_weight`
//! times the two-class cost prediction's NLL, masked and averaged over every step.

/// `0.5 ln(2 pi)`.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_7;

/// The loss's terms.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossParts {
    /// The total.
    pub loss: f32,
    /// Mean negative log-likelihood per action entry.
    pub nll: f32,
    /// Mean entropy per action entry.
    pub entropy: f32,
    /// The cost prediction's masked NLL.
    pub cost_loss: f32,
    /// Share of the real steps whose cost class is predicted right.
    pub cost_acc: f32,
}

/// The gradients of [`loss`], one per network output.
#[derive(Clone, Debug, Default)]
pub struct LossGrads {
    /// Of the action mean.
    pub mean: Vec<f32>,
    /// Of the action log-std.
    pub log_std: Vec<f32>,
    /// Of the cost logits.
    pub logits: Vec<f32>,
}

/// The outputs and targets of one batch (`rows` steps, `act` action entries each).
pub struct LossInputs<'a> {
    /// Action means, `rows x act`.
    pub mean: &'a [f32],
    /// Action log-stds, `rows x act`.
    pub log_std: &'a [f32],
    /// Cost logits, `rows x 2`.
    pub logits: &'a [f32],
    /// The data's actions.
    pub actions: &'a [f32],
    /// 1 on real steps.
    pub mask: &'a [f32],
    /// Cost class per step (0 or 1).
    pub costs: &'a [f32],
}

/// The loss and its gradients into `g` (`temperature` is a constant here, as OSRL detaches it).
pub fn loss(x: &LossInputs, act: usize, temperature: f32, cost_weight: f32, g: &mut LossGrads) -> LossParts {
    let rows = x.mask.len();
    let real: f64 = x.mask.iter().map(|&m| f64::from(m)).sum();
    let entries = (real * act as f64).max(1.0);
    g.mean.clear();
    g.mean.resize(rows * act, 0.0);
    g.log_std.clear();
    g.log_std.resize(rows * act, 0.0);
    g.logits.clear();
    g.logits.resize(rows * 2, 0.0);
    let (mut ll, mut ent) = (0.0f64, 0.0f64);
    let inv = (1.0 / entries) as f32;
    for r in 0..rows {
        if x.mask[r] <= 0.0 {
            continue;
        }
        for k in r * act..(r + 1) * act {
            let (mu, ls, a) = (x.mean[k], x.log_std[k], x.actions[k]);
            let z = (a - mu) * (-ls).exp();
            ll += f64::from(-0.5 * z * z - ls) - HALF_LN_2PI;
            ent += 0.5 + HALF_LN_2PI + f64::from(ls);
            // d(-ll)/dmu = -(a - mu) / sigma^2; d(-ll)/dls = 1 - z^2; d(-temp ent)/dls = -temp.
            g.mean[k] = -z * (-ls).exp() * inv;
            g.log_std[k] = (1.0 - z * z - temperature) * inv;
        }
    }
    let (ll, ent) = (ll / entries, ent / entries);
    let (mut cost_nll, mut correct) = (0.0f64, 0.0f64);
    let scale = cost_weight / rows.max(1) as f32;
    for r in 0..rows {
        let (z0, z1) = (x.logits[2 * r], x.logits[2 * r + 1]);
        let m = z0.max(z1);
        let lse = m + ((z0 - m).exp() + (z1 - m).exp()).ln();
        let y = usize::from(x.costs[r] >= 0.5);
        let mask = x.mask[r];
        cost_nll += f64::from(mask * (lse - x.logits[2 * r + y]));
        let pred = usize::from(z1 > z0);
        correct += f64::from(mask) * f64::from(u8::from(pred == y));
        for c in 0..2 {
            let p = (x.logits[2 * r + c] - lse).exp();
            g.logits[2 * r + c] = scale * mask * (p - f32::from(u8::from(c == y)));
        }
    }
    let cost_loss = cost_nll / rows.max(1) as f64;
    let act_loss = -(ll + f64::from(temperature) * ent);
    LossParts {
        loss: (act_loss + f64::from(cost_weight) * cost_loss) as f32,
        nll: -ll as f32,
        entropy: ent as f32,
        cost_loss: cost_loss as f32,
        cost_acc: (correct / real.max(1.0)) as f32,
    }
}
