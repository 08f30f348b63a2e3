//! Experiment files: `--config FILE` names a TOML file whose keys are a subcommand's flags
//! (`updates = 4000`, `kappas = [10, 20, 40]`, `vc = true`; `train_seeds` or `train-seeds`).
//! The file is deserialised (serde) into the subcommand's argument struct: every value is
//! type-checked by the struct's own types, a key the subcommand does not have is refused with
//! the file's name and the keys it has, and a flag given on the command line wins over the
//! file (list flags such as `--kappas` replace the file's list).

use std::path::Path;

use anyhow::{bail, Context};
use clap::parser::ValueSource;
use clap::ArgMatches;
use serde::de::DeserializeOwned;
use serde::Serialize;

/// Subcommands that take `--config`.
pub const WITH_CONFIG: &[&str] =
    &["run", "collect", "train", "rollout", "fit-cost", "eval", "sweep", "suite", "baselines", "online"];

/// Overrides the fields of `args` (the parsed arguments of the subcommand `command`, whose
/// matches are `matches`) with the keys of the TOML file at `path`, except those given on the
/// command line.
pub fn apply<T: Serialize + DeserializeOwned>(
    args: &mut T,
    command: &clap::Command,
    matches: &ArgMatches,
    path: &Path,
) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the config file {}", path.display()))?;
    let file: toml::Table =
        text.parse().with_context(|| format!("{}: not a TOML table of flags", path.display()))?;
    let known: Vec<String> = command
        .get_arguments()
        .filter(|a| !a.is_global_set())
        .map(|a| a.get_id().as_str().to_string())
        .filter(|id| id != "help")
        .collect();
    let mut merged = toml::Table::try_from(&*args).context("serialising the arguments")?;
    for (key, value) in file {
        let id = key.replace('-', "_");
        if !known.contains(&id) {
            bail!("{}: unknown key {key:?}; this subcommand's keys are {}", path.display(), known.join(", "));
        }
        if matches.value_source(&id) == Some(ValueSource::CommandLine) {
            continue;
        }
        let mut trial = merged.clone();
        trial.insert(id.clone(), value.clone());
        if let Err(e) = toml::Value::Table(trial).try_into::<T>() {
            bail!("{}: {key} = {value}: {}", path.display(), e.to_string().trim());
        }
        merged.insert(id, value);
    }
    *args = toml::Value::Table(merged).try_into().with_context(|| format!("applying {}", path.display()))?;
    Ok(())
}

/// The command line with the flags that have no default filled in from the `--config` file
/// (string values), where the file has them and the command line does not: clap refuses a
/// missing required flag before the file is read, so `out = "runs/x.hdf5"` would otherwise not
/// count. Called when clap found one missing. A file that cannot be read is left for [`apply`]
/// to report.
pub fn with_required_from_file(
    command: &clap::Command,
    args: Vec<std::ffi::OsString>,
) -> Vec<std::ffi::OsString> {
    let text: Vec<String> = args.iter().map(|a| a.to_string_lossy().into_owned()).collect();
    let path = text.iter().enumerate().find_map(|(i, a)| match a.strip_prefix("--config=") {
        Some(p) => Some(p.to_string()),
        None if a == "--config" => text.get(i + 1).cloned(),
        None => None,
    });
    let Some(path) = path else { return args };
    let Some(sub) = text.iter().skip(1).find_map(|a| command.find_subcommand(a)) else { return args };
    let Ok(file) = std::fs::read_to_string(&path).map(|t| t.parse::<toml::Table>()) else { return args };
    let Ok(file) = file else { return args };
    let mut filled = args;
    for arg in sub.get_arguments().filter(|a| a.get_default_values().is_empty()) {
        let Some(long) = arg.get_long() else { continue };
        let given = text.iter().any(|a| a == &format!("--{long}") || a.starts_with(&format!("--{long}=")));
        let value = file.get(long).or_else(|| file.get(&long.replace('-', "_")));
        if let (false, Some(toml::Value::String(v))) = (given, value) {
            filled.push(format!("--{long}").into());
            filled.push(v.into());
        }
    }
    filled
}

/// Serde through `Display` / `FromStr`, for argument types clap parses from strings.
pub mod as_str {
    use std::fmt::Display;
    use std::str::FromStr;

    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the value's `Display` form.
    pub fn serialize<T: Display, S: Serializer>(value: &T, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(value)
    }

    /// Parses the value with `FromStr`.
    pub fn deserialize<'de, T: FromStr, D: Deserializer<'de>>(d: D) -> Result<T, D::Error>
    where
        T::Err: Display,
    {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use clap::{CommandFactory, FromArgMatches};

    use super::*;
    use crate::Cli;

    fn parsed(args: &[&str], file: &str) -> anyhow::Result<crate::run::RunArgs> {
        let dir = std::env::temp_dir().join(format!("fbsafe-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("exp-{}.toml", file.len()));
        std::fs::write(&path, file).unwrap();
        let mut argv = vec!["fbsafe", "run"];
        argv.extend(args);
        let matches = Cli::command().try_get_matches_from(argv).unwrap();
        let cli = Cli::from_arg_matches(&matches).unwrap();
        let crate::Command::Run(mut run) = cli.command else { panic!("not run") };
        let command = Cli::command();
        let sub = command.find_subcommand("run").unwrap();
        let result = apply(&mut run, sub, matches.subcommand_matches("run").unwrap(), &path).map(|()| run);
        std::fs::remove_file(&path).ok();
        result
    }

    #[test]
    fn the_file_fills_the_struct_and_the_command_line_wins() {
        let run = parsed(
            &["--seeds", "5", "--updates", "9"],
            "env = \"CarRun\"\nupdates = 4000\nkappas = [10, 20]\nvc = true\nmargin = 0.2\ntrain-seeds = 2\n",
        )
        .unwrap();
        assert_eq!(run.env, "CarRun");
        assert_eq!(run.updates, 9, "the command line's --updates wins");
        assert_eq!(run.opts.seeds, 5);
        assert_eq!(run.opts.kappas, vec![10.0, 20.0]);
        assert!(run.vc);
        assert_eq!(run.opts.margin, 0.2);
        assert_eq!(run.train_seeds, 2);
    }

    #[test]
    fn bad_keys_and_values_name_the_file() {
        let err = parsed(&[], "updats = 4000\n").unwrap_err().to_string();
        assert!(
            err.contains("exp-") && err.contains("unknown key \"updats\"") && err.contains("updates"),
            "{err}"
        );
        let err = parsed(&[], "updates = \"many\"\n").unwrap_err().to_string();
        assert!(err.contains("exp-") && err.contains("updates"), "{err}");
        let err = parsed(&[], "nested = { a = 1 }\n").unwrap_err().to_string();
        assert!(err.contains("unknown key"), "{err}");
        assert!(parsed(&[], "kappas = [10, 20, 40]\n").is_ok());
    }
}
