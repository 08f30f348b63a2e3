//! The fixtures' split by use is kept: the fit scripts read only `fit/`, the held-out set has
//! its own seeds and a behaviour the fit set lacks (a trained policy's actions), and every
//! recording has at least 5 episodes.

use std::collections::BTreeSet;

use crate::recorded::folder;

const TASKS: [&str; 6] = ["BallRun", "BallCircle", "CarRun", "CarCircle", "DroneRun", "DroneCircle"];

/// The behaviours of one set per task, from the file names `TASK-BEHAVIOUR.csv`.
fn behaviours(set: &str, task: &str) -> BTreeSet<String> {
    std::fs::read_dir(folder(set))
        .unwrap_or_else(|e| panic!("{set}: {e}"))
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter_map(|name| name.strip_prefix(&format!("{task}-"))?.strip_suffix(".csv").map(String::from))
        .collect()
}

#[test]
fn no_fit_script_reads_the_held_out_recordings() {
    let scripts = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/fits");
    let mut read = 0;
    for entry in std::fs::read_dir(&scripts).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let lower = text.to_lowercase();
        for name in ["held-out", "held_out", "heldout"] {
            assert!(!lower.contains(name), "{} names the held-out recordings ({name})", path.display());
        }
        if text.contains("fixtures") {
            assert!(text.contains("\"fit\""), "{} reads fixtures other than fit/", path.display());
            read += 1;
        }
    }
    assert!(read >= 1, "the CarRun fit reads the fit set");
}

#[test]
fn every_task_has_held_out_behaviours_the_fit_set_lacks() {
    for task in TASKS {
        let (fit, held_out) = (behaviours("fit", task), behaviours("held-out", task));
        assert!(fit.len() >= 4, "{task}: fit behaviours {fit:?}");
        let unseen: Vec<_> = held_out.difference(&fit).collect();
        assert!(
            unseen.contains(&&"policy".to_string()),
            "{task}: held-out behaviours absent from fit/: {unseen:?}"
        );
        for (set, names) in [("fit", &fit), ("held-out", &held_out)] {
            for behaviour in names {
                let r = crate::recorded::recording(set, task, behaviour);
                assert!(r.episodes.len() >= 5, "{set}/{task}-{behaviour}: {} episodes", r.episodes.len());
            }
        }
    }
}

#[test]
fn held_out_recordings_are_not_copies_of_fit_ones() {
    for task in TASKS {
        let fit: Vec<_> =
            behaviours("fit", task).iter().map(|b| crate::recorded::recording("fit", task, b)).collect();
        for behaviour in behaviours("held-out", task) {
            let held = crate::recorded::recording("held-out", task, &behaviour);
            for f in &fit {
                // Different seeds give different first observations.
                assert_ne!(f.episodes[0][0].obs, held.episodes[0][0].obs, "{task}-{behaviour}");
            }
        }
    }
}
