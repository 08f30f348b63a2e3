//! `fbsafe grid` and `fbsafe report` through the binary: a tiny grid planned, run with two
//! workers, rerun (nothing to do), interrupted and resumed, a failing job reported while the
//! others carry on, the Slurm scripts written (and, where Slurm is installed, submitted to it),
//! and bad grids refused before anything starts.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> &'static str {
    concat!(env!("CARGO_MANIFEST_DIR"), "/..")
}

/// (exit code, stdout, stderr, seconds).
fn fbsafe(args: &[&str]) -> (i32, String, String, f64) {
    let started = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_fbsafe"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run fbsafe");
    let code = out.status.code().unwrap_or(-1);
    assert!(code != 101 && code != 70 && code != -1, "{args:?} crashed ({code})");
    (
        code,
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
        started.elapsed().as_secs_f64(),
    )
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fbsafe-grid-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

/// A grid file in `dir` with `tasks` and pre-training `updates` (tiny preset).
fn grid_file(dir: &Path, tasks: &str, updates: u32) -> String {
    let path = dir.join("grid.toml");
    std::fs::write(
        &path,
        format!(
            "name = \"t\"\ntasks = [{tasks}]\ntrain_seeds = 2\nmethods = [\"fb\", \"fb+layer\", \"bc-all\", \"bc-safe\"]\n\
             kappas = [20, 40]\nseeds = 1\nepisodes = 2\n[data]\ntransitions = 3000\n\
             [pretrain]\nupdates = {updates}\npreset = \"tiny\"\n[baselines]\nupdates = 5\nbatch = 32\n\
             [resources]\ntime_minutes = 10\n"
        ),
    )
    .unwrap();
    s(&path)
}

fn markers(root: &Path) -> usize {
    let mut n = 0;
    for stage in std::fs::read_dir(root).unwrap().flatten() {
        if let Ok(jobs) = std::fs::read_dir(stage.path()) {
            n += jobs.flatten().filter(|j| j.path().join("job.json").exists()).count();
        }
    }
    n
}

#[test]
fn a_grid_runs_with_two_workers_merges_and_a_rerun_does_nothing() {
    let dir = scratch("run");
    let file = s(Path::new(root()).join("experiments/grid-tiny.toml").as_path());
    let groot = s(&dir.join("root"));
    let (code, plan, err, _) = fbsafe(&["grid", "plan", &file, "--root", &groot]);
    assert_eq!(code, 0, "{err}");
    assert!(plan.contains("14 jobs, 0 done") && plan.contains("estimate"), "{plan}");
    assert!(plan.lines().filter(|l| l.starts_with("todo  ")).all(|l| l.contains(" fbsafe ")), "{plan}");
    let (code, out, err, _) = fbsafe(&["grid", "run", &file, "--root", &groot, "--workers", "2"]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(out.contains("14 jobs run, 0 done before, 0 failed"), "{out}");
    let report =
        out.lines().find_map(|l| l.strip_prefix("merged report: ")).expect("the merged report's path");
    let text = std::fs::read_to_string(report).unwrap();
    for label in ["| FB |", "| FB + layer (margin 0.1) |", "| BC-All |", "| BC-Safe |"] {
        assert!(text.contains(label), "{label} missing from\n{text}");
    }
    assert!(text.contains("Averaged over kappa 20 / 40"), "{text}");
    // Both pre-training seeds are in each row, and the rows say what each method trained on.
    let rows: Vec<&str> = text.lines().filter(|l| l.starts_with("| FB | neither | ")).collect();
    assert_eq!(rows.len(), 2, "FB at kappa 20 and 40:\n{text}");
    assert!(rows.iter().all(|l| l.trim_end().ends_with("| 2 |")), "{text}");
    assert!(text.contains("| BC-Safe | costs | 20 |"), "{text}");
    let (code, again, _, secs) = fbsafe(&["grid", "run", &file, "--root", &groot, "--workers", "2"]);
    assert_eq!(code, 0);
    assert!(again.contains("nothing to do: all 14 jobs"), "{again}");
    assert!(secs < 1.0, "a finished grid took {secs:.2} s to say so");
    let (_, plan, _, _) = fbsafe(&["grid", "plan", &file, "--root", &groot]);
    assert!(plan.contains("14 done"), "{plan}");
    // The merged report again, by hand, over the grid's root.
    let (code, merged, err, _) = fbsafe(&["report", &groot, "--out", &s(&dir.join("merged"))]);
    assert_eq!(code, 0, "{err}");
    assert!(merged.contains("8 runs"), "{merged}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_interrupted_grid_leaves_no_child_and_resumes() {
    let dir = scratch("resume");
    let file = grid_file(&dir, "\"BallRun\"", 1500);
    let groot = dir.join("root");
    let mut child = Command::new(env!("CARGO_BIN_EXE_fbsafe"))
        .args(["grid", "run", &file, "--root", &s(&groot), "--workers", "1"])
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait until some jobs are done and a pre-training job is running, then interrupt.
    let deadline = Instant::now() + Duration::from_secs(120);
    while !(groot.join("pretrain").exists() && markers(&groot) >= 2) {
        assert!(Instant::now() < deadline, "the grid made no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
    let before = markers(&groot);
    Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(143), "128 + SIGTERM");
    // No job of the grid outlives it: no process runs in its root.
    let canon = std::fs::canonicalize(&groot).unwrap();
    for p in std::fs::read_dir("/proc").unwrap().flatten() {
        if let Ok(cwd) = std::fs::read_link(p.path().join("cwd")) {
            assert_ne!(
                cwd,
                canon,
                "process {} still runs in the grid's root",
                p.file_name().to_string_lossy()
            );
        }
    }
    assert!(markers(&groot) < 14, "the grid finished before the interrupt");
    let (code, out, err, _) = fbsafe(&["grid", "run", &file, "--root", &s(&groot), "--workers", "2"]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(markers_before(&out) >= before, "{out}");
    assert_eq!(markers(&groot), 14);
    std::fs::remove_dir_all(&dir).ok();
}

/// The "N done before" of a grid run's summary.
fn markers_before(out: &str) -> usize {
    out.split(" done before")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0)
}

#[test]
fn a_failing_job_is_reported_and_blocks_only_its_dependents() {
    let dir = scratch("fail");
    let file = grid_file(&dir, "\"BallRun\", \"gym:NoSuchEnvironment-v0\"", 5);
    let groot = dir.join("root");
    let (code, out, err, _) = fbsafe(&["grid", "run", &file, "--root", &s(&groot), "--workers", "2"]);
    assert_eq!(code, 1, "{out}\n{err}");
    let failed = out
        .lines()
        .find(|l| l.starts_with("failed: data/gym-NoSuchEnvironment-v0"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(failed.contains("log: "), "{failed}");
    assert!(out.contains("not started (a dependency failed)"), "{out}");
    assert!(err.contains("a rerun retries them"), "{err}");
    // BallRun's jobs all ran; only the merged report waits on the failed task.
    let evals = std::fs::read_dir(groot.join("eval")).unwrap().flatten();
    let done: Vec<_> = evals.filter(|e| e.path().join("job.json").exists()).collect();
    assert_eq!(done.len(), 2, "BallRun's two eval jobs");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn slurm_scripts_are_job_arrays_with_afterok_dependencies() {
    let dir = scratch("slurm");
    let file = s(Path::new(root()).join("experiments/grid-tiny.toml").as_path());
    let groot = dir.join("root");
    let (code, out, err, _) = fbsafe(&["grid", "slurm", &file, "--root", &s(&groot)]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("submit with: bash"), "{out}");
    let read = |f: &str| std::fs::read_to_string(groot.join("slurm").join(f)).unwrap();
    let pretrain = read("pretrain.sbatch");
    assert!(pretrain.contains("#SBATCH --array=0-1") && pretrain.contains("#SBATCH --time=10"), "{pretrain}");
    assert!(pretrain.contains("grid job --plan") && pretrain.contains("--stage pretrain"), "{pretrain}");
    assert!(read("baselines.sbatch").contains("#SBATCH --array=0-5"));
    assert!(!pretrain.contains("--partition"), "no partition named, none asked for");
    let submit = read("submit.sh");
    assert!(submit.contains("data=$(sbatch --parsable data.sbatch)"), "{submit}");
    assert!(
        submit.contains("eval=$(sbatch --parsable --dependency=afterok:${fit_cost}:${pretrain} eval.sbatch)"),
        "{submit}"
    );
    assert!(submit.contains("--dependency=afterok:${baselines}:${eval} report.sbatch"), "{submit}");
    // One job by hand, as a Slurm task would run it: its dependency is not done yet.
    let plan = s(&groot.join("plan.json"));
    let (code, _, err, _) = fbsafe(&["grid", "job", "--plan", &plan, "--stage", "pretrain", "--index", "0"]);
    assert_eq!(code, 1);
    assert!(err.contains("which is not done"), "{err}");
    let (code, out, err, _) = fbsafe(&["grid", "job", "--plan", &plan, "--stage", "data", "--index", "0"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("done in"), "{out}");
    let (_, out, _, _) = fbsafe(&["grid", "job", "--plan", &plan, "--stage", "data", "--index", "0"]);
    assert!(out.contains("is done already"), "{out}");
    let (code, _, err, _) = fbsafe(&["grid", "job", "--plan", &plan, "--stage", "data", "--index", "7"]);
    assert!(code == 1 && err.contains("stage data has 1 jobs"), "{err}");
    // Submitted for real only where asked (CI starts a single-node Slurm with
    // scripts/slurm-local.sh and sets FBSAFE_SLURM_TEST), never to a cluster by surprise.
    let ci = std::env::var("CI").is_ok_and(|v| v == "true");
    if std::env::var("FBSAFE_SLURM_TEST").is_ok_and(|v| v == "1") {
        assert!(which("sbatch"), "FBSAFE_SLURM_TEST=1 but sbatch is not on PATH");
        submit_to_slurm(&groot);
    } else if ci {
        panic!(
            "under CI=true the Slurm path must run: start scripts/slurm-local.sh and set FBSAFE_SLURM_TEST=1"
        );
    } else {
        eprintln!("skipping the submission to Slurm: set FBSAFE_SLURM_TEST=1 after scripts/slurm-local.sh");
    }
    std::fs::remove_dir_all(&dir).ok();
}

fn which(program: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {program}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Submits the arrays to the local Slurm and waits for the merged report (CI starts a
/// single-node Slurm for this; FBSAFE_SLURM_TEST makes a missing one an error).
fn submit_to_slurm(groot: &Path) {
    let out = Command::new("bash").arg(groot.join("slurm/submit.sh")).output().unwrap();
    assert!(out.status.success(), "submit.sh: {}", String::from_utf8_lossy(&out.stderr));
    let submitted = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(submitted.contains("report: job"), "{submitted}");
    let deadline = Instant::now() + Duration::from_secs(240);
    loop {
        let reports: Vec<PathBuf> = std::fs::read_dir(groot.join("report"))
            .map(|d| d.flatten().map(|e| e.path().join("job.json")).filter(|p| p.exists()).collect())
            .unwrap_or_default();
        if !reports.is_empty() {
            let dir = reports[0].parent().unwrap();
            let text = std::fs::read_to_string(dir.join("report.md")).unwrap();
            assert!(text.contains("| BC-Safe |") && text.contains("| FB + layer (margin 0.1) |"), "{text}");
            return;
        }
        if Instant::now() > deadline {
            let logs = std::fs::read_dir(groot.join("slurm/logs"))
                .map(|d| d.flatten().map(|e| e.file_name().to_string_lossy().to_string()).collect::<Vec<_>>())
                .unwrap_or_default();
            let queue =
                Command::new("squeue").output().map(|o| String::from_utf8_lossy(&o.stdout).to_string());
            panic!("the Slurm grid did not finish in 240 s; logs {logs:?}; squeue {queue:?}");
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

#[test]
fn bad_grids_and_reports_are_refused_before_anything_starts() {
    let dir = scratch("bad");
    let write = |name: &str, body: &str| {
        let p = dir.join(name);
        std::fs::write(&p, body).unwrap();
        s(&p)
    };
    let base = "name = \"b\"\nseeds = 1\nepisodes = 1\n";
    let unknown_task = write("t.toml", &format!("{base}tasks = [\"BallRnu\"]\nmethods = [\"fb\"]\n"));
    let unknown_method =
        write("m.toml", &format!("{base}tasks = [\"BallRun\"]\nmethods = [\"fb\", \"cqp\"]\n"));
    let typo = write("k.toml", &format!("{base}tasks = [\"BallRun\"]\nmethods = [\"fb\"]\nepisode = 3\n"));
    let groot = s(&dir.join("root"));
    for (file, says) in [
        (&unknown_task, "unknown environment \"BallRnu\""),
        (&unknown_method, "\"cqp\""),
        (&typo, "unknown field `episode`"),
    ] {
        let (code, _, err, _) = fbsafe(&["grid", "run", file, "--root", &groot]);
        assert_eq!(code, 1, "{file}");
        assert!(err.contains(says), "{says:?} not in {err}");
        assert!(!dir.join("root").exists(), "{file}: something was started");
    }
    let good = s(Path::new(root()).join("experiments/grid-tiny.toml").as_path());
    let (code, _, err, _) = fbsafe(&["grid", "run", &good, "--root", &groot, "--workers", "0"]);
    assert!(code == 1 && err.contains("--workers") && err.contains("1..=1024"), "{err}");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let (code, _, err, _) = fbsafe(&["report", &s(&empty)]);
    assert!(code == 1 && err.contains("no records under"), "{err}");
    let (code, _, err, _) = fbsafe(&["report", &s(&dir.join("missing"))]);
    assert!(code == 1 && err.contains("no such directory"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn runs_that_differ_in_a_setting_are_merged_only_when_grouped() {
    let dir = scratch("group");
    let data = s(&dir.join("d.hdf5"));
    let (code, _, err, _) = fbsafe(&["collect", "--transitions", "2000", "--out", &data]);
    assert_eq!(code, 0, "{err}");
    for (seed, updates) in [("0", "4"), ("1", "6")] {
        let out = s(&dir.join(format!("bc-{seed}")));
        let args = ["baselines", "--data", &data, "--methods", "bc-all", "--kappas", "20", "--seeds", "1"];
        let more = [
            "--episodes",
            "1",
            "--baseline-updates",
            updates,
            "--baseline-batch",
            "16",
            "--seed",
            seed,
            "--out",
            &out,
        ];
        let (code, _, err, _) = fbsafe(&[&args[..], &more[..]].concat());
        assert_eq!(code, 0, "{err}");
    }
    let (a, b) = (s(&dir.join("bc-0")), s(&dir.join("bc-1")));
    let merged = s(&dir.join("merged"));
    let (code, _, err, _) = fbsafe(&["report", &a, &b, "--out", &merged]);
    assert_eq!(code, 1);
    assert!(
        err.contains("differ in baselines.updates (4 vs 6)") && err.contains("--group-by baselines.updates"),
        "{err}"
    );
    let (code, out, err, _) =
        fbsafe(&["report", &a, &b, "--out", &merged, "--group-by", "baselines.updates"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("## BallRun (baselines.updates = 4)")
            && out.contains("## BallRun (baselines.updates = 6)"),
        "{out}"
    );
    // CDT's budget is no setting of BC-All's: it neither splits nor labels its rows.
    let (code, out, err, _) = fbsafe(&[
        "report",
        &a,
        &b,
        "--out",
        &merged,
        "--group-by",
        "baselines.updates,baselines.cdt_updates",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("## BallRun (baselines.updates = 4)\n") && !out.contains("cdt_updates ="), "{out}");
    let (code, _, err, _) = fbsafe(&["report", &a, "--group-by", "no.such", "--out", &merged]);
    assert!(code == 1 && err.contains("no run has that setting"), "{err}");
    // The same run twice would count its episodes twice.
    let (code, _, err, _) = fbsafe(&["report", &a, &a, "--out", &merged]);
    assert!(code == 1 && err.contains("the same run twice"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn published_results_outlive_the_root_and_refuse_other_data() {
    let dir = scratch("results");
    let results = dir.join("results");
    let path = dir.join("grid.toml");
    std::fs::write(
        &path,
        format!(
            "name = \"r\"\ntasks = [\"BallRun\"]\ntrain_seeds = 1\nmethods = [\"fb\", \"bc-all\"]\nkappas = [20]\n\
             seeds = 1\nepisodes = 2\nresults = \"{}\"\n[data]\ntransitions = 2000\n[pretrain]\nupdates = 5\n\
             preset = \"tiny\"\n[baselines]\nupdates = 6\ncurve = [3]\nbatch = 16\n[resources]\ntime_minutes = 10\n",
            s(&results)
        ),
    )
    .unwrap();
    let file = s(&path);
    let groot = s(&dir.join("root"));
    let (code, out, err, _) = fbsafe(&["grid", "run", &file, "--root", &groot]);
    assert_eq!(code, 0, "{out}\n{err}");
    // The curve's two points, the second continued from the first's checkpoint.
    let bc: Vec<PathBuf> =
        std::fs::read_dir(results.join("baselines")).unwrap().flatten().map(|e| e.path()).collect();
    assert_eq!(bc.len(), 2, "{bc:?}");
    let second = bc.iter().find(|p| p.to_string_lossy().contains("-u6-")).unwrap();
    let job = std::fs::read_to_string(second.join("job.json")).unwrap();
    assert!(job.contains("--checkpoints-from"), "{job}");
    let log = std::fs::read_to_string(
        Path::new(&groot).join("baselines").join(second.file_name().unwrap()).join("log.txt"),
    )
    .unwrap();
    assert!(log.contains("reusing") && log.contains("at update 3"), "{log}");
    let run = std::fs::read_to_string(second.join("run.json")).unwrap();
    assert!(run.contains("transitions, content "), "the data's hash is recorded: {run}");
    let episodes = std::fs::read_to_string(second.join("episodes.json")).unwrap();
    assert_eq!(episodes.lines().count(), 2 + 2, "one record per line: {episodes}");
    assert!(results.join("report/report.md").is_file() && results.join("report/job.json").is_file());
    let figures = std::fs::read_dir(results.join("report")).unwrap().flatten();
    assert!(
        figures.filter(|e| e.path().join("bars.svg").is_file()).count() >= 2,
        "each row's figure is published"
    );
    let data: Vec<PathBuf> =
        std::fs::read_dir(results.join("data")).unwrap().flatten().map(|e| e.path()).collect();
    assert_eq!(std::fs::read_to_string(data[0].join("data.hash")).unwrap().trim().len(), 16);
    // A new machine: the root is gone, the results are all there is, and nothing is left to do.
    std::fs::remove_dir_all(&groot).unwrap();
    let (code, out, err, _) = fbsafe(&["grid", "run", &file, "--root", &groot]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("nothing to do"), "{out}");
    let (code, merged, err, _) = fbsafe(&[
        "report",
        &s(&results),
        "--group-by",
        "baselines.updates",
        "--out",
        &s(&dir.join("merged")),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(merged.contains("3 runs"), "{merged}");
    // A job made again from data that differs from what its published results were made from
    // is refused, and its published results stay.
    let run_json = second.join("run.json");
    let edited = run.replace("content ", "content 0");
    std::fs::write(&run_json, &edited).unwrap();
    std::fs::remove_file(second.join("job.json")).unwrap();
    let (code, out, _, _) = fbsafe(&["grid", "run", &file, "--root", &groot]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("holds results of other data"), "{out}");
    assert_eq!(std::fs::read_to_string(&run_json).unwrap(), edited);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn only_runs_the_named_methods_and_what_they_read() {
    let dir = scratch("only");
    let file = grid_file(&dir, "\"BallRun\"", 5);
    let groot = dir.join("root");
    let (code, out, err, _) = fbsafe(&["grid", "run", &file, "--root", &s(&groot), "--only", "bc-all"]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(out.contains("3 jobs run"), "the data and BC-All at two seeds: {out}");
    assert!(!groot.join("pretrain").exists() && !groot.join("report").exists());
    let (code, _, err, _) = fbsafe(&["grid", "run", &file, "--root", &s(&groot), "--only", "cpq"]);
    assert!(code == 1 && err.contains("not one of the grid's methods"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
