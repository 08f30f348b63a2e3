//! The protocol crate's shape: no command-line dependencies, and no import cycle between its
//! modules (each module's `crate::` imports, outside its tests, point at modules that do not
//! import it back, directly or through others).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The crate's modules and the modules each imports through `crate::`.
fn imports() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    // `pub use module::{Item, ...}` in lib.rs: an item imported from the root is its module's.
    let mut owner = BTreeMap::new();
    for line in lib.lines().filter(|l| l.starts_with("pub use ")) {
        let rest = &line["pub use ".len()..];
        let (module, items) = rest.split_once("::").unwrap();
        for item in items.trim_matches(|c| "{};".contains(c)).split(',') {
            owner.insert(item.trim().to_string(), module.to_string());
        }
    }
    let mut modules = BTreeMap::new();
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        if name == "lib" {
            continue;
        }
        let text = if path.is_dir() {
            let mut all = String::new();
            for f in std::fs::read_dir(&path).unwrap() {
                all += &without_tests(&std::fs::read_to_string(f.unwrap().path()).unwrap());
            }
            all
        } else {
            without_tests(&std::fs::read_to_string(&path).unwrap())
        };
        modules.insert(name, text);
    }
    let names: BTreeSet<String> = modules.keys().cloned().collect();
    modules
        .iter()
        .map(|(name, text)| {
            let mut used = BTreeSet::new();
            for (i, _) in text.match_indices("crate::") {
                let rest = &text[i + "crate::".len()..];
                let words: Vec<&str> = if let Some(group) = rest.strip_prefix('{') {
                    group[..group.find('}').unwrap()]
                        .split(|c: char| !c.is_alphanumeric() && c != '_')
                        .collect()
                } else {
                    vec![rest.split(|c: char| !c.is_alphanumeric() && c != '_').next().unwrap()]
                };
                for w in words.into_iter().filter(|w| !w.is_empty()) {
                    let module = owner.get(w).cloned().unwrap_or_else(|| w.to_string());
                    if names.contains(&module) && &module != name {
                        used.insert(module);
                    }
                }
            }
            (name.clone(), used)
        })
        .collect()
}

fn without_tests(text: &str) -> String {
    text.split("#[cfg(test)]").next().unwrap().to_string()
}

#[test]
fn no_module_imports_itself_through_others() {
    let graph = imports();
    assert!(graph.len() >= 10, "the modules were found: {graph:?}");
    assert!(graph["evaluator"].contains("methods"), "imports are read: {:?}", graph["evaluator"]);
    for start in graph.keys() {
        let mut stack: Vec<(String, Vec<String>)> = vec![(start.clone(), vec![start.clone()])];
        let mut seen = BTreeSet::new();
        while let Some((at, path)) = stack.pop() {
            for next in &graph[&at] {
                assert_ne!(next, start, "import cycle: {} -> {next}", path.join(" -> "));
                if seen.insert(next.clone()) {
                    let mut longer = path.clone();
                    longer.push(next.clone());
                    stack.push((next.clone(), longer));
                }
            }
        }
    }
}

#[test]
fn the_crate_does_not_depend_on_the_command_line() {
    let manifest = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml")).unwrap();
    let deps = manifest.split("[dependencies]").nth(1).unwrap().split("\n[").next().unwrap();
    for banned in ["clap", "plotters", "indicatif", "tracing-subscriber", "fbsafe-cli"] {
        assert!(
            !deps.lines().any(|l| l.split(['.', ' ', '=']).next() == Some(banned)),
            "{banned} in protocol's dependencies"
        );
    }
}
