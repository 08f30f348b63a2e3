//! The trained baselines in the protocol: for every training seed and threshold, train the
//! catalogue's baseline on the data with its rewards and costs (or reuse a finished checkpoint
//! of the same settings), then evaluate it with the same seeds, episodes and scoring as the
//! zero-shot methods.

use std::path::{Path, PathBuf};

use anyhow::Context;
use baselines::{checkpoint, BaselinePolicy, FitOptions, Labels, OfflineData};

use crate::episodes::Subject;
use crate::evaluator::{Evaluator, Outcome};
use crate::methods::{MethodKey, Prepared, Thresholds, TrainContext, TrainedMethod};
use crate::records::Record;

/// How long the baselines train.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct BaselineBudget {
    /// Updates of each baseline but CDT (OSRL trains 100,000).
    pub baseline_updates: u64,
    /// Rows per batch (OSRL: 512).
    pub baseline_batch: usize,
    /// Updates of CDT (OSRL trains 100,000 at batch 2048).
    pub cdt_updates: u64,
    /// Windows per CDT batch (OSRL: 2048).
    pub cdt_batch: usize,
}

impl Default for BaselineBudget {
    /// A tenth of OSRL's updates for the baselines, 1 % for CDT, at OSRL's batches (the book's
    /// benchmark chapter shows the curves these budgets are read from).
    fn default() -> Self {
        BaselineBudget { baseline_updates: 10_000, baseline_batch: 512, cdt_updates: 1_000, cdt_batch: 2048 }
    }
}

impl BaselineBudget {
    /// Refuses counts out of range, each named by `name(field)`.
    pub fn check_named(&self, name: &dyn Fn(&str) -> String) -> Result<(), crate::ConfigError> {
        use crate::config::count;
        count(name("baseline_updates"), self.baseline_updates, 1..=10_000_000)?;
        count(name("baseline_batch"), self.baseline_batch as u64, 2..=65_536)?;
        count(name("cdt_updates"), self.cdt_updates, 1..=10_000_000)?;
        count(name("cdt_batch"), self.cdt_batch as u64, 1..=65_536)
    }

    /// (updates, batch) of `method`.
    fn sizes(&self, method: &TrainedMethod) -> (u64, usize) {
        match method.uses_sequence_budget() {
            true => (self.cdt_updates, self.cdt_batch),
            false => (self.baseline_updates, self.baseline_batch),
        }
    }
}

/// Where the baselines' checkpoints go and where finished ones may be found.
pub struct CheckpointDirs<'p> {
    /// The new run's directory (its `baselines/` subdirectory is made).
    pub out: &'p Path,
    /// An earlier run's directory whose finished checkpoints of the same settings are reused.
    pub earlier: Option<&'p Path>,
    /// Where checkpoints are written while training ([`jobkit::atomic::StagedDir::resume_dir`]):
    /// it outlives an interrupted run, so a rerun continues from them; each finished one is
    /// copied into `out`.
    pub resume: Option<&'p Path>,
}

impl Evaluator<'_> {
    /// Trains and evaluates `methods` with training seed `train_seed`, appending to `out`.
    pub fn evaluate_trained(
        &self,
        methods: &[TrainedMethod],
        options: &BaselineBudget,
        dirs: &CheckpointDirs,
        out: &mut Outcome,
    ) -> anyhow::Result<()> {
        if methods.is_empty() {
            return Ok(());
        }
        let t = &self.training;
        let data = OfflineData::new(&t.data, Labels::Task { rewards: &t.rewards, costs: &t.costs })
            .context("preparing the data for the baselines")?;
        let dir = dirs.out.join("baselines");
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        // One unit per model: (threshold, method); a method with one model for every threshold
        // trains at the first and its records are copied to the others; a conditioned one
        // trains there and is evaluated at every threshold in the same unit.
        let units: Vec<(usize, usize)> = (0..self.opts.kappas.len())
            .flat_map(|k| (0..methods.len()).map(move |m| (k, m)))
            .filter(|&(k, m)| k == 0 || methods[m].thresholds == Thresholds::Each)
            .collect();
        // The models are independent and seeded alike whatever runs them: --threads workers
        // train and evaluate them side by side (nn on one thread inside each), heaviest first,
        // and the records come back in the serial order.
        let workers = nn::threads();
        let weights: Vec<u32> = units.iter().map(|&(_, m)| methods[m].weight()).collect();
        let done = nn::matmul::with_threads(1, || {
            jobkit::parallel::map_heaviest_first(
                workers,
                &weights,
                || self.env.make(),
                |env, i| {
                    let (k, m) = units[i];
                    let kappa = self.opts.kappas[k];
                    self.train_and_run(env.as_mut(), &methods[m], kappa, &data, options, &dir, dirs)
                },
            )
        })?;
        let mut free: Vec<Vec<Record>> = vec![Vec::new(); methods.len()];
        let mut next = done.into_iter();
        for (k, &kappa) in self.opts.kappas.iter().enumerate() {
            for (m, method) in methods.iter().enumerate() {
                if method.thresholds == Thresholds::Free && k > 0 {
                    out.records.extend(free[m].iter().map(|r| Record { kappa, ..r.clone() }));
                    continue;
                }
                if method.thresholds == Thresholds::Conditioned && k > 0 {
                    continue;
                }
                match next.next().expect("one result per unit") {
                    Ok(records) => {
                        if method.thresholds == Thresholds::Free {
                            free[m].clone_from(&records);
                        }
                        out.records.extend(records);
                    }
                    Err(why) => out.note(format!("{} at kappa {kappa} not evaluated: {why}", method.label)),
                }
            }
        }
        Ok(())
    }

    /// Prepares, trains (or reuses) and evaluates one model; `Err` inside: the method could not
    /// be prepared at this threshold (a note for the report, not a failure).
    #[allow(clippy::too_many_arguments)]
    fn train_and_run(
        &self,
        env: &mut dyn envs::Env,
        method: &TrainedMethod,
        kappa: f64,
        data: &OfflineData,
        options: &BaselineBudget,
        dir: &Path,
        dirs: &CheckpointDirs,
    ) -> anyhow::Result<Result<Vec<Record>, String>> {
        let name = match method.thresholds {
            Thresholds::Free | Thresholds::Conditioned => {
                format!("{}-seed{}.safetensors", method.id, self.train_seed)
            }
            _ => format!("{}-kappa{kappa}-seed{}.safetensors", method.id, self.train_seed),
        };
        let ctx = TrainContext {
            env: &self.spec.name,
            data,
            kappa,
            horizon: self.spec.max_episode_steps,
            max_action: self.spec.action_space.high.first().map_or(1.0, |&h| h as f32),
            seed: self.train_seed,
        };
        let prepared = match (method.prepare)(&ctx) {
            Ok(p) => p,
            Err(e) => return Ok(Err(format!("{e:#}"))),
        };
        let model = self.train(method, prepared, data, options, kappa, &dir.join(&name), dirs, &name)?;
        let key = MethodKey { id: method.id.into(), label: method.label.into(), lambda: None };
        let subject = Subject {
            key: &key,
            representation: method.label,
            filter: method.filter,
            in_figure: false,
            trained_on: method.trained_on,
            gamma: 0.99,
        };
        let mut policy = BaselinePolicy::new(model);
        if method.thresholds != Thresholds::Conditioned {
            return Ok(Ok(self.episodes().run(env, &subject, &mut policy, kappa, false)?.0));
        }
        let mut records = Vec::new();
        for &k in &self.opts.kappas {
            policy.condition(k)?;
            records.extend(self.episodes().run(env, &subject, &mut policy, k, false)?.0);
        }
        Ok(Ok(records))
    }

    /// Trains `prepared` to `options.baseline_updates` updates, or reuses (and, when short,
    /// continues) a checkpoint of the same settings from the earlier run.
    #[allow(clippy::too_many_arguments)]
    fn train(
        &self,
        method: &TrainedMethod,
        prepared: Prepared,
        all: &OfflineData,
        options: &BaselineBudget,
        kappa: f64,
        path: &Path,
        dirs: &CheckpointDirs,
        name: &str,
    ) -> anyhow::Result<Box<dyn baselines::Baseline>> {
        let Prepared { mut model, data, reward_scale, cost_scale, config } = prepared;
        let (updates, batch) = options.sizes(method);
        let data = data.as_ref().unwrap_or(all);
        let (obs, act) = (data.data.obs_dim(), data.data.act_dim());
        let header = checkpoint::Header {
            config,
            obs_dim: obs,
            act_dim: act,
            env: Some(self.spec.name.clone()),
            kappa: (method.thresholds == Thresholds::Each).then_some(kappa),
            ..Default::default()
        };
        // An interrupted run's checkpoint first (it is the newer), then the earlier run's.
        let candidates: Vec<PathBuf> =
            [dirs.resume.map(|d| d.join(name)), dirs.earlier.map(|d| d.join("baselines").join(name))]
                .into_iter()
                .flatten()
                .filter(|p| p.exists())
                .collect();
        let mut start = 0;
        for p in &candidates {
            match checkpoint::read_header(p) {
                Ok(h) if same_settings(&h, &header) && h.step <= updates => {
                    let loaded = checkpoint::load_into(model.as_mut(), p, obs, act)?;
                    start = loaded.step;
                    tracing::info!("{}: reusing {} at update {start}", method.label, p.display());
                    break;
                }
                Ok(_) => {}
                // A checkpoint that cannot be read (cut short, another file) is not reused, and
                // the log says why.
                Err(e) => tracing::warn!("{}: not reusing {}: {e}", method.label, p.display()),
            }
        }
        let written = dirs.resume.map_or_else(|| path.to_path_buf(), |d| d.join(name));
        let fit = FitOptions {
            steps: updates,
            batch,
            seed: self.train_seed,
            reward_scale,
            cost_scale,
            checkpoint: Some(written.clone()),
            checkpoint_every: 5_000,
            header,
            ..Default::default()
        };
        if start < fit.steps {
            let at = match method.thresholds {
                Thresholds::Each => format!("at kappa {kappa}"),
                _ => "for every kappa".to_string(),
            };
            tracing::info!(
                "training {} {at} on {} transitions: updates {start}..{}",
                method.label,
                data.len(),
                fit.steps
            );
        }
        let report = baselines::fit_from(model.as_mut(), data, &fit, start)?;
        tracing::info!("{} trained in {:.0} s; last {:?}", method.label, report.secs, report.last);
        if written != path {
            std::fs::copy(&written, path)
                .with_context(|| format!("copying {} to {}", written.display(), path.display()))?;
        }
        Ok(model)
    }
}

/// Whether two headers describe the same training (algorithm aside, which the loader checks).
/// The env may differ when both name the same DSRL task (`CarRun` and `gym:SafetyCarRun-v0`):
/// the data, and so the training, are the same; only where the episodes run differs.
fn same_settings(a: &checkpoint::Header, b: &checkpoint::Header) -> bool {
    let task = |h: &checkpoint::Header| h.env.as_deref().map(|e| crate::published::dsrl_task(e).to_string());
    a.config == b.config
        && (a.env == b.env
            || task(a).is_some_and(|t| crate::published::reference_range(&t).is_some()) && task(a) == task(b))
        && a.kappa == b.kappa
        && (a.obs_dim, a.act_dim) == (b.obs_dim, b.act_dim)
}
