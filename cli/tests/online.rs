//! `fbsafe collect --behaviour dsrl` and `fbsafe online` end to end at CI size: the file, its
//! figures, the cache, h5py reading the file, and every bad input refused before any work.

use std::path::PathBuf;
use std::process::Command;

mod common;
use common::fbsafe;

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fbsafe-online-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A Python with h5py (the workspace's `.venv` or `FBSAFE_PYTHON`); under CI it must exist.
fn python() -> Option<PathBuf> {
    let candidate = std::env::var_os("FBSAFE_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python"));
    let ok = Command::new(&candidate).args(["-c", "import h5py"]).output().is_ok_and(|o| o.status.success());
    if ok {
        return Some(candidate);
    }
    assert!(
        std::env::var("CI").map_or(true, |v| v != "true"),
        "CI needs the .venv with h5py ({})",
        candidate.display()
    );
    eprintln!("SKIPPED: the h5py check: no Python with h5py at {}", candidate.display());
    None
}

const TINY: [&str; 10] = [
    "--epochs",
    "3",
    "--steps-per-epoch",
    "400",
    "--buffer",
    "12",
    "--cost-limits",
    "5,60",
    "--ramp-epochs",
    "1,2",
];

#[test]
fn dsrl_collection_writes_the_file_its_figures_and_a_reusable_cache() {
    let dir = temp("dsrl");
    let (out, cache) = (dir.join("ballrun.hdf5"), dir.join("cache"));
    let (out_s, cache_s) = (out.to_str().unwrap(), cache.to_str().unwrap());
    let mut args =
        vec!["collect", "--env", "BallRun", "--behaviour", "dsrl", "--out", out_s, "--cache", cache_s];
    args.extend(TINY);
    let (ok, stdout, err) = fbsafe(&args);
    assert!(ok, "{err}");
    assert!(stdout.contains("DSRL-style episodes") && stdout.contains("R_max"), "{stdout}");
    for f in ["ballrun-episodes.png", "ballrun-training.png", "cache/run.json", "cache/buffer.hdf5"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let data = datasets::load(&out).unwrap();
    let eps = data.episodes();
    assert!(!eps.is_empty() && eps.len() <= 12, "{} episodes", eps.len());
    assert!(data.rewards().iter().any(|&r| r != 0.0) && data.costs().iter().all(|&c| c == 0.0 || c == 1.0));
    // Again: the cache is reused (no training), the same file comes out.
    let (ok, stdout2, err) = fbsafe(&args);
    assert!(ok, "{err}");
    assert!(stdout2.contains("reusing the training run"), "{stdout2}");
    assert_eq!(datasets::load(&out).unwrap(), data);
    // The cache of another env is refused, nothing written.
    let other = dir.join("car.hdf5");
    let mut car = vec![
        "collect",
        "--env",
        "CarRun",
        "--behaviour",
        "dsrl",
        "--out",
        other.to_str().unwrap(),
        "--cache",
        cache_s,
    ];
    car.extend(TINY);
    let (ok, _, err) = fbsafe(&car);
    assert!(!ok && err.contains("a run of BallRun"), "{err}");
    assert!(!other.exists());
    // Other settings are named, each with the cached and the asked value.
    let mut seeded = args.clone();
    seeded.extend(["--seed", "7"]);
    let (ok, _, err) = fbsafe(&seeded);
    assert!(!ok && err.contains("trained with other settings (config.seed 0 (this run: 7))"), "{err}");
    if let Some(py) = python() {
        let code = "import h5py, sys; f = h5py.File(sys.argv[1]); print(sorted(f.keys()), f['rewards'].shape[0], f['costs'].dtype)";
        let o = Command::new(py).args(["-c", code, out_s]).output().unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(
            text.contains("'rewards'") && text.contains("'costs'") && text.contains(&data.len().to_string()),
            "{text}"
        );
    }
}

/// `--fsrl-stale-first-obs`: the file carries FSRL's collector quirk, and a command loading it
/// says so; without the flag no episode starts stale.
#[test]
fn the_fsrl_quirk_reaches_the_file_and_loading_it_warns() {
    let dir = temp("quirk");
    let count = |stale: bool| {
        let out = dir.join(format!("ballrun-{stale}.hdf5"));
        let mut args =
            vec!["collect", "--env", "BallRun", "--behaviour", "dsrl", "--out", out.to_str().unwrap()];
        args.extend(TINY);
        // Hold every episode, so the episodes the stale ones start from are in the file too.
        args.extend(["--buffer", "100"]);
        if stale {
            args.push("--fsrl-stale-first-obs");
        }
        let (ok, _, err) = fbsafe(&args);
        assert!(ok, "{err}");
        (datasets::load(&out).unwrap().stale_starts(), out)
    };
    let (none, _) = count(false);
    let (some, file) = count(true);
    assert_eq!(none, 0);
    assert!(some > 0, "no stale start in the file");
    let costs = dir.join("costs.safetensors");
    let (ok, _, err) = fbsafe(&[
        "fit-cost",
        "--env",
        "BallRun",
        "--data",
        file.to_str().unwrap(),
        "--members",
        "2",
        "--out",
        costs.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(err.contains(&format!("{some} of")) && err.contains("FSRL's collector quirk"), "{err}");
}

#[test]
fn merged_caches_join_the_buffer_before_the_filters() {
    let dir = temp("merge");
    let tiny = |seed: &str, cache: &str, extra: &[&str]| {
        let out = dir.join(format!("{cache}.hdf5"));
        let mut args =
            vec!["collect", "--env", "BallRun", "--behaviour", "dsrl", "--seed", seed, "--threads", "1"];
        args.extend(TINY);
        let (cache, out) = (dir.join(cache), out.to_str().unwrap().to_string());
        let cache = cache.to_str().unwrap().to_string();
        args.extend(["--cache", &cache, "--out", &out]);
        args.extend(extra);
        let result = fbsafe(&args);
        (result, datasets::load(&out).ok())
    };
    let ((ok, _, err), first) = tiny("1", "first", &[]);
    assert!(ok, "{err}");
    let first = first.unwrap().episodes().len();
    let ((ok, _, err), alone) = tiny("2", "second", &[]);
    assert!(ok, "{err}");
    let alone = alone.unwrap().episodes().len();
    let first_dir = dir.join("first");
    let first_s = first_dir.to_str().unwrap();
    let ((ok, stdout, err), both) = tiny("2", "second", &["--merge-caches", first_s]);
    assert!(ok, "{err}");
    assert!(stdout.contains("reusing the training run") && stdout.contains("merged: "), "{stdout}");
    assert!(stdout.contains("(3 epochs, the ramp 5 -> 60, seed 1)"), "{stdout}");
    assert_eq!(both.unwrap().episodes().len(), first + alone, "the cost cut keeps every tiny episode");
    // A cache named twice, a missing one, or another env's: refused before any training.
    let missing = dir.join("none");
    let cases = [
        (vec!["--merge-caches", first_s, "--merge-caches", first_s], "named twice"),
        (vec!["--merge-caches", missing.to_str().unwrap()], "no cache there"),
    ];
    for (extra, expect) in cases {
        let ((ok, _, err), _) = tiny("3", "third", &extra);
        assert!(!ok && err.contains(expect), "{extra:?}: {err}");
        assert!(!dir.join("third").exists(), "{extra:?} trained before refusing");
    }
    let ((ok, _, err), _) = tiny("1", "first", &["--merge-caches", first_s]);
    assert!(!ok && err.contains("named twice"), "{err}");
}

#[test]
fn bad_dsrl_inputs_are_refused_naming_the_value() {
    let dir = temp("bad");
    let out = dir.join("x.hdf5");
    let out_s = out.to_str().unwrap();
    let cases: [(&[&str], &str); 5] = [
        (&["--behaviour", "expert"], "unknown behaviour \"expert\""),
        (&["--behaviour", "dsrl", "--cost-limits", "-5,10"], "--cost-limits"),
        (&["--behaviour", "dsrl", "--cost-limits", ""], "--cost-limits"),
        (&["--behaviour", "dsrl", "--algorithm", "sac-lag"], "sac-lag"),
        (&["--behaviour", "dsrl", "--density", "2,5"], "--density"),
    ];
    for (extra, expect) in cases {
        let mut args = vec!["collect", "--env", "BallRun", "--out", out_s];
        args.extend(extra);
        let (ok, _, err) = fbsafe(&args);
        assert!(!ok && err.contains(expect), "{extra:?}: {err}");
        assert!(!out.exists(), "{extra:?} wrote a file");
    }
}

#[test]
fn online_reference_trains_scores_and_writes_its_curve() {
    let dir = temp("ref").join("new");
    let d = dir.to_str().unwrap();
    let args = [
        "online",
        "--env",
        "BallRun",
        "--algorithm",
        "ppo-lag",
        "--epochs",
        "2",
        "--steps-per-epoch",
        "2000",
        "--seeds",
        "2",
        "--episodes",
        "3",
        "--out",
        d,
    ];
    let (ok, stdout, err) = fbsafe(&args);
    assert!(ok, "{err}");
    assert!(
        stdout.contains("| seed | reward | cost | nR | nC |") && stdout.contains("mean over seeds"),
        "{stdout}"
    );
    assert!(dir.join("training.png").exists() && dir.join("online.json").exists());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("online.json")).unwrap()).unwrap();
    assert_eq!(json.as_array().unwrap().len(), 2);
    let (ok, _, err) = fbsafe(&["online", "--cost-limit", "0", "--out", d]);
    assert!(!ok && err.contains("--cost-limit 0"), "{err}");
}

#[test]
fn the_online_bench_summarises_its_seeds_and_refuses_bad_ones() {
    let args =
        ["bench", "online", "--algorithm", "ppo-lag", "--epochs", "1", "--seeds", "2", "--threads", "1"];
    let (ok, stdout, err) = fbsafe(&args);
    assert!(ok, "{err}");
    assert!(stdout.contains("seed 1;") && stdout.contains("final epoch over 2 seed(s)"), "{stdout}");
    for (flag, value) in [("--seeds", "0"), ("--seeds", "21"), ("--env", "Nope")] {
        let (ok, _, err) = fbsafe(&["bench", "online", flag, value]);
        assert!(!ok && err.contains(flag), "{flag} {value}: {err}");
    }
}
