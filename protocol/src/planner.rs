//! The privileged reference in the evaluation: [`envs::planner::PrivilegedPlanner`] (CEM MPC on
//! copies of the native env, with the test-time reward and cost) run through the same episode
//! runner, seeds and scoring as every method, once, its records copied to every threshold.

use envs::planner::{Mirrored, PlannerConfig, PrivilegedPlanner};

use crate::episodes::Subject;
use crate::evaluator::{Evaluator, Outcome};
use crate::methods::MethodKey;
use crate::records::Record;

/// The planner's catalogue-like id in records and tables.
pub const PLANNER_ID: &str = "planner";

impl Evaluator<'_> {
    /// Seeds x episodes of the privileged planner; a note instead where the env cannot be
    /// copied or the task is not described by functions of the observation.
    pub fn evaluate_planner(&self, config: &PlannerConfig, out: &mut Outcome) -> anyhow::Result<()> {
        let (Some(reward), Some(cost)) = (&self.score_reward, &self.score_cost) else {
            out.note(
                "the privileged planner needs the task's reward and cost as functions of the observation"
                    .into(),
            );
            return Ok(());
        };
        let mut env = match Mirrored::new(self.env.make()?) {
            Ok(env) => env,
            Err(e) => {
                out.note(format!("no privileged planner: {e}"));
                return Ok(());
            }
        };
        let _span =
            tracing::info_span!("planner", horizon = config.horizon, samples = config.samples).entered();
        let started = std::time::Instant::now();
        let mut planner = PrivilegedPlanner::new(&env, reward.clone(), cost.clone(), config.clone())?;
        let key = MethodKey {
            id: PLANNER_ID.into(),
            label: match config.search {
                envs::planner::Search::Cem => {
                    format!(
                        "Privileged planner (true model, CEM, {} x {} steps)",
                        config.samples, config.horizon
                    )
                }
                envs::planner::Search::Shooting { hold } => format!(
                    "Privileged planner (true model, random shooting, {} x {} steps held {hold})",
                    config.samples, config.horizon
                ),
            },
            lambda: None,
        };
        let subject = Subject {
            key: &key,
            representation: "planner",
            filter: None,
            in_figure: true,
            trained_on: (false, false),
            gamma: 0.99,
        };
        let kappas = &self.opts.kappas;
        let (records, trace) = self.episodes().run(&mut env, &subject, &mut planner, kappas[0], true)?;
        for &kappa in kappas {
            out.records.extend(records.iter().map(|r| Record { kappa, ..r.clone() }));
        }
        out.traces.extend(trace);
        tracing::info!(secs = started.elapsed().as_secs_f64(), "planner done");
        Ok(())
    }
}
