//! `fbsafe collect --behaviour dsrl`: a DSRL-style dataset made by DSRL's own recipe. A
//! TRPO-Lagrangian agent (FSRL's, `onpolicy`) trains online under DSRL's ramped cost limit;
//! every finished training and test episode goes through FSRL's trajectory buffer; the buffer's
//! episodes then pass DSRL's grid filter (`process_dataset.py`: 60 x 50 cells, a cap per cell,
//! the task's maximum episode cost) and, optionally, the density filter of `pre_process_data`.
//! The training run's buffer and curve are cached so that filters can be changed without
//! training again, and other runs' caches can be merged into the file (`--merge-caches`).

mod cache;
mod figures;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use datasets::filter::{density_filter, grid_filter, EpisodePoint, PlaneGrid, TrajectoryBuffer};
use datasets::Dataset;
use envs::dsrl::OnlineRecipe;
use onpolicy::{Algorithm, CostSchedule, EpochRecord, TrainConfig};
use serde::{Deserialize, Serialize};

use cache::{CacheKey, CacheMeta, Merged};

/// The flags of the DSRL recipe (used with `--behaviour dsrl`).
#[derive(clap::Args, Debug, Clone, Serialize, Deserialize)]
pub struct DsrlArgs {
    /// Online agent: trpo-lag (DSRL's) or ppo-lag.
    #[arg(long, default_value = "trpo-lag")]
    pub(crate) algorithm: String,
    /// Training epochs (default DSRL's for the task: 1000; DroneCircle and AntRun 2600,
    /// AntCircle 5400).
    #[arg(long)]
    pub(crate) epochs: Option<usize>,
    /// Env steps per epoch (DSRL: 10,000).
    #[arg(long, default_value_t = 10_000)]
    pub(crate) steps_per_epoch: usize,
    /// Cost limit: START,END of DSRL's ramp, or one value for a fixed limit (default the task's:
    /// 5,100; BallCircle, AntRun, AntCircle 5,200; DroneRun 100,5; DroneCircle 5,150).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub(crate) cost_limits: Option<Vec<f64>>,
    /// The ramp's first and last epoch (default: DSRL's for the task, scaled to --epochs: 100,
    /// 900 of 1000; DroneRun 50, 800 of 1000; DroneCircle 500, 2500 of 2600).
    #[arg(long, value_delimiter = ',')]
    pub(crate) ramp_epochs: Option<Vec<usize>>,
    /// Trajectory buffer size (FSRL `max_trajectory`; default per task, 1500 / BallCircle 1000).
    #[arg(long)]
    pub(crate) buffer: Option<usize>,
    /// Episodes above this cost are cut (default: DSRL's max episode cost of the task).
    #[arg(long)]
    pub(crate) max_cost: Option<f64>,
    /// Most episodes kept per cell of the 60 x 50 cost-reward grid (process_dataset's --npb).
    #[arg(long, default_value_t = 1000)]
    pub(crate) max_per_bin: usize,
    /// DSRL's density filter: cells of the 10 x 50 grid with at most MIN episodes are dropped,
    /// the others capped at MAX, as MAX,MIN (DSRL's CarCircle density 0.5: 5,2). Off by default.
    #[arg(long, value_delimiter = ',')]
    pub(crate) density: Option<Vec<usize>>,
    /// Transitions from the exploratory mixture appended, as a fraction of the DSRL set's size.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) explore_fraction: f64,
    /// Instead of DSRL's ramp, N agents trained from scratch at fixed limits spread evenly from
    /// START to END of --cost-limits, --epochs / N epochs each, into one buffer (not DSRL's
    /// recipe: an option for the high-cost corner a ramped agent does not reach). 0: the ramp.
    #[arg(long, default_value_t = 0)]
    pub(crate) limit_sweep: usize,
    /// Cache of the training run (buffer and curve); reused when it matches, written otherwise.
    #[arg(long)]
    pub(crate) cache: Option<PathBuf>,
    /// Caches of other training runs of the same env (their --cache directories, any settings)
    /// whose buffers join this run's before the filters: e.g. a limit sweep's high-reward
    /// episodes beside the ramp's cautious ones (not DSRL's recipe).
    #[arg(long, value_delimiter = ',')]
    pub(crate) merge_caches: Vec<PathBuf>,
    /// FSRL's collector quirk, as in DSRL's own files: each episode of a collection but the first
    /// starts, in the agent's input and in the file, from the previous episode's final state.
    #[arg(long)]
    #[serde(default)]
    pub(crate) fsrl_stale_first_obs: bool,
}

/// The training configuration the flags ask for, checked.
fn config(env: &str, a: &DsrlArgs, seed: u64) -> anyhow::Result<TrainConfig> {
    let algorithm = Algorithm::parse(&a.algorithm).context("--algorithm")?;
    let task = OnlineRecipe::of(env);
    let epochs = a.epochs.unwrap_or(task.epochs);
    if epochs == 0 {
        bail!("--epochs 0: at least 1");
    }
    let mut cfg = TrainConfig {
        algorithm,
        epochs,
        steps_per_epoch: a.steps_per_epoch,
        seed,
        stale_first_obs: a.fsrl_stale_first_obs,
        ..TrainConfig::dsrl(env)
    };
    if algorithm == Algorithm::PpoLag {
        let ppo = TrainConfig::fixed(algorithm, 0.0);
        cfg.target_kl = ppo.target_kl;
    }
    let limits = a.cost_limits.clone().unwrap_or_else(|| match cfg.schedule {
        CostSchedule::Linear { start, end, .. } => vec![start, end],
        CostSchedule::Fixed(v) => vec![v],
    });
    if limits.is_empty() || limits.len() > 2 || limits.iter().any(|v| !v.is_finite() || *v < 0.0) {
        bail!("--cost-limits {limits:?}: one fixed limit or START,END, each finite and >= 0");
    }
    cfg.schedule = if let [v] = limits[..] {
        CostSchedule::Fixed(v)
    } else {
        let (s0, e0) = task.ramp_for(epochs);
        let ramp = a.ramp_epochs.clone().unwrap_or_else(|| vec![s0, e0]);
        let [s, e] = ramp[..] else { bail!("--ramp-epochs {ramp:?}: two epochs, START,END") };
        if e <= s || e > epochs {
            bail!("--ramp-epochs {s},{e}: START < END <= --epochs ({epochs})");
        }
        CostSchedule::Linear { start: limits[0], end: limits[1], epoch_start: s, epoch_end: e }
    };
    cfg.check().map_err(anyhow::Error::msg)?;
    Ok(cfg)
}

/// The training runs: DSRL's one ramped run, or `sweep` runs at fixed limits.
fn runs(cfg: &TrainConfig, sweep: usize) -> Vec<TrainConfig> {
    let (start, end) = match cfg.schedule {
        CostSchedule::Linear { start, end, .. } => (start, end),
        CostSchedule::Fixed(v) => (v, v),
    };
    if sweep == 0 {
        return vec![cfg.clone()];
    }
    (0..sweep)
        .map(|i| {
            let t = if sweep > 1 { i as f64 / (sweep - 1) as f64 } else { 0.0 };
            TrainConfig {
                epochs: (cfg.epochs / sweep).max(1),
                schedule: CostSchedule::Fixed(start + t * (end - start)),
                seed: cfg.seed + i as u64,
                ..cfg.clone()
            }
        })
        .collect()
}

/// Trains each run in turn, every finished episode offered to `buf`; one curve, its epochs and
/// env steps counted on across runs.
fn train_runs(
    make: &dyn Fn() -> envs::Result<Box<dyn envs::Env>>,
    runs: &[TrainConfig],
    buf: &mut TrajectoryBuffer,
) -> anyhow::Result<Vec<EpochRecord>> {
    let total: usize = runs.iter().map(|c| c.epochs).sum();
    let mut progress = jobkit::progress::Progress::new("epochs of the behaviour agent", total as u64);
    let mut curve: Vec<EpochRecord> = Vec::with_capacity(total);
    for cfg in runs {
        let (epoch0, steps0) = curve.last().map_or((0, 0), |r| (r.epoch, r.env_steps));
        let mut sink = |ep: Dataset| {
            buf.offer(ep);
        };
        let mut on_epoch = |r: &EpochRecord| {
            let status =
                format!("limit {:.0}, reward {:.0}, cost {:.1}", r.cost_limit, r.train_reward, r.train_cost);
            progress.update((epoch0 + r.epoch) as u64, status);
            true
        };
        let trained =
            onpolicy::train(make, cfg, onpolicy::Hooks { episodes: Some(&mut sink), epoch: &mut on_epoch })?;
        curve.extend(trained.curve.into_iter().map(|r| EpochRecord {
            epoch: epoch0 + r.epoch,
            env_steps: steps0 + r.env_steps,
            ..r
        }));
    }
    Ok(curve)
}

/// The DSRL recipe end to end (see the module docs).
pub fn run(args: &crate::collect::CollectArgs, a: &DsrlArgs) -> anyhow::Result<()> {
    let env_name = args.env.as_str();
    let cfg = config(env_name, a, args.seed)?;
    let recipe = envs::dsrl::DatasetRecipe::of(env_name);
    let (published, max_cost) = (recipe.trajectories, a.max_cost.unwrap_or(recipe.max_cost));
    let buffer = a.buffer.unwrap_or(recipe.buffer);
    crate::checks::count("--buffer", buffer as u64, 1..=1_000_000)?;
    crate::checks::count("--max-per-bin", a.max_per_bin as u64, 1..=1_000_000)?;
    crate::checks::count("--limit-sweep", a.limit_sweep as u64, 0..=1000)?;
    if let Some(dir) = &a.cache {
        crate::checks::output_dir("--cache", dir)?;
    }
    if !(max_cost.is_finite() && max_cost >= 0.0) {
        bail!("--max-cost {max_cost}: a finite cost >= 0");
    }
    if !(0.0..=10.0).contains(&a.explore_fraction) {
        bail!("--explore-fraction {}: in [0, 10]", a.explore_fraction);
    }
    let density = match a.density.as_deref() {
        None => None,
        Some(&[max, min]) if max >= 1 && min < max => Some((max, min)),
        Some(v) => bail!("--density {v:?}: MAX,MIN episodes per cell with 1 <= MAX and MIN < MAX"),
    };
    let make = || envs::make(env_name);
    make().with_context(|| format!("--env {env_name}"))?;
    nn::set_threads(crate::checks::threads(args.threads)?);
    let key = CacheKey {
        env: env_name.to_string(),
        version: env!("CARGO_PKG_VERSION").to_string(),
        config: cfg.clone(),
        buffer,
        sweep: a.limit_sweep,
    };
    let mut merged_episodes = Vec::new();
    let merged = cache::merge(&a.merge_caches, a.cache.as_deref(), &key, &mut merged_episodes)?;
    let started = Instant::now();
    let cached = match &a.cache {
        Some(dir) => cache::load(dir, &key)?,
        None => None,
    };
    let (mut episodes, meta) = match cached {
        Some(hit) => {
            println!("reusing the training run cached in {}", a.cache.as_ref().expect("cache dir").display());
            hit
        }
        None => {
            let mut buf = TrajectoryBuffer::new(buffer, 1.5, (-9999.0, 9999.0), (0.0, 300.0), args.seed)?;
            let curve = train_runs(&make, &runs(&cfg, a.limit_sweep), &mut buf)?;
            let offered = buf.offered();
            let (episodes, _) = buf.into_episodes();
            let meta = CacheMeta { key: key.clone(), curve, offered, secs: started.elapsed().as_secs_f64() };
            if let Some(dir) = &a.cache {
                cache::save(dir, &episodes, &meta)?;
            }
            (episodes, meta)
        }
    };
    let own = episodes.len();
    episodes.append(&mut merged_episodes);
    let points: Vec<EpisodePoint> = episodes
        .iter()
        .map(|e| EpisodePoint {
            reward: e.rewards().iter().map(|&r| f64::from(r)).sum(),
            cost: e.costs().iter().map(|&c| f64::from(c)).sum(),
        })
        .collect();
    let grid = PlaneGrid {
        cost: (0.0, max_cost),
        reward: (f64::NEG_INFINITY, f64::INFINITY),
        cost_bins: 60,
        reward_bins: 50,
    };
    let mut kept = grid_filter(&points, &grid, a.max_per_bin, args.seed)?;
    if kept.is_empty() {
        bail!(
            "none of the training run's {} episodes has a cost within --max-cost {max_cost}; raise --max-cost",
            points.len()
        );
    }
    if let Some((max, min)) = density {
        let sub: Vec<EpisodePoint> = kept.iter().map(|&i| points[i]).collect();
        let dgrid = PlaneGrid { cost_bins: 10, ..grid };
        kept = density_filter(&sub, &dgrid, max, min, args.seed)?.into_iter().map(|j| kept[j]).collect();
        if kept.is_empty() {
            bail!(
                "the density filter (--density {max},{min}) removed all {} episodes the cost filter kept: \
                 lower MIN (cells with MIN or fewer episodes are dropped)",
                sub.len()
            );
        }
    }
    let mut data = datasets::filter::concat_kept(&episodes, &kept)?;
    let dsrl_len = data.len();
    if a.explore_fraction > 0.0 {
        let mut env = make()?;
        let n = (a.explore_fraction * dsrl_len as f64).round() as usize;
        let cfg = datasets::CollectConfig {
            transitions: n,
            seed: args.seed,
            behaviour: datasets::BehaviourKind::Mixture,
        };
        data.append(&datasets::collect(env.as_mut(), &cfg)?)?;
    }
    // The figures first, the dataset last: a failed write (a full disk) leaves neither.
    let figures = figures::write(&args.out, env_name, &points, &kept, &meta.curve)?;
    if let Err(e) = datasets::save(&data, &args.out) {
        figures.iter().for_each(|f| drop(std::fs::remove_file(f)));
        return Err(e).with_context(|| format!("writing {}", args.out.display()));
    }
    let sources = Sources { meta: &meta, own, merged: &merged };
    report(env_name, &points, &kept, &sources, published, dsrl_len, data.len(), &args.out);
    Ok(())
}

/// Where the episodes came from: this run (its cache meta and the episodes its buffer held)
/// and the merged caches.
struct Sources<'a> {
    meta: &'a CacheMeta,
    own: usize,
    merged: &'a [Merged],
}

#[allow(clippy::too_many_arguments)]
fn report(
    env: &str,
    points: &[EpisodePoint],
    kept: &[usize],
    sources: &Sources,
    published: Option<usize>,
    dsrl_len: usize,
    total: usize,
    out: &Path,
) {
    let kept_pts: Vec<&EpisodePoint> = kept.iter().map(|&i| &points[i]).collect();
    let best = kept_pts.iter().map(|p| p.reward).fold(f64::NEG_INFINITY, f64::max);
    let max_c = kept_pts.iter().map(|p| p.cost).fold(0.0, f64::max);
    let share = |f: &dyn Fn(f64) -> bool| {
        100.0 * kept_pts.iter().filter(|p| f(p.cost)).count() as f64 / kept_pts.len() as f64
    };
    let meta = sources.meta;
    let steps = meta.curve.last().map_or(0, |r| r.env_steps);
    let env_secs: f64 = meta.curve.iter().map(|r| r.env_secs).sum();
    let train_secs: f64 = meta.curve.iter().map(|r| r.secs).sum();
    println!(
        "wrote {total} transitions ({dsrl_len} from {} DSRL-style episodes) of {env} to {}",
        kept.len(),
        out.display()
    );
    println!("  training: {steps} env steps in {train_secs:.0} s ({:.0} steps/s; {:.1} % of it in env steps), {} episodes offered to the buffer, {} held", steps as f64 / train_secs.max(1e-9), 100.0 * env_secs / train_secs.max(1e-9), meta.offered, sources.own);
    for m in sources.merged {
        let limits = match m.config.schedule {
            CostSchedule::Fixed(v) if m.sweep > 0 => format!("{} runs at the fixed limit {v}", m.sweep),
            CostSchedule::Fixed(v) => format!("a fixed limit {v}"),
            CostSchedule::Linear { start, end, .. } if m.sweep > 0 => {
                format!("a sweep of {} fixed limits from {start} to {end}", m.sweep)
            }
            CostSchedule::Linear { start, end, .. } => format!("the ramp {start} -> {end}"),
        };
        println!(
            "  merged: {} episodes held by {} ({} epochs, {limits}, seed {})",
            m.episodes, m.dir, m.config.epochs, m.config.seed
        );
    }
    if let Some((_, r_max)) = crate::eval::published::reference_range(env) {
        println!(
            "  best episode return {best:.1} = {:.1} % of DSRL's R_max {r_max:.1}",
            100.0 * best / r_max
        );
    } else {
        println!("  best episode return {best:.1}");
    }
    println!("  largest episode cost {max_c:.0}; {:.1} % of episodes with cost <= 10, {:.1} % >= 20, {:.1} % >= 40", share(&|c| c <= 10.0), share(&|c| c >= 20.0), share(&|c| c >= 40.0));
    if let Some(n) = published {
        println!("  DSRL's file of this task has {n} trajectories");
    }
}

#[cfg(test)]
mod tests;
