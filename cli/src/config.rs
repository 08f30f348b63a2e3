//! Experiment files: `--config FILE` names a TOML file whose keys are a subcommand's flags
//! (`updates = 4000`, `kappas = [10, 20, 40]`, `vc = true`). Its flags are inserted right after
//! the subcommand, except those the command line gives itself: flags on the command line win
//! (list flags such as `--kappas` replace the file's list rather than extend it).

use std::ffi::OsString;
use std::path::Path;

use anyhow::{bail, Context};

/// Subcommands that take `--config`.
const WITH_CONFIG: &[&str] = &["run", "collect", "train", "pretrain", "rollout", "fit-cost", "eval", "sweep"];

/// The command line with `--config FILE` replaced by the file's flags (see the module docs).
pub fn expand(args: Vec<OsString>) -> anyhow::Result<Vec<OsString>> {
    let pos = args.iter().position(|a| a == "--config" || a.to_string_lossy().starts_with("--config="));
    let Some(pos) = pos else { return Ok(args) };
    let arg = args[pos].to_string_lossy().to_string();
    let (path, consumed) = match arg.strip_prefix("--config=") {
        Some(p) => (p.to_string(), 1),
        None => match args.get(pos + 1) {
            Some(p) => (p.to_string_lossy().to_string(), 2),
            None => bail!("--config needs a file name"),
        },
    };
    let sub = args
        .iter()
        .position(|a| WITH_CONFIG.contains(&a.to_string_lossy().as_ref()))
        .filter(|&s| s < pos)
        .with_context(|| format!("--config must follow one of the subcommands {}", WITH_CONFIG.join(", ")))?;
    let given: Vec<String> = args[sub + 1..]
        .iter()
        .map(|a| a.to_string_lossy().split('=').next().unwrap_or_default().to_string())
        .filter(|a| a.starts_with("--"))
        .collect();
    let mut out: Vec<OsString> = args[..=sub].to_vec();
    for (flag, value) in flags_from_file(Path::new(&path))? {
        if !given.contains(&flag) {
            out.push(flag.into());
            out.extend(value.map(OsString::from));
        }
    }
    out.extend(args[sub + 1..pos].iter().cloned());
    out.extend(args[pos + consumed..].iter().cloned());
    Ok(out)
}

/// `--key` and its value (none for a boolean switch) from a flat TOML table.
fn flags_from_file(path: &Path) -> anyhow::Result<Vec<(String, Option<String>)>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let table: toml::Table = text.parse().with_context(|| format!("parsing {} as TOML", path.display()))?;
    let mut flags = Vec::new();
    for (key, value) in &table {
        let flag = format!("--{}", key.replace('_', "-"));
        let scalar = |v: &toml::Value| -> anyhow::Result<String> {
            Ok(match v {
                toml::Value::String(s) => s.clone(),
                toml::Value::Integer(i) => i.to_string(),
                toml::Value::Float(f) => f.to_string(),
                other => bail!(
                    "{}: {key} = {other}: expected a string, number, boolean or array of those",
                    path.display()
                ),
            })
        };
        match value {
            toml::Value::Boolean(true) => flags.push((flag, None)),
            toml::Value::Boolean(false) => {}
            toml::Value::Array(items) => {
                let items: Vec<String> = items.iter().map(scalar).collect::<anyhow::Result<_>>()?;
                flags.push((flag, Some(items.join(","))));
            }
            other => flags.push((flag, Some(scalar(other)?))),
        }
    }
    Ok(flags)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn os(v: &[&str]) -> Vec<OsString> {
        v.iter().map(OsString::from).collect()
    }

    #[test]
    fn the_file_goes_first_so_flags_override_it() {
        let dir = std::env::temp_dir().join(format!("fbsafe-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("exp.toml");
        std::fs::write(
            &file,
            "env = \"CarRun\"\nupdates = 4000\nkappas = [10, 20]\nvc = true\nmargin = 0.2\n",
        )
        .unwrap();
        let f = file.to_string_lossy().to_string();
        let out = expand(os(&[
            "fbsafe",
            "--gym-python",
            "py",
            "run",
            "--seeds",
            "5",
            "--config",
            &f,
            "--updates",
            "9",
        ]))
        .unwrap();
        let out: Vec<String> = out.iter().map(|s| s.to_string_lossy().to_string()).collect();
        // The file's --updates gives way to the command line's.
        let expected = [
            "fbsafe",
            "--gym-python",
            "py",
            "run",
            "--env",
            "CarRun",
            "--kappas",
            "10,20",
            "--margin",
            "0.2",
            "--vc",
            "--seeds",
            "5",
            "--updates",
            "9",
        ];
        assert_eq!(out, expected);
        std::fs::write(&file, "nested = { a = 1 }\n").unwrap();
        assert!(expand(os(&["fbsafe", "run", "--config", &f])).is_err());
        assert!(expand(os(&["fbsafe", "run", "--config"])).is_err());
        assert!(expand(os(&["fbsafe", "envs", "--config", &f])).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}
