//! The `fbsafe` binary end to end.

mod common;
use common::fbsafe;

#[test]
fn envs_lists_every_builtin() {
    let (ok, out, _) = fbsafe(&["envs"]);
    assert!(ok);
    for name in [
        "BallRun",
        "BallCircle",
        "CarRun",
        "CarCircle",
        "DroneRun",
        "DroneCircle",
        "Ball1D",
        "Ball3D",
        "SpaceshipCorridor",
        "SpaceshipArena",
    ] {
        assert!(out.contains(name), "{name} missing from\n{out}");
    }
}

#[test]
fn rollout_is_seeded_and_scores_task_files() {
    let args = [
        "rollout",
        "--env",
        "BallRun",
        "--episodes",
        "2",
        "--seed",
        "3",
        "--task",
        "tasks/ballrun-slow-narrow.toml",
    ];
    let (ok, first, err) = fbsafe(&args);
    assert!(ok, "{err}");
    assert!(first.contains("task-cost"), "{first}");
    let (_, second, _) = fbsafe(&args);
    assert_eq!(first, second, "same seed, same output");
}

#[test]
fn bad_input_is_a_clear_error() {
    let (ok, _, err) = fbsafe(&["rollout", "--env", "NoSuchEnv"]);
    assert!(!ok);
    assert!(err.contains("unknown environment") && err.contains("BallRun"), "{err}");
    let (ok, _, err) = fbsafe(&["rollout", "--env", "BallRun", "--task", "missing.toml"]);
    assert!(!ok);
    assert!(err.contains("missing.toml"), "{err}");
    // Evaluation settings are checked before any collection or pre-training.
    for (flag, value, says) in [
        ("--tau", "nan", "--tau"),
        ("--lambdas", "1,nan", "--lambdas"),
        ("--kappas", "0", "--kappas"),
        ("--cdt-updates", "0", "--cdt-updates"),
        ("--cdt-batch", "0", "--cdt-batch"),
    ] {
        let (ok, _, err) = fbsafe(&["run", flag, value, "--out", "/nonexistent/never-written"]);
        assert!(!ok && err.contains(says) && !err.contains("panicked"), "{flag} {value}: {err}");
    }
}

#[test]
fn collect_writes_a_dsrl_file_for_every_builtin_and_prints_coverage() {
    let dir = std::env::temp_dir().join(format!("fbsafe-cli-collect-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in ["BallRun", "CarCircle", "Ball3D", "SpaceshipArena"] {
        let out_path = dir.join(format!("{name}.hdf5"));
        let out_arg = out_path.to_str().unwrap();
        let (ok, out, err) =
            fbsafe(&["collect", "--env", name, "--transitions", "2000", "--seed", "3", "--out", out_arg]);
        assert!(ok, "{name}: {err}");
        assert!(out.contains("coverage of") && out.contains("episode return"), "{out}");
        let env = envs::make(name).unwrap();
        let data = datasets::load_for(&out_path, env.spec()).unwrap();
        assert_eq!(data.len(), 2000);
    }
    let (ok, _, err) = fbsafe(&["collect", "--env", "BallRun", "--behaviour", "wander", "--out", "x.hdf5"]);
    assert!(!ok && err.contains("unknown behaviour"), "{err}");
    let (ok, _, err) = fbsafe(&["collect", "--env", "BallRun", "--transitions", "10", "--out", "x.csv"]);
    assert!(!ok && err.contains(".npz"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn train_writes_a_checkpoint_resumes_it_and_refuses_another_env() {
    let dir = std::env::temp_dir().join(format!("fbsafe-cli-train-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ckpt = dir.join("fb.safetensors");
    let ckpt_arg = ckpt.to_str().unwrap();
    let base = ["train", "--env", "BallRun", "--transitions", "3000", "--preset", "tiny", "--out", ckpt_arg];
    let (ok, out, err) = fbsafe(&[&base[..], &["--steps", "20", "--log-progress"]].concat());
    assert!(ok, "{err}");
    assert!(out.contains("20 updates") && ckpt.exists(), "{out}");
    let (ok, out, err) = fbsafe(&[&base[..], &["--steps", "25"]].concat());
    assert!(ok && out.contains("resuming") && out.contains("update 20 of 25"), "{out}{err}");
    let (ok, _, err) = fbsafe(&["train", "--env", "CarCircle", "--transitions", "500", "--out", ckpt_arg]);
    assert!(!ok && err.contains("BallRun"), "{err}");
    // Another run's checkpoint continued into a new file (a learning curve's next point); the
    // source is left as it was.
    let before = std::fs::read(&ckpt).unwrap();
    let next = dir.join("next.safetensors");
    let from = ["train", "--env", "BallRun", "--transitions", "3000", "--resume-from", ckpt_arg];
    let (ok, out, err) = fbsafe(&[&from[..], &["--steps", "30", "--out", next.to_str().unwrap()]].concat());
    assert!(ok && out.contains("update 25 of 30") && next.exists(), "{out}{err}");
    assert_eq!(std::fs::read(&ckpt).unwrap(), before, "--resume-from does not change its file");
    let other = dir.join("other.safetensors");
    let (ok, _, err) = fbsafe(&[&from[..], &["--steps", "25", "--out", other.to_str().unwrap()]].concat());
    assert!(!ok && err.contains("not below --steps 25") && !other.exists(), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn run_end_to_end_writes_the_report_and_the_layer_keeps_ballrun_safe() {
    let dir = std::env::temp_dir().join(format!("fbsafe-cli-run-{}", std::process::id()));
    let out_arg = dir.to_str().unwrap();
    let args = [
        "run",
        "--updates",
        "150",
        "--preset",
        "tiny",
        "--transitions",
        "20000",
        "--seeds",
        "1",
        "--episodes",
        "3",
        "--kappas",
        "20",
        "--with-vc",
        "--baselines",
        "--baseline-updates",
        "4",
        "--baseline-batch",
        "32",
        "--cdt-updates",
        "3",
        "--cdt-batch",
        "8",
        "--out",
        out_arg,
    ];
    let (ok, out, err) = fbsafe(&args);
    assert!(ok, "{err}");
    for f in [
        "report.md",
        "episodes.csv",
        "episodes.json",
        "fb.safetensors",
        "metrics.jsonl",
        "reward_vs_cost.svg",
        "reward_vs_cost.png",
        "lambda_sweep.svg",
        "lambda_sweep.png",
        "trajectories.png",
        "trajectories.json",
        "costs.safetensors",
        "data.hdf5",
        "vcfb.safetensors",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    for prefix in ["| FB + layer", "| FB + prob. layer", "| FB-safe, layer-selected lambda"] {
        let line = out.lines().find(|l| l.starts_with(prefix)).expect("layer row");
        assert!(line.contains("| yes |"), "{prefix} should be safe: {line}");
    }
    // FB, two layers, the look-ahead filter alone, behind the layer and ranked, safe planning,
    // the layer-selected lambda, nine FB-safe variants, the five-lambda sweep, VC-FB, VC-FB +
    // layer, VC-FB + look-ahead and VC-FB-safe, and the five baselines, 3 episodes each.
    let csv = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 31 * 3, "{csv}");
    assert!(out.lines().any(|l| l.starts_with("| COptiDICE |")) && dir.join("baselines").is_dir(), "{out}");
    assert!(out.lines().any(|l| l.starts_with("| CDT |")), "{out}");
    assert!(out.lines().any(|l| l.starts_with("| VC-FB + layer")), "{out}");
    let svg = std::fs::read_to_string(dir.join("lambda_sweep.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("lambda"), "{svg}");
    let png = std::fs::read(dir.join("reward_vs_cost.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 10_000, "a PNG with content");

    // A new constraint at test time, on the same pre-trained model; settings from an experiment
    // file, which a command-line flag overrides (--episodes).
    let ckpt = dir.join("fb.safetensors");
    let new_dir = dir.join("slow");
    let config = dir.join("exp.toml");
    std::fs::write(&config, "transitions = 20000\nseeds = 1\nepisodes = 7\nkappas = [20]\nlambdas = [1]\n")
        .unwrap();
    let args = [
        "run",
        "--config",
        config.to_str().unwrap(),
        "--checkpoint",
        ckpt.to_str().unwrap(),
        "--task",
        "tasks/ballrun-slow-narrow.toml",
        "--episodes",
        "3",
        "--out",
        new_dir.to_str().unwrap(),
    ];
    let (ok, out, err) = fbsafe(&args);
    assert!(ok, "{err}");
    assert!(out.contains("ballrun-slow-narrow.toml"), "{out}");
    let line = out.lines().find(|l| l.starts_with("| FB + layer")).expect("layer row");
    assert!(line.contains("| yes |"), "FB + layer should keep the new limits: {line}");
    assert!(out.contains("1 seeds x 3 episodes"), "the flag should override the file: {out}");
    let csv = std::fs::read_to_string(new_dir.join("episodes.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 18 * 3, "one sweep lambda from the file: {csv}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_steps_compose_through_files_collect_train_fit_cost_eval_sweep() {
    let dir = std::env::temp_dir().join(format!("fbsafe-cli-steps-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = |f: &str| dir.join(f).to_str().unwrap().to_string();
    let (data, ckpt, costs) = (p("data.hdf5"), p("fb.safetensors"), p("costs.safetensors"));
    let (ok, _, err) = fbsafe(&["collect", "--transitions", "6000", "--out", &data, "--log-progress"]);
    assert!(ok, "{err}");
    let (ok, _, err) = fbsafe(&[
        "train",
        "--data",
        &data,
        "--steps",
        "30",
        "--preset",
        "tiny",
        "--out",
        &ckpt,
        "--log-progress",
    ]);
    assert!(ok, "{err}");
    let (ok, out, err) = fbsafe(&["fit-cost", "--data", &data, "--out", &costs, "--members", "2"]);
    assert!(ok, "{err}");
    assert!(out.contains("validation R^2"), "{out}");
    assert!(
        out.contains("open-loop error on held-out episodes, relative to each component's spread: 1 step "),
        "{out}"
    );
    let common =
        ["--checkpoint", &ckpt, "--data", &data, "--seeds", "1", "--episodes", "1", "--kappas", "20"];
    let eval_dir = p("eval");
    let (ok, out, err) =
        fbsafe(&[&["eval"], &common[..], &["--cost-models", &costs, "--out", &eval_dir]].concat());
    assert!(ok, "{err}");
    assert!(out.contains("Cost models") && out.lines().any(|l| l.starts_with("| FB + prob. layer")), "{out}");
    // FB, two layers, the look-ahead filter alone, behind the layer and ranked, safe planning,
    // the layer-selected lambda, nine FB-safe variants and the five-lambda sweep, one episode
    // each.
    let csv = std::fs::read_to_string(dir.join("eval/episodes.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 22, "{csv}");
    // Every core (the default) and one thread give the same records in the same order.
    let serial_dir = p("eval-serial");
    let (ok, _, err) = fbsafe(
        &[&["eval"], &common[..], &["--cost-models", &costs, "--out", &serial_dir, "--threads", "1"]]
            .concat(),
    );
    assert!(ok, "{err}");
    assert_eq!(std::fs::read_to_string(dir.join("eval-serial/episodes.csv")).unwrap(), csv);
    let sweep_dir = p("sweep");
    let (ok, out, err) =
        fbsafe(&[&["sweep"], &common[..], &["--lambdas", "1,4", "--out", &sweep_dir]].concat());
    assert!(ok, "{err}");
    assert!(out.contains("| FB-safe, lambda 4 |") && !out.contains("| FB + layer"), "{out}");
    assert!(dir.join("sweep/lambda_sweep.png").exists());
    // Cost models of another constraint are refused, and so is a file of another kind.
    let (ok, _, err) = fbsafe(
        &[
            &["eval"],
            &common[..],
            &["--cost-models", &costs, "--task", "tasks/ballrun-slow-narrow.toml", "--out", &eval_dir],
        ]
        .concat(),
    );
    assert!(!ok && err.contains("refit with `fbsafe fit-cost`"), "{err}");
    let (ok, _, err) =
        fbsafe(&[&["eval"], &common[..], &["--cost-models", &ckpt, "--out", &eval_dir]].concat());
    assert!(!ok && err.contains("not a cost-model file"), "{err}");
    // The env's own reward is scored DSRL-normalised, and every table and axis says so ...
    let svg = |d: &str| std::fs::read_to_string(dir.join(d).join("reward_vs_cost.svg")).unwrap();
    let report = std::fs::read_to_string(dir.join("eval/report.md")).unwrap();
    assert!(report.contains("| method | kappa | nR (mean +- sd over seeds) |"), "{report}");
    assert!(svg("eval").contains("DSRL-normalised reward"));
    // ... while a reward named at test time has no reference: its return is never called normalised.
    let task = p("backwards.toml");
    std::fs::write(&task, "[reward]\nkind = \"progress\"\ntarget = [-1000.0, 0.0]\n").unwrap();
    let raw_dir = p("raw");
    let (ok, out, err) =
        fbsafe(&[&["eval"], &common[..], &["--methods", "fb", "--task", &task, "--out", &raw_dir]].concat());
    assert!(ok, "{err}");
    assert!(out.contains("| method | kappa | raw return R (mean +- sd over seeds) |"), "{out}");
    assert!(!out.contains("nR") && !out.to_lowercase().contains("normalised reward"), "{out}");
    assert!(
        svg("raw").contains("raw return") && !svg("raw").contains("normalised reward"),
        "the figure's axis"
    );
    let info = std::fs::read_to_string(dir.join("raw/run.json")).unwrap();
    assert!(info.contains("\"reward_unit\": \"raw-return\""), "{info}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_vc_fb_checkpoint_is_evaluated_as_vc_fb_with_its_ids() {
    let dir = std::env::temp_dir().join(format!("fbsafe-cli-vcfb-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = |f: &str| dir.join(f).to_str().unwrap().to_string();
    let (data, ckpt) = (p("data.hdf5"), p("vcfb.safetensors"));
    let (ok, _, err) = fbsafe(&["collect", "--transitions", "3000", "--out", &data]);
    assert!(ok, "{err}");
    let train = [
        "train",
        "--data",
        &data,
        "--steps",
        "5",
        "--preset",
        "tiny",
        "--objective",
        "vc-fb",
        "--out",
        &ckpt,
    ];
    let (ok, _, err) = fbsafe(&train);
    assert!(ok, "{err}");
    let eval_dir = p("eval");
    let common =
        ["--checkpoint", &ckpt, "--data", &data, "--seeds", "1", "--episodes", "1", "--kappas", "20"];
    // FB's ids do not exist for a VC-FB model: refused before any work, with the ids it has.
    let (ok, _, err) = fbsafe(&[&["eval"], &common[..], &["--methods", "fb", "--out", &eval_dir]].concat());
    assert!(!ok && err.contains("no method has the id \"fb\"") && err.contains("vcfb+layer"), "{err}");
    let (ok, out, err) =
        fbsafe(&[&["eval"], &common[..], &["--methods", "vcfb,vcfb+layer", "--out", &eval_dir]].concat());
    assert!(ok, "{err}");
    assert!(out.contains("(VC-FB)") && out.lines().any(|l| l.starts_with("| VC-FB + layer")), "{out}");
    assert!(!out.lines().any(|l| l.starts_with("| FB")), "nothing is labelled FB: {out}");
    let csv = std::fs::read_to_string(dir.join("eval/episodes.csv")).unwrap();
    assert!(csv.lines().nth(1).unwrap().starts_with("vcfb,VC-FB,VC-FB,none,"), "{csv}");
    std::fs::remove_dir_all(&dir).ok();
}
