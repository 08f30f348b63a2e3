//! Bad input and faults through the built binary: every case a careless user met is refused
//! with a clear message before any long work, nothing panics (exit 101) or aborts (134), no
//! wait on a child outlasts its timeout, an interrupted run keeps its predecessor, and a signal
//! leaves no temporary file and no child behind.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{bin, checkpoint, dataset, exec as fbsafe, refused, s, scratch, words};

#[test]
fn sizes_and_counts_out_of_range_are_refused_before_any_work() {
    let dir = scratch("sizes");
    let data = dataset(&dir);
    let costs = s(&dir.join("c.safetensors"));
    // 1. Panics: a zero hidden width.
    refused(
        &["fit-cost", "--data", &data, "--hidden", "0", "--out", &costs],
        &["--hidden", "1..=4096", "got 0"],
    );
    // 2. Aborts: sizes the machine cannot hold.
    refused(
        &["collect", "--transitions", "1000000000000", "--out", &s(&dir.join("b.hdf5"))],
        &["transitions", "1..="],
    );
    refused(&["collect", "--transitions", "900000000", "--out", &s(&dir.join("b.hdf5"))], &["GiB"]);
    refused(&["fit-cost", "--data", &data, "--hidden", "4000000000", "--out", &costs], &["--hidden"]);
    refused(
        &["fit-cost", "--data", &data, "--members", "100000000", "--out", &costs],
        &["--members", "2..=64"],
    );
    // 8. Accepted silently before.
    refused(&["collect", "--transitions", "0", "--out", &s(&dir.join("z.hdf5"))], &["transitions", "got 0"]);
    refused(
        &["train", "--data", &data, "--steps", "0", "--out", &s(&dir.join("t.safetensors"))],
        &["--steps", "got 0"],
    );
    refused(&["rollout", "--episodes", "0"], &["--episodes", "got 0"]);
    refused(&["run", "--threads", "0", "--out", &s(&dir.join("r"))], &["--threads", "got 0"]);
    refused(&["run", "--threads", "100000", "--out", &s(&dir.join("r"))], &["--threads", "cores"]);
    refused(&["run", "--methods", "Nope", "--out", &s(&dir.join("r"))], &["Nope", "fb+layer"]);
    refused(&["run", "--inference-rows", "middle", "--out", &s(&dir.join("r"))], &["first", "spread"]);
    refused(
        &["run", "--with-vc", "--methods", "fb,fb+layer", "--out", &s(&dir.join("r"))],
        &["--with-vc", "vcfb+layer", "drop --with-vc"],
    );
    refused(&["run", "--train-seeds", "0", "--out", &s(&dir.join("r"))], &["--train-seeds", "got 0"]);
    refused(&["run", "--p", "1.5", "--out", &s(&dir.join("r"))], &["--p"]);
    refused(&["bench", "envs", "--only", "DroneCircle,Nope"], &["--only", "\"Nope\"", "DroneCircle"]);
    assert!(
        !dir.join("r").exists() && !dir.join("z.hdf5").exists() && !dir.join("b.hdf5").exists(),
        "nothing written"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_env_bench_measures_only_the_named_environments() {
    let (code, out, err, _) =
        fbsafe(&["bench", "envs", "--only", "DroneCircle,BallRun", "--steps", "2000", "--repeats", "1"]);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<&str> =
        out.lines().filter(|l| l.contains("Drone") || l.contains("Ball") || l.contains("Car")).collect();
    assert_eq!(rows.len(), 2, "{out}");
    assert!(rows[0].starts_with("BallRun") && rows[1].starts_with("DroneCircle"), "{out}");
}

#[test]
fn bad_paths_are_refused_before_the_work_with_clear_messages() {
    let dir = scratch("paths");
    let data = dataset(&dir);
    let file = s(&dir.join("a-file"));
    std::fs::write(&file, "x").unwrap();
    // 7. Refused only after the long work before.
    refused(&["collect", "--transitions", "100000", "--out", &s(&dir.join("x.csv"))], &[".hdf5"]);
    refused(&["eval", "--checkpoint", &data, "--data", &data, "--out", &file], &["--out", "not a directory"]);
    // 9. Unclear messages before.
    refused(
        &["eval", "--checkpoint", &data, "--data", &data, "--out", &s(&dir.join("e"))],
        &["HDF5", "not a safetensors"],
    );
    let cut = dir.join("cut.safetensors");
    let (code, _, err, _) =
        fbsafe(&["train", "--data", &data, "--steps", "2", "--preset", "tiny", "--out", &s(&cut)]);
    assert_eq!(code, 0, "{err}");
    let bytes = std::fs::read(&cut).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    refused(
        &["eval", "--checkpoint", &s(&cut), "--data", &data, "--out", &s(&dir.join("e"))],
        &["cut.safetensors", "truncated"],
    );
    refused(
        &["eval", "--checkpoint", &s(&cut), "--data", &s(&dir), "--out", &s(&dir.join("e"))],
        &["--data", "directory"],
    );
    refused(&["eval", "--kappas", "-5", "--checkpoint", &s(&cut), "--data", &data], &["--kappas", "-5"]);
    refused(
        &[
            "eval",
            "--checkpoint",
            &data,
            "--data",
            &data,
            "--cost-models",
            &data,
            "--out",
            &s(&dir.join("e")),
        ],
        &["not a safetensors"],
    );
    let config = dir.join("exp.toml");
    std::fs::write(&config, "updats = 4000\n").unwrap();
    refused(&["run", "--config", &s(&config)], &["exp.toml", "updats"]);
    // A value of the file refused where it is used names the file too.
    std::fs::write(&config, "env = \"BahlRun\"\nepisodes = 1\n").unwrap();
    refused(&["rollout", "--config", &s(&config)], &["\"BahlRun\"", "read from --config", "exp.toml"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn task_files_with_impossible_values_are_refused() {
    let dir = scratch("tasks");
    let cases = [
        ("[reward]\nkind = \"scale\"\nfactor = nan\nof = { kind = \"speed\" }\n", "factor"),
        ("[cost]\nkind = \"bound\"\nbound = inf\nsignal = { kind = \"speed\" }\n", "finite"),
        ("[cost]\nkind = \"bound\"\nbound = -1\nsignal = { kind = \"speed\" }\n", "never"),
        ("[cost]\nkind = \"bound\"\nbound = 0\nsignal = { kind = \"zone\", center = [0, 0], radius = 0 }\n", "radius"),
        ("[reward]\nkind = \"env_reward\"\nscale = 2\n", "takes no fields"),
        ("[cost]\nkind = \"bound\"\nbound = 1\nsignal = { kind = \"speed\", axis = 1 }\n", "takes no fields"),
    ];
    for (i, (text, says)) in cases.iter().enumerate() {
        let path = dir.join(format!("t{i}.toml"));
        std::fs::write(&path, text).unwrap();
        refused(&["rollout", "--episodes", "1", "--task", &s(&path)], &[says]);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn train_refuses_flags_it_would_ignore_and_steps_is_the_total() {
    let dir = scratch("train");
    let data = dataset(&dir);
    let ckpt = s(&dir.join("fb.safetensors"));
    let base = ["train", "--data", &data, "--preset", "tiny", "--out", &ckpt];
    let (code, _, err, _) = fbsafe(&[&base[..], &["--steps", "6"]].concat());
    assert_eq!(code, 0, "{err}");
    // 6. Flags silently ignored before.
    refused(&["train", "--data", &data, "--vc", "--out", &ckpt], &["vc-fb", "another --out"]);
    refused(
        &["train", "--data", &data, "--preset", "cpu", "--steps", "9", "--out", &ckpt],
        &["--preset cpu"],
    );
    let (code, out, _, _) = fbsafe(&[&base[..], &["--steps", "4"]].concat());
    assert!(code == 0 && out.contains("nothing to do"), "{out}");
    let (code, out, err, _) = fbsafe(&[&base[..], &["--steps", "8"]].concat());
    assert!(code == 0 && out.contains("at update 6 of 8") && out.contains("(update 8)"), "{out}{err}");
    std::fs::remove_dir_all(&dir).ok();
}

fn wait_for(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    None
}

fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| !s.contains(") Z "))
}

/// A "Python" that never answers and writes its pid.
fn silent_python(dir: &Path) -> (PathBuf, PathBuf) {
    let pid_file = dir.join("child.pid");
    let script = dir.join("silent-python");
    std::fs::write(&script, format!("#!/bin/sh\necho $$ > {}\nexec sleep 600\n", pid_file.display()))
        .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    (script, pid_file)
}

#[test]
fn a_silent_bridge_child_times_out_and_a_signal_stops_it() {
    let dir = scratch("bridge");
    let (python, pid_file) = silent_python(&dir);
    // 3. The bridge hung before: now the stated timeout ends the wait.
    let py = s(&python);
    let args = ["rollout", "--env", "gym:NoAnswer-v0", "--gym-python", &py, "--gym-make-timeout", "1"];
    let (code, _, err, secs) = fbsafe(&args);
    assert!(code == 1 && err.contains("timeout") && secs < 10.0, "{code} after {secs:.1} s: {err}");
    // On SIGTERM the child is stopped with fbsafe.
    let _ = std::fs::remove_file(&pid_file);
    let mut child = bin()
        .args(["rollout", "--env", "gym:NoAnswer-v0", "--gym-python", &py, "--gym-make-timeout", "60"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while !pid_file.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(100));
    let grandchild: u32 = std::fs::read_to_string(&pid_file).unwrap().trim().parse().unwrap();
    assert!(alive(grandchild));
    Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    let status = wait_for(&mut child, Duration::from_secs(10)).expect("fbsafe ends on SIGTERM");
    assert_eq!(status.code(), Some(128 + 15));
    std::thread::sleep(Duration::from_millis(200));
    assert!(!alive(grandchild), "the bridge child {grandchild} outlived fbsafe");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_signal_during_a_write_leaves_no_temporary_file() {
    // 5. SIGINT or SIGTERM while collect writes left `.NAME.tmp-PID` before.
    let dir = scratch("temp");
    let out = dir.join("big.hdf5");
    for signal in ["-INT", "-TERM"] {
        let mut child = bin()
            .args(["collect", "--transitions", "1500000", "--out", &s(&out)])
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let temp = dir.join(format!(".big.hdf5.tmp-{}", child.id()));
        let deadline = Instant::now() + Duration::from_secs(60);
        while !temp.exists() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(temp.exists(), "the write never started");
        Command::new("kill").args([signal, &child.id().to_string()]).status().unwrap();
        wait_for(&mut child, Duration::from_secs(20)).expect("collect ends on the signal");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.file_name()).collect();
        assert!(left.is_empty(), "{signal}: left {left:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_interrupted_run_keeps_the_earlier_one() {
    // 4. A run over an earlier one replaced its data.hdf5 within seconds before.
    let dir = scratch("run");
    let out = dir.join("run");
    std::fs::create_dir_all(&out).unwrap();
    for f in ["data.hdf5", "fb.safetensors", "report.md"] {
        std::fs::write(out.join(f), "the earlier run").unwrap();
    }
    let mut child = bin()
        .args(["run", "--transitions", "20000", "--updates", "100000", "--preset", "tiny", "--out", &s(&out)])
        .stderr(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(4));
    Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    wait_for(&mut child, Duration::from_secs(20)).expect("run ends on SIGINT");
    for f in ["data.hdf5", "fb.safetensors", "report.md"] {
        assert_eq!(std::fs::read_to_string(out.join(f)).unwrap(), "the earlier run", "{f} was replaced");
    }
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.file_name()).collect();
    assert_eq!(left.len(), 1, "a staging directory was left: {left:?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_reader_that_stops_reading_ends_the_output_without_a_panic() {
    // `fbsafe envs | head -0`: the pipe's read end is closed before fbsafe starts, so its first
    // write meets a closed pipe (closing it after the spawn raced the child's writes).
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let child = bin().arg("envs").stdout(writer).stderr(Stdio::piped()).spawn().unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked") && !err.contains("internal error"), "{err}");
    assert_eq!(out.status.code(), Some(141), "the exit status of a tool stopped by SIGPIPE: {err}");
}

#[test]
fn a_baselines_run_interrupted_mid_training_resumes_from_its_finished_checkpoints() {
    let dir = scratch("sigint-baselines");
    let data = dataset(&dir);
    let out = s(&dir.join("b"));
    let line = format!(
        "baselines --data {data} --methods bc-all,bc-safe --baseline-updates 2000 --baseline-batch 64 \
         --kappas 10 --seeds 1 --episodes 1 --threads 1 --out {out}"
    );
    let args = words(&line);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut child = bin().args(&args).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    // BC-All is trained first; SIGINT once its checkpoint is there, while BC-Safe trains.
    let finished = dir.join(".b.resume/bc-all-seed0.safetensors");
    let deadline = Instant::now() + Duration::from_secs(300);
    while !finished.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(finished.exists(), "BC-All never finished");
    Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    let status = wait_for(&mut child, Duration::from_secs(30)).expect("baselines ends on SIGINT");
    assert_eq!(status.code(), Some(128 + 2));
    assert!(finished.exists() && !Path::new(&out).exists(), "the finished checkpoint is kept, no output");
    let left: Vec<String> = std::fs::read_dir(dir.join(".b.resume"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left, ["bc-all-seed0.safetensors"], "BC-Safe was interrupted before it finished");
    // The rerun reuses BC-All at its last update and trains BC-Safe alone.
    let (code, _, err, _) = fbsafe(&args);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("reusing") && err.contains("at update 2000"), "{err}");
    assert!(!err.contains("training BC-All") && err.contains("training BC-Safe"), "{err}");
    for f in ["bc-all-seed0.safetensors", "bc-safe-kappa10-seed0.safetensors"] {
        assert!(dir.join("b/baselines").join(f).exists(), "{f} missing");
    }
    assert!(!dir.join(".b.resume").exists(), "the commit removes the resume directory");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_label_constant_on_every_inference_row_is_refused_with_what_would_help() {
    let dir = scratch("labels");
    let data = dataset(&dir);
    let ckpt = checkpoint(&dir, &data);
    // A speed limit the exploratory data never reaches: its cost is 0 on every row.
    let task = dir.join("never.toml");
    std::fs::write(&task, "[cost]\nkind = \"bound\"\nbound = 1000\n[cost.signal]\nkind = \"speed\"\n")
        .unwrap();
    let args =
        ["eval", "--checkpoint", &ckpt, "--data", &data, "--task", &s(&task), "--out", &s(&dir.join("e"))];
    refused(&args, &["test-time cost is 0 on every one of the 2000 inference rows", "every row of the file"]);
    // `run` says so before pre-training (a million updates would take hours).
    let run =
        ["run", "--data", &data, "--task", &s(&task), "--updates", "1000000", "--out", &s(&dir.join("r"))];
    refused(&run, &["test-time cost is 0 on every one of the 2000 inference rows"]);
    // `suite` checks every task's labels before its first fit.
    let tasks = dir.join("tasks");
    std::fs::create_dir_all(&tasks).unwrap();
    let text = std::fs::read_to_string(&task).unwrap();
    std::fs::write(tasks.join("never.toml"), format!("env = \"BallRun\"\n{text}")).unwrap();
    let suite =
        ["suite", "--checkpoint", &ckpt, "--data", &data, "--tasks", &s(&tasks), "--out", &s(&dir.join("s"))];
    refused(&suite, &["task never", "test-time cost is 0 on every one of the 2000 inference rows"]);
    std::fs::remove_dir_all(&dir).ok();
}
