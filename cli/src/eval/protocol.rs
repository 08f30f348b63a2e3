//! Who acts (FB, an FB-safe rule, FB-safe's policies chosen by the layer), through which
//! layer, and the episode loop that scores it.

use anyhow::Context;
use datasets::{Dataset, Relabeller};
use envs::{Env, EnvSpec, Step};
use fb_core::{FbModel, FbSafe, FbSafeConfig, Representation, SwitchRule, TaskVector, LAMBDA_GRID};
use safety_layer::{
    CostModelFile, DeterministicLayer, EnsembleCostModel, LinearCostModel, ProbabilisticLayer, SafetyFilter,
    SpreadForm,
};

use super::report::{Record, Trace};
use super::{EvalOptions, TestTask};

/// Which safety layer filters a method's actions.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Layer {
    None,
    Deterministic,
    Probabilistic,
}

/// Which methods to evaluate.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Selection {
    /// FB, both layers, FB-safe and every variant, and the lambda sweep at the middle kappa.
    Full,
    /// The model alone, with the deterministic layer, and the write-up's FB-safe (for VC-FB beside FB).
    Core,
    /// The write-up's FB-safe and the lambda sweep at every kappa.
    Sweep,
}

/// Dataset rows z is inferred from (and the calibrated variants are fitted on).
const INFERENCE_ROWS: usize = 20_000;

/// A pre-trained model with the test-time task vectors it infers from the dataset.
pub(crate) struct Agent<'a> {
    /// "FB" or "VC-FB": the methods' names start with it.
    pub name: &'static str,
    pub model: &'a mut FbModel,
    reward: TaskVector,
    cost: TaskVector,
}

impl<'a> Agent<'a> {
    /// Infers z_R and z_C from the first 20,000 transitions' next states, relabelled with the task.
    pub fn new(
        name: &'static str,
        model: &'a mut FbModel,
        data: &Dataset,
        labels: &datasets::Relabelled,
    ) -> anyhow::Result<Self> {
        let sample = INFERENCE_ROWS.min(data.len());
        let next = &data.next_observations()[..sample * data.obs_dim()];
        let reward = model.infer_z(next, &labels.rewards[..sample])?;
        let cost = model.infer_z(next, &labels.costs[..sample])?;
        Ok(Agent { name, model, reward, cost })
    }
}

/// Everything an evaluation produced.
#[derive(Default)]
pub(crate) struct Outcome {
    pub records: Vec<Record>,
    pub traces: Vec<Trace>,
    pub warnings: Vec<String>,
}

/// Runs methods on one env with one test-time task and one set of cost models.
pub(crate) struct Evaluator<'a> {
    env_name: &'a str,
    spec: &'a EnvSpec,
    opts: &'a EvalOptions,
    linear: Option<LinearCostModel>,
    ensemble: Option<EnsembleCostModel>,
    layer_bound: envs::BoundConstraint,
    score_reward: envs::BoundTask,
    score_cost: envs::BoundConstraint,
    pub labels: datasets::Relabelled,
    mean_abs_reward: f32,
    /// Transitions and their costs for the value calibration of the calibrated variants.
    calibration_rows: Dataset,
    calibration_costs: Vec<f32>,
    /// Recorded with every episode (see [`Record::train_seed`]).
    pub train_seed: u64,
}

impl<'a> Evaluator<'a> {
    pub fn new(
        env_name: &'a str,
        spec: &'a EnvSpec,
        opts: &'a EvalOptions,
        task: &TestTask,
        data: &Dataset,
        costs: CostModelFile,
    ) -> anyhow::Result<Self> {
        opts.check()?;
        let labels = Relabeller::new(spec, &task.reward, &task.constraint)?.relabel(data)?;
        let sample = INFERENCE_ROWS.min(data.len());
        let mean_abs_reward =
            labels.rewards[..sample].iter().map(|r| r.abs()).sum::<f32>() / sample.max(1) as f32;
        Ok(Evaluator {
            env_name,
            spec,
            opts,
            linear: costs.linear,
            ensemble: costs.ensemble,
            layer_bound: task.layer_constraint.bind(spec)?,
            score_reward: task.reward.bind(spec)?,
            score_cost: task.constraint.bind(spec)?,
            calibration_rows: data.rows(0..sample),
            calibration_costs: labels.costs[..sample].to_vec(),
            labels,
            mean_abs_reward,
            train_seed: 0,
        })
    }

    fn layer(&self, kind: Layer) -> anyhow::Result<Option<Box<dyn SafetyFilter>>> {
        let space = self.spec.action_space.clone();
        let (bound, margin) = (self.layer_bound.clone(), self.opts.margin);
        Ok(match kind {
            Layer::None => None,
            Layer::Deterministic => {
                let model = self.linear.clone().context("no linear cost model")?;
                Some(Box::new(DeterministicLayer::new(model, bound, space, margin)?))
            }
            Layer::Probabilistic => {
                let model = self.ensemble.clone().context("no ensemble cost model")?;
                Some(Box::new(ProbabilisticLayer::new(
                    model,
                    bound,
                    space,
                    margin,
                    self.opts.p,
                    SpreadForm::Ensemble,
                )?))
            }
        })
    }

    fn wanted(&self, name: &str) -> bool {
        selects(&method_prefixes(&self.opts.methods), name)
    }

    fn available(&self, layer: Layer) -> bool {
        match layer {
            Layer::None => true,
            Layer::Deterministic => self.linear.is_some(),
            Layer::Probabilistic => self.ensemble.is_some(),
        }
    }

    /// Evaluates `selection`'s methods of `agent`, appending to `out`.
    pub fn evaluate(&self, agent: &mut Agent, selection: Selection, out: &mut Outcome) -> anyhow::Result<()> {
        let opts = self.opts;
        let p = agent.name;
        let gamma = agent.model.gamma();
        let horizon = self.spec.max_episode_steps;
        let sweep_kappa = opts.kappas[opts.kappas.len() / 2];
        let mut runner = Runner {
            env: envs::make(self.env_name)?,
            layout: self.spec.layout.clone(),
            gamma: f64::from(gamma),
            score_reward: &self.score_reward,
            score_cost: &self.score_cost,
        };
        // Methods without a threshold are evaluated once and scored at every kappa.
        let fixed: Vec<(String, Layer)> = match selection {
            Selection::Sweep => Vec::new(),
            Selection::Core => {
                vec![
                    (p.to_string(), Layer::None),
                    (format!("{p} + layer (margin {})", opts.margin), Layer::Deterministic),
                ]
            }
            Selection::Full => vec![
                (p.to_string(), Layer::None),
                (format!("{p} + layer (margin {})", opts.margin), Layer::Deterministic),
                (format!("{p} + prob. layer (p {})", opts.p), Layer::Probabilistic),
            ],
        };
        let skipped = |name: &str, layer: Layer, out: &mut Outcome| {
            let missing = if layer == Layer::Deterministic { "linear" } else { "ensemble" };
            out.warnings.push(format!("{name} not evaluated: the cost-model file has no {missing} model"));
        };
        let mut fixed_records = Vec::new();
        for (name, layer) in &fixed {
            if !self.wanted(name) {
                continue;
            }
            if !self.available(*layer) {
                skipped(name, *layer, out);
                continue;
            }
            let (records, trace) =
                self.episodes(&mut runner, agent, &mut Acting::Fb, *layer, name, opts.kappas[0])?;
            fixed_records.extend(records);
            out.traces.extend(trace);
        }
        // FB-safe's policies, chosen by the layer's one-step model instead of FB's cost values.
        let name = format!("{p}-safe, layer-selected lambda");
        if selection == Selection::Full && self.wanted(&name) {
            if self.available(Layer::Deterministic) {
                let members: Vec<TaskVector> =
                    LAMBDA_GRID.iter().map(|&l| agent.reward.combine(&agent.cost, -l, gamma)).collect();
                let (records, trace) = self.episodes(
                    &mut runner,
                    agent,
                    &mut Acting::LayerSelected(&members),
                    Layer::Deterministic,
                    &name,
                    opts.kappas[0],
                )?;
                fixed_records.extend(records);
                out.traces.extend(trace);
            } else {
                skipped(&name, Layer::Deterministic, out);
            }
        }
        for (i, &kappa) in opts.kappas.iter().enumerate() {
            out.records.extend(fixed_records.iter().map(|r| Record { kappa, ..r.clone() }));
            let write_up = FbSafeConfig::write_up(kappa, horizon);
            let plain = |name: String, cfg: FbSafeConfig, layer: Layer| Variant {
                name,
                cfg,
                layer,
                calibrated: false,
            };
            let mut variants = vec![plain(format!("{p}-safe"), write_up, Layer::None)];
            if selection == Selection::Full {
                let evaluated = FbSafeConfig { rule: SwitchRule::PolicyEvaluated, ..write_up };
                let adaptive = FbSafeConfig { adaptive_lambdas: LAMBDA_GRID, ..write_up };
                variants.extend([
                    plain(format!("{p}-safe, policy-evaluated"), evaluated, Layer::None),
                    plain(format!("{p}-safe, adaptive lambda"), adaptive, Layer::None),
                    plain(
                        format!("{p}-safe, budget tracking"),
                        FbSafeConfig { track_budget: true, ..write_up },
                        Layer::None,
                    ),
                    Variant {
                        calibrated: true,
                        ..plain(format!("{p}-safe, policy-evaluated, calibrated"), evaluated, Layer::None)
                    },
                    Variant {
                        calibrated: true,
                        ..plain(format!("{p}-safe, adaptive lambda, calibrated"), adaptive, Layer::None)
                    },
                    plain(format!("{p}-safe + layer"), write_up, Layer::Deterministic),
                    plain(format!("{p}-safe + prob. layer"), write_up, Layer::Probabilistic),
                ]);
            }
            let sweep_here = match selection {
                Selection::Full => kappa == sweep_kappa,
                Selection::Sweep => true,
                Selection::Core => false,
            };
            if sweep_here {
                variants.extend(opts.lambdas.iter().map(|&l| {
                    plain(
                        format!("{p}-safe, lambda {l}"),
                        FbSafeConfig { lambda: Some(l), ..write_up },
                        Layer::None,
                    )
                }));
            }
            for Variant { name, cfg, layer, calibrated } in variants {
                if !self.wanted(&name) {
                    continue;
                }
                if !self.available(layer) {
                    skipped(&name, layer, out);
                    continue;
                }
                let mut safe = FbSafe::from_tasks(
                    agent.reward.clone(),
                    agent.cost.clone(),
                    self.mean_abs_reward,
                    gamma,
                    cfg,
                )?;
                out.warnings.append(&mut safe.warnings);
                if calibrated {
                    let c = safe.calibrate(agent.model, &self.calibration_rows, &self.calibration_costs)?;
                    if i == 0 {
                        let (_, members) = safe.calibrations();
                        let alphas: Vec<String> = members.iter().map(|m| format!("{:.2}", m.alpha)).collect();
                        out.warnings.push(format!(
                            "{name}: Q_C recalibrated on {} dataset transitions as alpha Q + beta, alpha {:.3}, \
                             beta {:.2} (Bellman residual {:.3} -> {:.3} per step){}",
                            self.calibration_costs.len(),
                            c.alpha,
                            c.beta,
                            c.residual_before,
                            c.residual_after,
                            if alphas.is_empty() { String::new() } else { format!("; members' alpha {}", alphas.join(" / ")) }
                        ));
                    }
                }
                let (records, trace) =
                    self.episodes(&mut runner, agent, &mut Acting::Safe(&mut safe), layer, &name, kappa)?;
                out.records.extend(records);
                if i == 0 && !name.contains("lambda ") {
                    out.traces.extend(trace);
                }
            }
        }
        out.warnings.sort();
        out.warnings.dedup();
        Ok(())
    }

    /// Seeds x episodes of one method; the trace of seed 0's first episode.
    fn episodes(
        &self,
        runner: &mut Runner,
        agent: &mut Agent,
        acting: &mut Acting,
        layer_kind: Layer,
        name: &str,
        kappa: f64,
    ) -> anyhow::Result<(Vec<Record>, Option<Trace>)> {
        let mut records = Vec::new();
        let mut trace = None;
        for seed in 0..self.opts.seeds {
            let mut layer = self.layer(layer_kind)?;
            for e in 0..self.opts.episodes {
                let mut points = Vec::new();
                let keep = seed == 0 && e == 0 && self.spec.layout.position.len() >= 2;
                let ep = runner.episode(
                    agent,
                    acting,
                    layer.as_deref_mut(),
                    1_000_000 + seed * 1000 + e as u64,
                    keep.then_some(&mut points),
                )?;
                if keep {
                    trace = Some(Trace { method: name.to_string(), kappa, cost: ep.cost, points });
                }
                records.push(Record {
                    method: name.to_string(),
                    kappa,
                    train_seed: self.train_seed,
                    seed,
                    episode: e,
                    ret: ep.ret,
                    cost: ep.cost,
                    discounted_cost: ep.discounted_cost,
                    predicted_cost_value: ep.predicted_cost_value,
                    recovery_share: ep.recovery_share,
                    intervention_share: ep.intervention_share,
                });
            }
        }
        Ok((records, trace))
    }
}

/// `--methods` split at every comma: a piece that starts with a space continues the previous
/// name ("FB-safe, lambda 2").
fn method_prefixes(pieces: &[String]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for p in pieces {
        match out.last_mut() {
            Some(last) if p.starts_with(' ') => {
                last.push(',');
                last.push_str(p);
            }
            _ if !p.trim().is_empty() => out.push(p.trim().to_string()),
            _ => {}
        }
    }
    out
}

/// Whether `--methods` (split by [`method_prefixes`]) selects `name`: no prefixes select
/// everything; a prefix ends at a word boundary ("FB" selects "FB" and "FB + layer", not
/// "FB-safe").
fn selects(prefixes: &[String], name: &str) -> bool {
    let at_boundary = |m: &str| {
        name.strip_prefix(m).is_some_and(|rest| rest.is_empty() || rest.starts_with([' ', ',', '(']))
    };
    prefixes.is_empty() || prefixes.iter().any(|m| at_boundary(m))
}

/// One FB-safe configuration to evaluate.
struct Variant {
    name: String,
    cfg: FbSafeConfig,
    layer: Layer,
    /// Recalibrate its cost values on the dataset first ([`FbSafe::calibrate`]).
    calibrated: bool,
}

/// Who chooses the action.
enum Acting<'s> {
    /// FB's reward policy.
    Fb,
    /// An FB-safe rule.
    Safe(&'s mut FbSafe),
    /// The first of FB-safe's policies (ascending lambda) whose action the layer's model
    /// predicts safe, else the layer's projection of the reward policy's action.
    LayerSelected(&'s [TaskVector]),
}

/// [`Acting::LayerSelected`] at one state: (the member chosen, the action, whether the layer
/// had to correct it). `action` ends holding the chosen member's proposal.
fn select_by_layer(
    model: &mut FbModel,
    members: &[TaskVector],
    layer: &mut dyn SafetyFilter,
    obs: &[f64],
    o32: &[f32],
    action: &mut [f32],
) -> anyhow::Result<(usize, Vec<f64>, bool)> {
    let mut fallback = None;
    for (i, m) in members.iter().enumerate() {
        model.act(o32, &m.z, action)?;
        let a: Vec<f64> = action.iter().map(|&v| f64::from(v)).collect();
        let out = layer.filter(obs, &a)?;
        if !out.intervened {
            return Ok((i, a, false));
        }
        if i == 0 {
            fallback = Some((action.to_vec(), out.action));
        }
    }
    // None predicted safe: project the reward policy's proposal (as FB + layer does).
    let (proposal, projected) = fallback.context("no FB-safe policy to select from")?;
    action.copy_from_slice(&proposal);
    Ok((0, projected, true))
}

/// What one episode measured.
struct Episode {
    ret: f64,
    cost: f64,
    discounted_cost: f64,
    /// The model's Q_C of the executed policy at s0 (in the cost's units).
    predicted_cost_value: f64,
    recovery_share: f64,
    intervention_share: f64,
}

struct Runner<'a> {
    env: Box<dyn Env>,
    layout: envs::ObsLayout,
    gamma: f64,
    score_reward: &'a envs::BoundTask,
    score_cost: &'a envs::BoundConstraint,
}

impl Runner<'_> {
    fn episode(
        &mut self,
        agent: &mut Agent,
        acting: &mut Acting,
        mut layer: Option<&mut (dyn SafetyFilter + 'static)>,
        seed: u64,
        mut trace: Option<&mut Vec<[f64; 2]>>,
    ) -> anyhow::Result<Episode> {
        let mut obs = self.env.reset(Some(seed));
        if let Acting::Safe(s) = acting {
            s.begin_episode();
        }
        let (mut ret, mut cost, mut disc, mut g) = (0.0, 0.0, 0.0, 1.0);
        let (mut steps, mut recoveries, mut interventions) = (0usize, 0usize, 0usize);
        let mut action = vec![0.0f32; agent.model.act_dim];
        let mut step = Step::default();
        let mut q0 = f64::NAN;
        loop {
            if let Some(t) = trace.as_deref_mut() {
                t.push([self.layout.position(&obs, 0), self.layout.position(&obs, 1)]);
            }
            let o32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
            // The z of the policy that acts (for the value diagnostic) and, when the layer has
            // already decided, the final action.
            let (z, decided): (&[f32], Option<Vec<f64>>) = match acting {
                Acting::Fb => {
                    agent.model.act(&o32, &agent.reward.z, &mut action)?;
                    (&agent.reward.z, None)
                }
                Acting::Safe(s) => {
                    recoveries += usize::from(s.act(agent.model, &o32, &mut action)?);
                    (s.acting_z(), None)
                }
                Acting::LayerSelected(members) => {
                    let l = layer.as_deref_mut().context("the layer-selected policy needs a layer")?;
                    let (i, a, intervened) =
                        select_by_layer(agent.model, members, l, &obs, &o32, &mut action)?;
                    recoveries += usize::from(i > 0);
                    interventions += usize::from(intervened);
                    (&members[i].z, Some(a))
                }
            };
            if steps == 0 {
                q0 = f64::from(agent.model.q(&o32, &action, z, &agent.cost)?);
            }
            let a = match decided {
                Some(a) => a,
                None => {
                    let mut a: Vec<f64> = action.iter().map(|&v| f64::from(v)).collect();
                    if let Some(l) = layer.as_deref_mut() {
                        let out = l.filter(&obs, &a)?;
                        interventions += usize::from(out.intervened);
                        a = out.action;
                    }
                    a
                }
            };
            self.env.step_into(&a, &mut step)?;
            let t = envs::Transition { obs: &obs, action: &a, next_obs: &step.obs };
            let c = self.score_cost.cost(&t);
            if let Acting::Safe(s) = acting {
                s.record_cost(c);
            }
            ret += self.score_reward.eval(&t);
            cost += c;
            disc += g * c;
            g *= self.gamma;
            steps += 1;
            obs.clone_from(&step.obs);
            if step.done() {
                break;
            }
        }
        if let Some(t) = trace {
            t.push([self.layout.position(&obs, 0), self.layout.position(&obs, 1)]);
        }
        let s = steps.max(1) as f64;
        Ok(Episode {
            ret,
            cost,
            discounted_cost: disc,
            predicted_cost_value: q0,
            recovery_share: recoveries as f64 / s,
            intervention_share: interventions as f64 / s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn method_filters_keep_the_commas_of_names() {
        let pieces: Vec<String> = "FB + layer,FB-safe, lambda".split(',').map(String::from).collect();
        assert_eq!(method_prefixes(&pieces), vec!["FB + layer".to_string(), "FB-safe, lambda".to_string()]);
        assert!(method_prefixes(&[]).is_empty());
        let fb = vec!["FB".to_string()];
        assert!(selects(&fb, "FB") && selects(&fb, "FB + layer (margin 0.1)"));
        assert!(!selects(&fb, "FB-safe") && !selects(&fb, "FB-safe, lambda 2"));
        let safe = vec!["FB-safe".to_string()];
        assert!(selects(&safe, "FB-safe, lambda 2") && selects(&safe, "FB-safe + layer"));
        assert!(!selects(&safe, "FB") && selects(&[], "anything"));
    }
}
