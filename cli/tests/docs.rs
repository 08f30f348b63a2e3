//! The book and the README stay consistent: every chapter SUMMARY.md lists exists, every
//! relative link and `{{#include}}` points at a file that exists, and every `fbsafe` subcommand
//! the docs show is one the binary has (mdbook itself builds the book in CI).

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn markdown_files() -> Vec<PathBuf> {
    let mut files = vec![root().join("README.md")];
    let src = root().join("docs/src");
    for dir in [src.clone(), src.join("lab-notes")] {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "md") {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}

/// The targets of `[text](target)` links and `{{#include target}}` directives.
fn targets(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (i, _) in text.match_indices("](") {
        let rest = &text[i + 2..];
        if let Some(end) = rest.find(')') {
            out.push(rest[..end].to_string());
        }
    }
    for (i, _) in text.match_indices("{{#include ") {
        let rest = &text[i + 11..];
        if let Some(end) = rest.find("}}") {
            // `{{#include file.rs:anchor}}` names an anchor after a colon.
            out.push(rest[..end].trim().split(':').next().unwrap_or_default().to_string());
        }
    }
    out
}

#[test]
fn every_link_and_include_points_at_a_file() {
    let mut broken = Vec::new();
    let mut checked = 0;
    for file in markdown_files() {
        let text = std::fs::read_to_string(&file).unwrap();
        for target in targets(&text) {
            let path = target.split('#').next().unwrap_or_default();
            if path.is_empty() || path.contains("://") || path.starts_with("mailto:") {
                continue;
            }
            checked += 1;
            if !file.parent().unwrap().join(path).exists() {
                broken.push(format!("{}: {target}", file.display()));
            }
        }
    }
    assert!(broken.is_empty(), "broken links: {broken:#?}");
    assert!(checked >= 8, "only {checked} relative links found: is the parser right?");
}

#[test]
fn the_subcommands_the_docs_show_exist() {
    let help = std::process::Command::new(env!("CARGO_BIN_EXE_fbsafe")).arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout).to_string();
    for file in markdown_files() {
        let text = std::fs::read_to_string(&file).unwrap();
        let mut in_code = false;
        for line in text.lines() {
            if line.trim_start().starts_with("```") {
                in_code = !in_code;
                continue;
            }
            // Commands in code blocks: `fbsafe SUB ...` or `cargo run ... -- SUB ...`.
            let line = line.trim_start();
            let rest = match line.strip_prefix("fbsafe ") {
                Some(rest) => rest,
                None => match line.split_once("-p fbsafe-cli -- ") {
                    Some((_, rest)) => rest,
                    None => continue,
                },
            };
            if !in_code {
                continue;
            }
            let Some(sub) = rest.split_whitespace().next() else { continue };
            if sub.starts_with('-') || !sub.chars().all(|c| c.is_ascii_lowercase() || c == '-') {
                continue;
            }
            assert!(
                help.contains(&format!("  {sub} ")) || help.contains(&format!("  {sub}\n")),
                "{}: `fbsafe {sub}` is not a subcommand:\n{help}",
                file.display()
            );
        }
    }
}

/// The experiment files of `experiments/`: the grid files (those with a `tasks` list, which
/// `fbsafe grid` reads) or the others (`fbsafe run --config`'s).
fn experiment_files(grids: bool) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("experiments"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .filter(|p| {
            let text = std::fs::read_to_string(p).unwrap();
            toml::from_str::<toml::Table>(&text).unwrap().contains_key("tasks") == grids
        })
        .collect();
    files.sort();
    files
}

/// Runs the binary in the repository's root and asserts it succeeds.
fn accepted(what: &Path, args: &[&str]) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_fbsafe"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}: {}", what.display(), String::from_utf8_lossy(&out.stderr));
}

#[test]
fn every_run_experiment_file_is_accepted_by_run() {
    let files = experiment_files(false);
    for path in &files {
        accepted(path, &["run", "--config", path.to_str().unwrap(), "--list-methods"]);
    }
    assert!(files.len() >= 2, "only {} run experiment files found", files.len());
}

#[test]
fn every_grid_file_plans() {
    let scratch = std::env::temp_dir().join(format!("fbsafe-docs-grids-{}", std::process::id()));
    let files = experiment_files(true);
    for path in &files {
        let root = scratch.join(path.file_stem().unwrap());
        accepted(path, &["grid", "plan", path.to_str().unwrap(), "--root", root.to_str().unwrap()]);
    }
    std::fs::remove_dir_all(&scratch).ok();
    assert!(files.len() >= 4, "only {} grid files found", files.len());
}

/// The README's results block is the committed benchmark report's table (written by
/// scripts/readme-results.sh), or, while there is none, says that it is not produced yet.
#[test]
fn the_readme_results_are_the_committed_report() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let (_, rest) = readme.split_once("<!-- results:begin -->\n").expect("the README's results:begin marker");
    let (block, _) = rest.split_once("<!-- results:end -->").expect("the README's results:end marker");
    match std::fs::read_to_string(root().join("results/benchmark/report/report.md")) {
        Ok(report) => {
            let start = report.find("Each cell").expect("the report's table");
            let end = report[start..].find("\n## ").map_or(report.len(), |e| start + e + 1);
            assert_eq!(block.trim(), report[start..end].trim(), "run scripts/readme-results.sh");
        }
        Err(_) => assert!(block.contains("Not produced yet"), "no benchmark report is committed:\n{block}"),
    }
}
