//! A counted fuzz run of every file kind the binary reads: a valid file of each kind is made by
//! the binary, then seeded mutations of it (`jobkit::mutate`: flipped, overwritten, inserted,
//! removed and repeated bytes, truncations) are fed to the command that reads it. Each case must
//! end as a result (exit 0) or a refusal (exit 1 or 2 with an `error:` line), never a panic, an
//! abort, a signal or a hang; the counts are printed per kind.
//!
//! CI runs a few cases per kind; the counted run the reliability chapter quotes is
//!   FBSAFE_FUZZ_CASES=250 cargo test --release -p fbsafe-cli --test fuzz_files -- --nocapture

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

mod common;
use common::{bin, checkpoint, dataset, exec, s, scratch, words};

/// How one mutated file was met.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Outcome {
    Accepted,
    Refused,
    Panic,
    Signal,
    Hang,
    Other,
}

/// Longest a case may take before it counts as a hang.
const HANG: Duration = Duration::from_secs(60);

/// One file kind: the valid file, where a case puts its mutation, and the command that reads it.
struct Kind {
    name: &'static str,
    valid: PathBuf,
    /// The mutated file's name inside the case directory (`dir/NAME`).
    file: &'static str,
    /// Files copied unchanged beside it (a run directory's other file).
    beside: Vec<PathBuf>,
    /// The command, `{F}` the mutated file, `{D}` the case directory.
    args: Vec<String>,
}

/// Runs one case; stdout and stderr go to files, so a chatty command cannot block on a pipe.
fn run_case(args: &[String], case: &Path) -> (Outcome, String) {
    let err_path = case.join("stderr.txt");
    let mut child = bin()
        .args(args)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .spawn()
        .expect("run fbsafe");
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break Some(status);
        }
        if started.elapsed() > HANG {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let err = std::fs::read_to_string(&err_path).unwrap_or_default();
    let outcome = match status.map(|s| s.code()) {
        None => Outcome::Hang,
        Some(_) if err.contains("panicked") => Outcome::Panic,
        Some(None) => Outcome::Signal,
        Some(Some(0)) => Outcome::Accepted,
        Some(Some(1 | 2)) if err.contains("error") => Outcome::Refused,
        Some(Some(_)) => Outcome::Other,
    };
    (outcome, err)
}

/// The valid files, each made by the binary in `dir`.
fn kinds(dir: &Path) -> Vec<Kind> {
    let data = dataset(dir);
    let ckpt = checkpoint(dir, &data);
    let ok = |line: String| {
        let args = words(&line);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, _, err, _) = exec(&args);
        assert_eq!(code, 0, "{line}: {err}");
    };
    let npz = s(&dir.join("d.npz"));
    ok(format!("collect --transitions 2000 --out {npz}"));
    let costs = s(&dir.join("costs.safetensors"));
    ok(format!("fit-cost --data {data} --out {costs}"));
    let protocol = format!("--data {data} --seeds 1 --episodes 1 --kappas 10 --threads 1");
    let eval_args = |extra: &str| words(&format!("eval {protocol} {extra} --out {{D}}/out"));
    let eval = dir.join("eval");
    ok(format!("eval {protocol} --checkpoint {ckpt} --methods fb --out {}", s(&eval)));
    let baselines = dir.join("b");
    let baseline_args = format!("baselines {protocol} --methods bc-all --baseline-updates 40");
    ok(format!("{baseline_args} --out {}", s(&baselines)));
    let grid = dir.join("g.toml");
    let grid_text = "name = \"g\"\ntasks = [\"BallRun\"]\nmethods = [\"fb\"]\n\
                     [data]\ntransitions = 2000\n[pretrain]\nupdates = 4\npreset = \"tiny\"\n";
    std::fs::write(&grid, grid_text).unwrap();
    ok(format!("grid plan {} --root {}", s(&grid), s(&dir.join("root"))));
    let config = dir.join("rollout.toml");
    std::fs::write(&config, "env = \"BallRun\"\nepisodes = 1\nseed = 3\n").unwrap();
    let task = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../tasks/ballrun-hazard-disc.toml"));
    let cache = dir.join("cache");
    let dsrl = "collect --behaviour dsrl --epochs 1 --steps-per-epoch 300 --seed 1";
    ok(format!("{dsrl} --cache {} --out {}", s(&cache), s(&dir.join("x.hdf5"))));
    let train = "train --steps 2 --preset tiny --threads 1 --out {D}/fb.safetensors";
    vec![
        Kind {
            name: "DSRL HDF5 dataset",
            valid: data.clone().into(),
            file: "d.hdf5",
            beside: vec![],
            args: words(&format!("{train} --data {{F}}")),
        },
        Kind {
            name: "NPZ dataset",
            valid: npz.into(),
            file: "d.npz",
            beside: vec![],
            args: words(&format!("{train} --data {{F}}")),
        },
        Kind {
            name: "FB checkpoint",
            valid: ckpt.clone().into(),
            file: "fb.safetensors",
            beside: vec![],
            args: eval_args("--checkpoint {F} --methods fb"),
        },
        Kind {
            name: "cost models",
            valid: costs.into(),
            file: "costs.safetensors",
            beside: vec![],
            args: eval_args(&format!("--checkpoint {ckpt} --cost-models {{F}} --methods fb+layer")),
        },
        Kind {
            name: "task file",
            valid: task,
            file: "task.toml",
            beside: vec![],
            args: words("rollout --env BallRun --episodes 1 --task {F}"),
        },
        Kind {
            name: "run config",
            valid: config,
            file: "rollout.toml",
            beside: vec![],
            args: words("rollout --config {F}"),
        },
        Kind {
            name: "grid file",
            valid: grid,
            file: "g.toml",
            beside: vec![],
            args: words("grid plan {F} --root {D}/root"),
        },
        Kind {
            name: "grid plan",
            valid: dir.join("root/plan.json"),
            file: "plan.json",
            beside: vec![],
            args: words("grid job --plan {F} --stage data --index 0"),
        },
        Kind {
            name: "run.json",
            valid: eval.join("run.json"),
            file: "run.json",
            beside: vec![eval.join("episodes.json")],
            args: words("report {D} --out {D}/merged"),
        },
        Kind {
            name: "episode records",
            valid: eval.join("episodes.json"),
            file: "episodes.json",
            beside: vec![eval.join("run.json")],
            args: words("report {D} --out {D}/merged"),
        },
        Kind {
            name: "baseline checkpoint",
            valid: baselines.join("baselines/bc-all-seed0.safetensors"),
            file: "from/baselines/bc-all-seed0.safetensors",
            beside: vec![],
            args: words(&format!("{baseline_args} --checkpoints-from {{D}}/from --out {{D}}/out")),
        },
        Kind {
            name: "DSRL recipe cache",
            valid: cache.join("run.json"),
            file: "cache/run.json",
            beside: vec![cache.join("buffer.hdf5")],
            args: words(&format!("{dsrl} --cache {{D}}/cache --out {{D}}/x.hdf5")),
        },
    ]
}

/// Writes `bytes` as the kind's file in a fresh case directory, with the files it needs
/// beside it, runs the kind's command there and removes the directory.
fn run_case_of(kind: &Kind, bytes: &[u8], case: &Path) -> (Outcome, String) {
    let file = case.join(kind.file);
    std::fs::create_dir_all(file.parent().unwrap()).unwrap();
    for other in &kind.beside {
        std::fs::copy(other, file.with_file_name(other.file_name().unwrap())).unwrap();
    }
    std::fs::write(&file, bytes).unwrap();
    let args: Vec<String> =
        kind.args.iter().map(|a| a.replace("{F}", &s(&file)).replace("{D}", &s(case))).collect();
    let result = run_case(&args, case);
    std::fs::remove_dir_all(case).ok();
    result
}

fn cases_per_kind() -> u64 {
    std::env::var("FBSAFE_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(3)
}

#[test]
fn mutated_files_of_every_kind_are_results_or_refusals() {
    let dir = scratch("fuzz");
    let cases = cases_per_kind();
    let mut failures = Vec::new();
    println!("| file kind | cases | accepted | refused | panic | signal | hang | other |\n|---|---|---|---|---|---|---|---|");
    for (k, kind) in kinds(&dir).iter().enumerate() {
        let valid = std::fs::read(&kind.valid).unwrap_or_else(|e| panic!("{}: {e}", kind.valid.display()));
        let mut counts = std::collections::BTreeMap::new();
        let (mut named, mut unnamed) = (0, Vec::new());
        // The control: the valid file itself is read (the command is right).
        let (control, err) = run_case_of(kind, &valid, &dir.join(format!("control-{k}")));
        assert_eq!(control, Outcome::Accepted, "{}: the valid file is not read: {err}", kind.name);
        for seed in 0..cases {
            let mutated = jobkit::mutate::mutate(&valid, seed * 1000 + k as u64);
            let (outcome, err) = run_case_of(kind, &mutated, &dir.join(format!("case-{k}-{seed}")));
            *counts.entry(outcome).or_insert(0u64) += 1;
            let file_name = Path::new(kind.file).file_name().unwrap().to_string_lossy();
            if outcome == Outcome::Refused && err.contains(file_name.as_ref()) {
                named += 1;
            } else if outcome == Outcome::Refused && unnamed.len() < 3 {
                unnamed.push(err.lines().find(|l| l.contains("error")).unwrap_or_default().to_string());
            }
            if !matches!(outcome, Outcome::Accepted | Outcome::Refused) {
                failures.push(format!("{} (seed {seed}): {outcome:?}: {}", kind.name, err.trim()));
                std::fs::write(dir.join(format!("failed-{k}-{seed}")), &mutated).ok();
            }
        }
        let n = |o: Outcome| counts.get(&o).copied().unwrap_or(0);
        println!(
            "| {} | {cases} | {} | {} ({named} naming the file) | {} | {} | {} | {} |",
            kind.name,
            n(Outcome::Accepted),
            n(Outcome::Refused),
            n(Outcome::Panic),
            n(Outcome::Signal),
            n(Outcome::Hang),
            n(Outcome::Other)
        );
        for message in unnamed {
            eprintln!("  {}: a refusal that does not name the file: {message}", kind.name);
        }
    }
    assert!(failures.is_empty(), "{} case(s) failed:\n{}", failures.len(), failures.join("\n"));
    std::fs::remove_dir_all(&dir).ok();
}
