//! SIGINT and SIGTERM through every subcommand that writes: each one started on work that
//! takes minutes, signalled once its work has begun, must end with the signal's exit code
//! (128 + N) and leave nothing where its outputs go: no temporary file, no staging directory,
//! no lock, no half-written output.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{bin, checkpoint, dataset, s, scratch, words};

/// Every file and directory under `dir`, relative.
fn contents(dir: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    entries.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect()
}

#[test]
fn a_signal_to_any_writer_ends_it_and_leaves_nothing_behind() {
    let dir = scratch("signals");
    let inputs = dir.join("in");
    std::fs::create_dir_all(&inputs).unwrap();
    let data = dataset(&inputs);
    let ckpt = checkpoint(&inputs, &data);
    let outs = dir.join("out");
    std::fs::create_dir_all(&outs).unwrap();
    let o = |name: &str| s(&outs.join(name));
    let (file, run, fb, costs) = (o("x.hdf5"), o("run"), o("fb.safetensors"), o("c.safetensors"));
    let eval = format!("--checkpoint {ckpt} --data {data} --episodes 500 --out {run}");
    let cases: Vec<(&str, String)> = vec![
        ("collect", format!("collect --transitions 3000000 --out {file}")),
        ("collect dsrl", format!("collect --behaviour dsrl --epochs 1000 --out {file}")),
        ("train", format!("train --data {data} --steps 1000000 --out {fb}")),
        ("fit-cost", format!("fit-cost --data {data} --members 64 --hidden 1024 --out {costs}")),
        ("eval", format!("eval {eval}")),
        ("sweep", format!("sweep {eval}")),
        ("suite", format!("suite {eval}")),
        ("run", format!("run --data {data} --updates 1000000 --out {run}")),
        (
            "baselines",
            format!("baselines --data {data} --methods bc-all --baseline-updates 1000000 --out {run}"),
        ),
        ("online", format!("online --epochs 1000 --out {run}")),
    ];
    for (i, (name, line)) in cases.iter().enumerate() {
        let args = words(line);
        let signal = if i % 2 == 0 { "INT" } else { "TERM" };
        let mut child = bin().args(args).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
        // Work has begun once the process has used a second of CPU (its refusals come first).
        let started = Instant::now();
        let stat = format!("/proc/{}/stat", child.id());
        let cpu = || -> u64 {
            let text = std::fs::read_to_string(&stat).unwrap_or_default();
            let fields: Vec<&str> = text.rsplit(')').next().unwrap_or("").split_whitespace().collect();
            fields.get(11).and_then(|t| t.parse().ok()).unwrap_or(0)
        };
        while cpu() < 100 && started.elapsed() < Duration::from_secs(60) {
            assert!(child.try_wait().unwrap().is_none(), "{name} ended before its signal");
            std::thread::sleep(Duration::from_millis(20));
        }
        Command::new("kill").args([&format!("-{signal}"), &child.id().to_string()]).status().unwrap();
        let deadline = Instant::now() + Duration::from_secs(30);
        let status = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break status;
            }
            assert!(Instant::now() < deadline, "{name} did not end within 30 s of SIG{signal}");
            std::thread::sleep(Duration::from_millis(20));
        };
        let code = if signal == "INT" { 130 } else { 143 };
        assert_eq!(status.code(), Some(code), "{name} after SIG{signal}");
        assert_eq!(contents(&outs), Vec::<String>::new(), "{name} left these after SIG{signal}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
