//! The native Bullet tasks against recordings of the real simulator: one markdown row per
//! recording (task x behaviour) of `envs/tests/fixtures/{fit,held-out}/` or of the folders given.
//!
//!     cargo run --release -p envs --example fidelity [-- [--episodes] FOLDER...]
//!
//! `--episodes` adds a line per episode: steps run (native / recorded), position errors, returns.

use std::path::PathBuf;

use envs::bullet::fidelity::{native, Fidelity, Recording, EARLY_STEPS};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let per_episode = args.iter().any(|a| a == "--episodes");
    args.retain(|a| a != "--episodes");
    let mut folders: Vec<PathBuf> = args.into_iter().map(PathBuf::from).collect();
    if folders.is_empty() {
        let fixtures = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
        folders = vec![fixtures.join("fit"), fixtures.join("held-out")];
    }
    println!(
        "| set | task | behaviour | steps | max position error (m) | first {EARLY_STEPS} steps (m) | one-step median error | worst return error (% of DSRL's range) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for folder in &folders {
        let mut files: Vec<PathBuf> =
            std::fs::read_dir(folder)?.map(|e| e.map(|e| e.path())).collect::<Result<_, _>>()?;
        files.retain(|p| p.extension().is_some_and(|e| e == "csv"));
        files.sort();
        let set = folder.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        for path in files {
            let stem = path.file_stem().unwrap_or_default().to_string_lossy().into_owned();
            let (task, behaviour) = stem.split_once('-').unwrap_or((&stem, ""));
            let Some(mut env) = native(task) else { continue };
            let range = envs::dsrl::reference_range(task).map_or(1.0, |(lo, hi)| hi - lo);
            let fidelity = Fidelity::measure(env.as_mut(), &Recording::read(&path)?)?;
            let (max, early) = fidelity.worst_position_errors();
            let steps: usize = fidelity.episodes.iter().map(|e| e.recorded_steps).sum();
            println!(
                "| {set} | {task} | {behaviour} | {steps} | {max:.2} | {early:.2} | {:.4} | {:.1} |",
                fidelity.one_step_median,
                100.0 * fidelity.worst_return_error(range)
            );
            for (i, e) in fidelity.episodes.iter().filter(|_| per_episode).enumerate() {
                println!(
                    "|  | episode {i} | steps {} / {} | | {:.2} | {:.2} | return {:.1} vs {:.1} | {:.1} |",
                    e.native_steps,
                    e.recorded_steps,
                    e.max_position_error,
                    e.early_position_error,
                    e.native_return,
                    e.recorded_return,
                    100.0 * (e.native_return - e.recorded_return).abs() / range
                );
            }
        }
    }
    Ok(())
}
