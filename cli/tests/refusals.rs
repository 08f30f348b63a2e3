//! The third reliability pass through the built binary, one table per class of defect: a
//! silent no-op, a number past what the machine holds, a degenerate label, a second writer on
//! one output, a malformed record or plan, a failed write to stdout. Each case is refused at
//! once, naming the flag, file or key and what to do, with no panic.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::{bin, checkpoint, dataset, exec, exec_with, refused, refused_with, s, scratch};

#[test]
fn methods_a_command_would_not_run_are_refused_not_dropped() {
    let dir = scratch("noop");
    let data = dataset(&dir);
    let ckpt = checkpoint(&dir, &data);
    let out = s(&dir.join("out"));
    let eval = ["--checkpoint", ckpt.as_str(), "--data", data.as_str(), "--out", out.as_str()];
    let cases: [(&[&str], &[&str]); 9] = [
        (
            &["suite", "--planner-hold", "5"],
            &["--planner-hold is random shooting's", "--planner-search shooting"],
        ),
        (&["suite", "--planner-search", "shooting", "--planner-hold", "30"], &["--planner-hold", "1..=20"]),
        (&["suite", "--no-planner", "--planner-search", "shooting"], &["--no-planner leaves out"]),
        (
            &["eval", "--methods", "bc-all"],
            &["bc-all is a trained baseline", "fbsafe eval", "fbsafe baselines"],
        ),
        (&["eval", "--methods", "c*"], &["cpq, coptidice, cdt are trained baselines"]),
        (
            &["sweep", "--methods", "fb+layer"],
            &["fb+layer", "not among the methods `fbsafe sweep` runs", "fbsafe"],
        ),
        (&["suite", "--methods", "cdt"], &["cdt is a trained baseline", "fbsafe suite"]),
        (&["run", "--methods", "cdt"], &["cdt is a trained baseline", "add --baselines"]),
        (
            &["run", "--baselines", "--methods", "fb,fb+layer"],
            &["--baselines: --methods fb,fb+layer names none of the baselines", "bc-all", "drop --baselines"],
        ),
    ];
    for (args, says) in cases {
        let args = if args[0] == "run" {
            [args, &["--checkpoint", &ckpt, "--data", &data, "--out", &out]].concat()
        } else {
            [args, &eval[..]].concat()
        };
        refused(&args, says);
    }
    assert!(!dir.join("out").exists(), "nothing written");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn numbers_past_what_the_machine_holds_are_refused_before_any_work() {
    let dir = scratch("numbers");
    let out = s(&dir.join("x.hdf5"));
    let big = "1000000000000";
    let dsrl = ["collect", "--behaviour", "dsrl", "--out", out.as_str()];
    let cases: [(Vec<&str>, &[&str]); 10] = [
        ([&dsrl[..], &["--epochs", big, "--steps-per-epoch", "300"]].concat(), &["epochs", "1..=100000"]),
        ([&dsrl[..], &["--steps-per-epoch", big]].concat(), &["steps-per-epoch", "1..=10000000"]),
        ([&dsrl[..], &["--limit-sweep", big]].concat(), &["--limit-sweep", "0..=1000"]),
        (
            [&dsrl[..], &["--epochs", "100000", "--steps-per-epoch", "1000000"]].concat(),
            &["1e9 environment steps"],
        ),
        (vec!["online", "--epochs", big, "--out", &out], &["epochs", "1..=100000"]),
        (vec!["bench", "datasets", "--transitions", big], &["--transitions", "1..="]),
        (vec!["bench", "datasets", "--repeats", big], &["--repeats", "1..=1000"]),
        (
            vec!["bench", "mlp", "--steps", big, "--python", "/nonexistent/python"],
            &["--python", "/nonexistent"],
        ),
        (vec!["--log-level", "debgu", "envs"], &["debgu", "info"]),
        (vec!["--log-level", "", "envs"], &["--log-level"]),
    ];
    for (args, says) in cases {
        refused(&args, says);
    }
    std::fs::write(dir.join("a-file"), "x").unwrap();
    refused(&[&dsrl[..], &["--cache", &s(&dir.join("a-file"))]].concat(), &["--cache", "not a directory"]);
    // Thresholds: a denormal one hung the evaluation before.
    refused(&["eval", "--kappas", "1e-320", "--checkpoint", &out, "--data", &out], &["--kappas", "0.001..="]);
    // The bridge's timeouts from the environment, like the flags: range-checked, never a panic.
    for (var, value) in
        [("FBSAFE_GYM_TIMEOUT", "1e20"), ("FBSAFE_GYM_MAKE_TIMEOUT", "nan"), ("FBSAFE_GYM_TIMEOUT", "0")]
    {
        let mut cmd = bin();
        cmd.env(var, value);
        refused_with(&mut cmd, &["rollout", "--env", "gym:SafetyBallRun-v0"], &[var, value, "0.001..=86400"]);
    }
    assert!(!Path::new(&out).exists(), "nothing written");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_second_writer_on_one_output_is_refused_while_the_first_runs() {
    let dir = scratch("lock");
    let data = dataset(&dir);
    let ckpt = s(&dir.join("fb.safetensors"));
    let train = ["train", "--data", &data, "--preset", "tiny", "--steps", "100000000", "--out", &ckpt];
    let mut first = bin().args(train).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let lock = dir.join(".fb.safetensors.lock");
    for _ in 0..200 {
        if lock.exists() {
            break;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    assert!(lock.exists(), "the first train holds {}", lock.display());
    refused(&train, &["another process is writing", "fb.safetensors"]);
    Command::new("kill").args(["-TERM", &first.id().to_string()]).status().unwrap();
    first.wait().unwrap();
    assert!(!lock.exists(), "a signal's clean-up removes the lock file");
    std::fs::remove_dir_all(&dir).ok();
}

/// A change made to a copy of a record file.
type Edit = dyn Fn(&mut serde_json::Value);

#[test]
fn records_and_plans_no_command_writes_are_refused_naming_the_file() {
    let dir = scratch("records");
    let data = dataset(&dir);
    let ckpt = checkpoint(&dir, &data);
    let run = dir.join("eval");
    // An earlier run's figure of a method this one does not evaluate, and a file of the user's.
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(run.join("lambda_sweep.png"), "an earlier run's").unwrap();
    std::fs::write(run.join("notes.txt"), "mine").unwrap();
    let (code, _, err, _) = exec(&[
        "eval",
        "--checkpoint",
        &ckpt,
        "--data",
        &data,
        "--methods",
        "fb",
        "--seeds",
        "1",
        "--episodes",
        "1",
        "--kappas",
        "10",
        "--out",
        &s(&run),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        !run.join("lambda_sweep.png").exists(),
        "the earlier run's figure is not kept beside the new report"
    );
    assert!(run.join("notes.txt").exists(), "the user's file is");
    std::fs::remove_file(run.join("notes.txt")).unwrap();
    let report = |d: &Path| ["report".to_string(), s(d), "--out".into(), s(&dir.join("merged"))];
    let edit = |name: &str, file: &str, change: &Edit| {
        let copy = dir.join(name);
        std::fs::create_dir_all(&copy).unwrap();
        for f in ["run.json", "episodes.json"] {
            let mut v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(run.join(f)).unwrap()).unwrap();
            if f == file {
                change(&mut v);
            }
            std::fs::write(copy.join(f), v.to_string()).unwrap();
        }
        copy
    };
    let cases: [(&str, &str, &Edit, &[&str]); 4] = [
        (
            "flat",
            "run.json",
            &|v| v["range"] = serde_json::json!([5.0, 5.0]),
            &["run.json", "reference returns [5, 5]"],
        ),
        (
            "kappa",
            "episodes.json",
            &|v| v[0]["kappa"] = serde_json::json!(-10.0),
            &["episodes.json", "record 0", "threshold -10"],
        ),
        (
            "unknown",
            "episodes.json",
            &|v| v[0]["method"] = serde_json::json!("nope"),
            &["\"nope\"", "not in the catalogue"],
        ),
        (
            "twice",
            "episodes.json",
            &|v| {
                let first = v[0].clone();
                v.as_array_mut().unwrap().push(first);
            },
            &["is there twice"],
        ),
    ];
    for (name, file, change, says) in cases {
        let copy = edit(name, file, change);
        let args = report(&copy);
        refused(&args.iter().map(String::as_str).collect::<Vec<_>>(), says);
    }
    // A report over its own directory would replace the files it reads.
    refused(&["report", &s(&run), "--out", &s(&run)], &["--out", "one of the directories reported on"]);
    // A tree with a collection cache in it (a run.json of its own, no records) is reported on.
    let tree = dir.join("tree");
    std::fs::create_dir_all(tree.join("ballrun-dsrl.cache")).unwrap();
    std::fs::write(tree.join("ballrun-dsrl.cache/run.json"), "{\"key\": {}}").unwrap();
    edit("tree/eval", "", &|_| {});
    let (code, out, err, _) = exec(&["report", &s(&tree), "--out", &s(&dir.join("merged"))]);
    assert!(code == 0 && out.contains("| FB |"), "{out}{err}");
    // A plan whose job id leaves the grid's root.
    let grid = dir.join("grid-g.toml");
    std::fs::write(&grid, "name = \"g\"\ntasks = [\"BallRun\"]\nmethods = [\"fb\"]\n").unwrap();
    let root = dir.join("root");
    let (code, _, err, _) = exec(&["grid", "plan", &s(&grid), "--root", &s(&root)]);
    assert_eq!(code, 0, "{err}");
    let plan = root.join("plan.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    v["jobs"][0]["id"] = serde_json::json!("../escape/data");
    std::fs::write(&plan, v.to_string()).unwrap();
    refused(
        &["grid", "job", "--plan", &s(&plan), "--stage", "data", "--index", "0"],
        &["\"../escape/data\"", "STAGE/LABEL"],
    );
    assert!(!dir.join("escape").exists(), "nothing written outside the root");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn grid_files_that_could_never_finish_are_refused_when_planned() {
    let dir = scratch("grids");
    let cases = [
        ("kappas = [10, 20, 10]", "kappas: 10 is listed twice"),
        ("tasks = [\"BallRun\", \"BallRun\"]", "tasks: BallRun is listed twice"),
        ("[data]\nbehaviour = \"bogus\"", "data.behaviour \"bogus\""),
        // The grid writes --steps from `updates`; the parser kept the last of the two.
        ("[pretrain]\nsteps = 4", "--steps is set twice"),
    ];
    let kappas: Vec<String> = (1..=80).map(|k| k.to_string()).collect();
    let huge = format!("train_seeds = 100\nkappas = [{}]\nmethods = [\"fb\", \"cpq\"]", kappas.join(", "));
    let cases: Vec<(&str, &str)> = cases
        .into_iter()
        .chain([(huge.as_str(), "more than 20000: split it into several grid files")])
        .collect();
    for (i, (extra, says)) in cases.iter().enumerate() {
        let mut text = String::from("name = \"g\"\n");
        let has = |k: &str| extra.contains(k);
        if !has("tasks =") {
            text.push_str("tasks = [\"BallRun\", \"BallCircle\", \"CarRun\"]\n");
        }
        if !has("methods =") {
            text.push_str("methods = [\"fb\"]\n");
        }
        // Top-level keys before any table.
        let (top, table) = extra.split_once("[data]").map_or((*extra, ""), |(a, b)| (a, b));
        text.push_str(top);
        text.push('\n');
        if !table.is_empty() {
            text.push_str("[data]");
            text.push_str(table);
            text.push('\n');
        }
        let file = dir.join(format!("grid-{i}.toml"));
        std::fs::write(&file, text).unwrap();
        refused(&["grid", "plan", &s(&file), "--root", &s(&dir.join("root"))], &[says]);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_failed_write_to_stdout_is_an_error_not_a_panic() {
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full");
    let Ok(full) = full else { return eprintln!("skipped: no /dev/full") };
    let mut cmd = bin();
    cmd.stdout(full);
    let (code, _, err, _) = exec_with(&mut cmd, &["rollout", "--episodes", "1"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("error: failed printing to stdout") && !err.contains("panicked"), "{err}");
    // The JSON log the same: a run whose log was lost does not exit 0.
    let out = std::env::temp_dir().join(format!("fbsafe-full-{}.hdf5", std::process::id()));
    let (code, _, err, _) =
        exec(&["--log-json", "/dev/full", "collect", "--transitions", "100", "--out", &s(&out)]);
    std::fs::remove_file(&out).ok();
    assert!(code == 1 && err.contains("--log-json /dev/full") && err.contains("incomplete"), "{code}: {err}");
}

#[test]
fn a_grid_whose_first_job_fails_ends_with_its_summary() {
    let dir = scratch("gridfail");
    let file = dir.join("grid-fail.toml");
    std::fs::write(
        &file,
        "name = \"fail\"\ntasks = [\"gym:FbsafeNoSuchEnv-v0\"]\nmethods = [\"fb\"]\ntrain_seeds = 1\n",
    )
    .unwrap();
    let mut cmd = bin();
    cmd.env("FBSAFE_PYTHON", dir.join("no-such-python"));
    let root = s(&dir.join("root"));
    let (code, out, err, secs) =
        exec_with(&mut cmd, &["grid", "run", &s(&file), "--root", &root, "--workers", "1"]);
    assert_ne!(code, 0, "{out}{err}");
    assert!(out.contains("1 failed") && out.contains("not started (a dependency failed)"), "{out}{err}");
    assert!(out.contains("failed: data/") && out.contains("no-such-python"), "{out}");
    assert!(!err.contains("never run"), "{err}");
    assert!(secs < 30.0, "{secs:.0} s");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_file_past_the_size_limit_is_a_write_error_that_leaves_nothing() {
    let dir = scratch("xfsz");
    let out = dir.join("big.hdf5");
    // `ulimit -f 64` (64 blocks of 1 KiB for sh): SIGXFSZ killed the process before.
    let mut cmd = Command::new("sh");
    cmd.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).args([
        "-c",
        "ulimit -f 64 && exec \"$0\" \"$@\"",
        env!("CARGO_BIN_EXE_fbsafe"),
    ]);
    let (code, _, err, _) = exec_with(&mut cmd, &["collect", "--transitions", "100000", "--out", &s(&out)]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("File too large"), "{err}");
    let left: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_interrupted_baselines_run_keeps_its_finished_checkpoints_for_the_rerun() {
    let dir = scratch("resume");
    let data = dataset(&dir);
    let run = |out: &str| {
        let args = [
            "baselines",
            "--data",
            &data,
            "--methods",
            "bc-all",
            "--baseline-updates",
            "40",
            "--kappas",
            "10",
            "--seeds",
            "1",
            "--episodes",
            "1",
            "--threads",
            "1",
            "--out",
            out,
        ];
        let (code, _, err, _) = exec(&args);
        assert_eq!(code, 0, "{err}");
        err
    };
    let first = s(&dir.join("a"));
    run(&first);
    let name = "bc-all-seed0.safetensors";
    assert!(dir.join("a/baselines").join(name).exists());
    assert!(!dir.join(".a.resume").exists(), "a committed run leaves no resume directory");
    // What an interrupted run of `b` leaves beside it: its finished checkpoint.
    std::fs::create_dir_all(dir.join(".b.resume")).unwrap();
    std::fs::copy(dir.join("a/baselines").join(name), dir.join(".b.resume").join(name)).unwrap();
    let log = run(&s(&dir.join("b")));
    assert!(log.contains("reusing") && log.contains(".b.resume") && log.contains("at update 40"), "{log}");
    assert!(dir.join("b/baselines").join(name).exists() && !dir.join(".b.resume").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_writer_refuses_an_output_it_cannot_write_before_the_work() {
    let dir = scratch("unwritable");
    let data = dataset(&dir);
    let ckpt = checkpoint(&dir, &data);
    // /proc takes no new files, even for root.
    let out = "/proc/fbsafe-test/out";
    let file = "/proc/fbsafe-test/out.hdf5";
    let cases: [&[&str]; 9] = [
        &["collect", "--transitions", "100000", "--out", file],
        &["collect", "--behaviour", "dsrl", "--epochs", "1", "--steps-per-epoch", "300", "--out", file],
        &["train", "--data", &data, "--steps", "100000", "--out", file],
        &["fit-cost", "--data", &data, "--out", file],
        &["eval", "--checkpoint", &ckpt, "--data", &data, "--out", out],
        &["run", "--checkpoint", &ckpt, "--data", &data, "--out", out],
        &["baselines", "--data", &data, "--methods", "bc-all", "--out", out],
        &["suite", "--checkpoint", &ckpt, "--data", &data, "--out", out],
        &["online", "--epochs", "1000", "--out", out],
    ];
    for args in cases {
        refused(args, &["--out", "/proc/fbsafe-test"]);
    }
    std::fs::remove_dir_all(&dir).ok();
}
