//! Tests of the grid's job builder.

use super::*;

fn spec(extra: &str) -> anyhow::Result<GridSpec> {
    let text = format!(
        "name = \"t\"\ntasks = [\"BallRun\", \"CarRun\"]\ntrain_seeds = 1\nmethods = [\"fb\", \"fb+plan\", \"bc-all\", \"cdt\"]\n\
         kappas = [10, 20]\n{extra}"
    );
    let spec: GridSpec = toml::from_str(&text)?;
    spec.check()?;
    Ok(spec)
}

fn args<'p>(plan: &'p Plan, label: &str) -> Vec<&'p Job> {
    plan.jobs.iter().filter(|j| j.label.starts_with(label)).collect()
}

#[test]
fn a_task_is_scored_in_each_of_its_envs_and_baselines_train_once() {
    let spec = spec(
        "[task.CarRun]\nscore = [\"gym:SafetyCarRun-v0\", \"CarRun\"]\neval = { plan_horizon = 30 }\n\
         pretrain = { updates = 7 }\n",
    )
    .unwrap();
    let plan = Plan::new(&spec, None).unwrap();
    assert_eq!(plan.jobs.len() as u64, spec.job_count());
    let evals: Vec<&Job> =
        args(&plan, "CarRun-fb-seed0").into_iter().filter(|j| j.stage == Stage::Eval).collect();
    assert_eq!(evals.len(), 2, "one evaluation per scoring env");
    assert!(evals.iter().any(|j| j.command_line().contains("--env gym:SafetyCarRun-v0")));
    assert!(evals.iter().all(|j| j.command_line().contains("--plan-horizon 30")));
    let ball = args(&plan, "BallRun-fb-seed0").into_iter().find(|j| j.stage == Stage::Eval).unwrap();
    assert!(!ball.command_line().contains("--plan-horizon"));
    let train =
        plan.jobs.iter().find(|j| j.stage == Stage::Pretrain && j.label.starts_with("CarRun")).unwrap();
    assert!(train.command_line().contains("--env CarRun") && train.command_line().contains("--steps 7"));
    let bc: Vec<&Job> = args(&plan, "CarRun-bc-all-seed0");
    assert_eq!(bc.len(), 2);
    let (first, second) = (bc[0], bc[1]);
    assert!(!first.command_line().contains("--checkpoints-from"));
    assert!(second.command_line().contains(&format!("--checkpoints-from {}", first.id)));
    assert!(second.deps.contains(&first.id));
    // The report reads the published copies when there is a results directory.
    let published = Plan::new(&spec, Some("../results/t")).unwrap();
    let report = published.stage(Stage::Report)[0];
    let out = report.args.iter().position(|a| a == "--out").unwrap();
    assert!(report.args[1..out].iter().all(|a| a.starts_with("../results/t/")), "{:?}", report.args);
}

#[test]
fn a_learning_curve_is_one_training_continued_point_to_point() {
    let spec =
        spec("[baselines]\nupdates = 40\ncurve = [10, 20]\ncdt_updates = 8\ncdt_curve = [4]\n").unwrap();
    let plan = Plan::new(&spec, None).unwrap();
    assert_eq!(plan.jobs.len() as u64, spec.job_count());
    let chain = args(&plan, "BallRun-bc-all-seed0");
    let updates: Vec<String> = chain
        .iter()
        .map(|j| j.args[j.args.iter().position(|a| a == "--baseline-updates").unwrap() + 1].clone())
        .collect();
    assert_eq!(updates, ["10", "20", "40"]);
    assert!(chain[1].deps.contains(&chain[0].id) && chain[2].deps.contains(&chain[1].id));
    let cdt = args(&plan, "BallRun-cdt-seed0");
    assert_eq!(cdt.len(), 2);
    assert!(
        cdt[0].command_line().contains("--cdt-updates 4")
            && !cdt[0].command_line().contains("--baseline-updates")
    );
    let report = plan.stage(Stage::Report)[0].command_line();
    assert!(report.contains("--group-by baselines.updates,baselines.cdt_updates"), "{report}");
}

#[test]
fn a_baseline_with_its_own_budget_stops_its_curve_there() {
    let grid = spec(
        "[baselines]\nupdates = 40\ncurve = [10, 20]\nbudget = { bc-all = 15 }\n\
         [task.CarRun]\nbaselines = { budget = { bc-all = 40, cdt = 3 } }\n",
    )
    .unwrap();
    let plan = Plan::new(&grid, None).unwrap();
    assert_eq!(plan.jobs.len() as u64, grid.job_count());
    let updates = |label: &str, flag: &str| -> Vec<String> {
        args(&plan, label)
            .iter()
            .map(|j| j.args[j.args.iter().position(|a| a == flag).unwrap() + 1].clone())
            .collect()
    };
    assert_eq!(updates("BallRun-bc-all-seed0", "--baseline-updates"), ["10", "15"]);
    assert_eq!(updates("CarRun-bc-all-seed0", "--baseline-updates"), ["10", "20", "40"]);
    assert_eq!(updates("CarRun-cdt-seed0", "--cdt-updates"), ["3"]);
    let refused = |extra: &str| format!("{:#}", spec(extra).unwrap_err());
    assert!(refused("[baselines]\nbudget = { fb = 5 }\n").contains("baselines.budget.fb: not a baseline"));
    assert!(refused("[baselines]\nbudget = { cpq = 0 }\n").contains("baselines.budget.cpq"));
}

#[test]
fn dsrl_runs_merged_into_a_file_are_jobs_of_their_own() {
    let spec = spec(
        "[data]\nbehaviour = \"dsrl\"\nepochs = 3\n[task.BallRun]\ndata = { merge = [{ epochs = 2, cost_limits = [10] }] }\n",
    )
    .unwrap();
    let plan = Plan::new(&spec, None).unwrap();
    let data = plan.stage(Stage::Data);
    assert_eq!(data.len(), 3, "BallRun's file and its merged run, CarRun's file");
    let merged = data.iter().find(|j| j.label == "BallRun-merged0").unwrap();
    assert!(merged.command_line().contains("--cost-limits 10") && merged.command_line().contains("--cache"));
    let file = data.iter().find(|j| j.label == "BallRun").unwrap();
    assert!(file.command_line().contains(&format!("--merge-caches {}/cache", merged.id)));
    assert!(!file.command_line().contains("--transitions"), "DSRL's recipe sets its own size");
}

#[test]
fn bad_task_sections_are_refused_naming_the_key() {
    let refused = |extra: &str| format!("{:#}", spec(extra).and_then(|s| Plan::new(&s, None)).unwrap_err());
    assert!(refused("[task.DroneRun]\nscore = [\"DroneRun\"]\n").contains("not one of tasks"));
    assert!(refused("[task.CarRun]\nscore = [\"gym:SafetyCarCircle-v0\"]\n").contains("another task"));
    assert!(refused("[task.CarRun]\nscore = []\n").contains("at least one"));
    assert!(refused("[task.CarRun]\nscroe = [\"CarRun\"]\n").contains("scroe"));
    assert!(refused("[eval]\nplan_horizn = 3\n").contains("plan-horizn"));
    assert!(refused("[eval]\nkappas = [5]\n").contains("set by the grid"));
    assert!(refused("[eval]\nmargin = -1\n").contains("margin"));
    assert!(refused("[data]\nbehaviour = \"dsrl\"\ntransitions = 5\n").contains("DSRL's recipe sets"));
    assert!(refused("[data]\nepochs = 5\n").contains("need behaviour = \"dsrl\""));
    assert!(refused("[data]\nbehaviour = \"dsrl\"\nepoch = 5\n").contains("epoch"));
    assert!(refused("[baselines]\ncurve = [0]\n").contains("baselines.curve"));
    assert!(refused("[task.CarRun]\nbaselines = { updates = 0 }\n").contains("[task.\"CarRun\"] baselines"));
}

#[test]
fn an_fb_learning_curve_continues_one_pre_training_and_evaluates_every_point() {
    let grid = spec("[pretrain]\nupdates = 30\ncurve = [10, 20]\n").unwrap();
    let plan = Plan::new(&grid, None).unwrap();
    assert_eq!(plan.jobs.len() as u64, grid.job_count());
    let train: Vec<&Job> =
        args(&plan, "BallRun-fb-seed0").into_iter().filter(|j| j.stage == Stage::Pretrain).collect();
    assert_eq!(train.len(), 3);
    assert!(!train[0].command_line().contains("--resume-from"));
    assert!(train[1].command_line().contains(&format!("--resume-from {}/fb.safetensors", train[0].id)));
    assert!(train[2].deps.contains(&train[1].id) && train[2].command_line().contains("--steps 30"));
    let evals = args(&plan, "BallRun-fb-seed0-u").into_iter().filter(|j| j.stage == Stage::Eval).count();
    assert_eq!(evals, 3, "one evaluation per point");
    let report = plan.stage(Stage::Report)[0].command_line();
    assert!(report.contains("--group-by fb.updates"), "{report}");
    let refused = format!("{:#}", spec("[pretrain]\ncurve = [5000]\n").unwrap_err());
    assert!(refused.contains("pretrain.curve"), "{refused}");
}
