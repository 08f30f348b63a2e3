//! `fbsafe baselines`: the five offline baselines trained on one file, scored in one table,
//! their checkpoints reused, the same records on one thread as on two.

mod common;
use common::fbsafe;

#[test]
fn baselines_train_evaluate_and_reuse_their_checkpoints() {
    let dir = std::env::temp_dir().join(format!("fbsafe-cli-baselines-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = |f: &str| dir.join(f).to_str().unwrap().to_string();
    let (data, out) = (p("data.hdf5"), p("baselines"));
    let (ok, _, err) = fbsafe(&["collect", "--transitions", "4000", "--out", &data]);
    assert!(ok, "{err}");
    let args = [
        "baselines",
        "--data",
        &data,
        "--baseline-updates",
        "6",
        "--baseline-batch",
        "32",
        "--cdt-updates",
        "4",
        "--cdt-batch",
        "8",
        "--seeds",
        "1",
        "--episodes",
        "1",
        "--kappas",
        "10,20",
        "--out",
        &out,
    ];
    let (ok, report, err) = fbsafe(&args);
    assert!(ok, "{err}");
    for label in ["| BC-All |", "| BC-Safe |", "| CPQ |", "| COptiDICE |", "| CDT |"] {
        assert!(report.contains(label), "{label} missing:\n{report}");
    }
    assert!(report.contains("Published DSRL figures") && report.contains("0.27 / 1.46"), "{report}");
    let csv = std::fs::read_to_string(dir.join("baselines/episodes.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.contains("trained_on_rewards,trained_on_costs"), "{header}");
    assert!(csv.lines().any(|l| l.starts_with("cpq,CPQ,CPQ,none,,true,true,")), "{csv}");
    assert!(dir.join("baselines/baselines/cpq-kappa20-seed0.safetensors").exists());
    // CDT: one model, conditioned on each threshold in turn.
    assert!(dir.join("baselines/baselines/cdt-seed0.safetensors").exists());
    for kappa in ["10.0", "20.0"] {
        let row = format!("cdt,CDT,CDT,none,,true,true,{kappa},");
        assert!(csv.lines().any(|l| l.starts_with(&row)), "no {row} in\n{csv}");
    }
    // The same command again reuses the finished checkpoints and gives the same report.
    let (ok, again, err) = fbsafe(&args);
    assert!(ok && err.contains("reusing"), "{err}");
    let table = |r: &str| r.lines().filter(|l| l.starts_with("| ")).map(String::from).collect::<Vec<_>>();
    assert_eq!(table(&report), table(&again));
    // Trained on one thread (serially, in a fresh directory) the models give the same records.
    let serial = p("baselines-serial");
    let mut one = args.to_vec();
    one.truncate(one.len() - 1);
    one.extend([serial.as_str(), "--threads", "1"]);
    let (ok, _, err) = fbsafe(&one);
    assert!(ok, "{err}");
    assert_eq!(std::fs::read_to_string(dir.join("baselines-serial/episodes.csv")).unwrap(), csv);
    // A zero-shot id names nothing here.
    let (ok, _, err) = fbsafe(&["baselines", "--data", &data, "--methods", "fb", "--out", &out]);
    assert!(!ok && err.contains("bc-safe"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
