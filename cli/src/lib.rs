//! # fbsafe-cli: the `fbsafe` command-line tool
//!
//! The subcommands over the library crates: each parses its flags into the `protocol` crate's
//! typed settings (the evaluation protocol and the method catalogue, re-exported here as
//! [`eval`] and [`methods`]), runs it, draws the figures and prints the report. The book's
//! "Extending" page adds a method and an environment from the library crates alone
//! (`protocol/examples/extending.rs`).
//!
//! Subcommands: `envs` (list the built-in environments), `rollout` (random-policy episodes,
//! optionally scored with a test-time task file), `collect` (a reward-free dataset in the DSRL
//! HDF5 format, with its coverage), `train` / `pretrain` (FB / VC-FB pre-training with resumable
//! checkpoints), `fit-cost` (the layers' cost models of a constraint), `eval` (every method on a
//! checkpoint), `sweep` (FB-safe's lambda sweep), `run` (all of it end to end), `baselines` (the offline
//! safe-RL baselines), `grid` (a benchmark as a grid of jobs, here or on Slurm), `report` (runs
//! merged into one table), `bench` (throughput beside a peer). Each reads and writes files, so any step can be swapped. Every env argument also takes `gym:ID`, a Gymnasium environment driven through the
//! bridge (`--gym-python`, `--gym-import`).

mod bench;
mod checks;
mod collect;
mod collect_dsrl;
mod config;
mod env_list;
pub mod eval;
mod figures;
mod fit_cost;
mod grid;
mod logging;
pub use protocol::methods;
mod offline;
mod online;
mod report;
mod rollout;
mod run;
mod suite;
mod train;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "fbsafe",
    version,
    about = "Zero-shot safe reinforcement learning",
    args_override_self = true,
    after_help = "run, collect, train, rollout, fit-cost, eval and sweep also take --config FILE: a TOML file \
                  whose keys are the subcommand's flags (updates = 4000, kappas = [10, 20, 40], vc = true); flags \
                  on the command line override it."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// A TOML experiment file whose keys are the subcommand's flags (run, collect, train,
    /// rollout, fit-cost, eval, sweep); flags on the command line win.
    #[arg(long, global = true)]
    config: Option<std::path::PathBuf>,
    /// Python interpreter for `gym:ID` environments (any registered Gymnasium id, through the
    /// bridge). Default: $FBSAFE_PYTHON, else .venv/bin/python, else python3.
    #[arg(long, global = true)]
    gym_python: Option<std::path::PathBuf>,
    /// Modules the bridge imports before making a `gym:ID` environment (comma-separated; they
    /// register the ids). Default: $FBSAFE_GYM_IMPORTS, else bullet_safety_gym for Safety* ids.
    #[arg(long, global = true)]
    gym_import: Option<String>,
    /// Longest wait, in seconds, for a `gym:ID` environment's reply to a reset or step (default
    /// 30; $FBSAFE_GYM_TIMEOUT).
    #[arg(long, global = true)]
    gym_timeout: Option<f64>,
    /// Longest wait, in seconds, for a `gym:ID` environment to be made, imports included
    /// (default 120; $FBSAFE_GYM_MAKE_TIMEOUT).
    #[arg(long, global = true)]
    gym_make_timeout: Option<f64>,
    /// Log level on stderr: error, warn, info, debug or trace ($RUST_LOG, when set, wins).
    #[arg(long, global = true, default_value = "info", value_parser = LOG_LEVELS)]
    log_level: String,
    /// Also write every log event (debug and above) as JSON lines to this file.
    #[arg(long, global = true)]
    log_json: Option<std::path::PathBuf>,
    /// Progress as a line every 10 % even on a terminal (elsewhere it always is).
    #[arg(long, global = true)]
    log_progress: bool,
}

/// The values `--log-level` takes.
const LOG_LEVELS: [&str; 6] = ["off", "error", "warn", "info", "debug", "trace"];

#[derive(Subcommand)]
enum Command {
    /// List every built-in environment with its spaces and episode length.
    Envs,
    /// Run a seeded random policy and print episode returns and costs.
    Rollout(rollout::RolloutArgs),
    /// Collect a reward-free dataset with a behaviour policy and print its coverage.
    Collect(collect::CollectArgs),
    /// The main job: collect, pre-train FB, fit cost models, evaluate FB / FB + layer / FB-safe, report.
    Run(run::RunArgs),
    /// Pre-train FB or VC-FB reward-free on a dataset, with resumable checkpoints (alias: pretrain).
    #[command(alias = "pretrain")]
    Train(train::TrainArgs),
    /// Fit the safety layers' cost models (linear and/or ensemble) of a constraint on a dataset.
    FitCost(fit_cost::FitCostArgs),
    /// Evaluate a pre-trained checkpoint: FB, both layers, FB-safe and its variants, the lambda sweep.
    Eval(eval::EvalArgs),
    /// The lambda sweep of FB-safe on a pre-trained checkpoint, at every --kappas.
    Sweep(eval::EvalArgs),
    /// Every method on every test-time task of one env (the env's own and the task files of
    /// --tasks written for it): one report per task and one table.
    Suite(suite::SuiteArgs),
    /// Train and evaluate the offline safe-RL baselines (BC-All, BC-Safe, CPQ, COptiDICE, CDT) on a
    /// DSRL-format dataset with its rewards and costs.
    Baselines(offline::BaselinesArgs),
    /// The online reference: TRPO-Lagrangian or PPO-Lagrangian trained with rewards and costs at a
    /// fixed cost limit, over seeds, scored with the DSRL normalisation.
    Online(online::OnlineArgs),
    /// Throughput benchmarks that print ratios against a peer measured in the same run.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// A whole benchmark as a grid of jobs: plan it, run it here with N workers, or write Slurm
    /// job arrays; finished jobs are skipped and every record is merged into one report.
    #[command(subcommand)]
    Grid(grid::GridCommand),
    /// Merge the records of run directories (eval, baselines, run, grid jobs) into one report.
    Report(report::ReportArgs),
}

/// The `fbsafe` binary: parses the command line (and `--config` files), installs the log
/// subscriber and the signal handlers (a signal removes temporary files and stops child
/// processes), runs the subcommand and prints an error's whole chain. Exit status 0 on success,
/// 1 on an error, 2 on a bad command line or config file, 70 on an internal error.
pub fn main() -> std::process::ExitCode {
    let cli = match parse(std::env::args_os()) {
        Ok(cli) => cli,
        Err(Parse::Clap(e)) => {
            let _ = e.print();
            return std::process::ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
        Err(Parse::Config(e)) => {
            eprintln!("error: {e:#}");
            return std::process::ExitCode::from(2);
        }
    };
    if let Err(e) = logging::init(&cli.log_level, cli.log_json.as_deref(), cli.log_progress) {
        eprintln!("error: {e:#}");
        return std::process::ExitCode::from(2);
    }
    if let Err(e) = jobkit::cleanup::install_signal_handlers() {
        tracing::warn!("no signal handlers ({e}): an interrupted run may leave temporary files");
    }
    // The standard library reports a failed write to stdout by panicking in `print!`: a reader
    // that stops reading (`fbsafe grid plan F | head`) ends the output quietly, like a tool
    // killed by SIGPIPE; any other failure (a full disk, `> /dev/full`) is an error like any
    // other. Neither is shown as a panic.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if stdout_failure(info.payload()).is_none() {
            default_hook(info);
        }
    }));
    // A panic is a bug, never an answer to input: it is reported as one, with exit status 70,
    // after the temporary files and children are cleaned up.
    let log_json = cli.log_json.clone();
    let config_file = cli.config.clone();
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_command(cli))) {
        // The work is done, but its log is not all there: say so, and fail.
        Ok(Ok(())) if logging::json_log_error().is_some() => {
            let path = log_json.unwrap_or_default();
            let why = logging::json_log_error().unwrap_or_default();
            eprintln!(
                "error: --log-json {}: writing the log failed ({why}); it is incomplete",
                path.display()
            );
            std::process::ExitCode::FAILURE
        }
        Ok(Ok(())) => std::process::ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("error: {e:#}");
            // A value read from the file is named in the message, the file may not be.
            if let Some(path) = config_file.filter(|p| !format!("{e:#}").contains(&p.display().to_string())) {
                eprintln!("  (the settings were read from --config {})", path.display());
            }
            std::process::ExitCode::FAILURE
        }
        Err(payload) if stdout_failure(payload.as_ref()).is_some() => {
            jobkit::cleanup::run_cleanup();
            match stdout_failure(payload.as_ref()) {
                Some(StdoutFailure::Closed) => std::process::ExitCode::from(141),
                _ => {
                    eprintln!("error: {}", panic_message(payload.as_ref()));
                    std::process::ExitCode::FAILURE
                }
            }
        }
        Err(_) => {
            jobkit::cleanup::run_cleanup();
            eprintln!(
                "internal error: fbsafe panicked (a bug: please report it with the command line above)"
            );
            std::process::ExitCode::from(70)
        }
    }
}

/// How `print!` failed, when a panic is its report of a failed write to stdout.
#[derive(Debug, PartialEq)]
enum StdoutFailure {
    /// The reader closed it.
    Closed,
    /// Any other write error (a full disk).
    Write,
}

fn stdout_failure(payload: &(dyn std::any::Any + Send)) -> Option<StdoutFailure> {
    let message = panic_message(payload);
    if !message.starts_with("failed printing to stdout") {
        None
    } else if message.contains("Broken pipe") {
        Some(StdoutFailure::Closed)
    } else {
        Some(StdoutFailure::Write)
    }
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> &str {
    payload
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| payload.downcast_ref::<&str>().copied())
        .unwrap_or("")
}

/// Why the command line was refused.
enum Parse {
    Clap(clap::Error),
    Config(anyhow::Error),
}

/// The command line, with the `--config` file's keys filled in.
fn parse(args: impl IntoIterator<Item = std::ffi::OsString>) -> Result<Cli, Parse> {
    let args: Vec<std::ffi::OsString> = args.into_iter().collect();
    let matches = match Cli::command().try_get_matches_from(&args) {
        Err(e) if e.kind() == clap::error::ErrorKind::MissingRequiredArgument => {
            let filled = config::with_required_from_file(&Cli::command(), args);
            Cli::command().try_get_matches_from(filled).map_err(Parse::Clap)?
        }
        Err(e) if e.kind() == clap::error::ErrorKind::UnknownArgument => {
            return Err(negative_count(&args).map_or(Parse::Clap(e), Parse::Config));
        }
        other => other.map_err(Parse::Clap)?,
    };
    let mut cli = Cli::from_arg_matches(&matches).map_err(Parse::Clap)?;
    if let Some(path) = cli.config.clone() {
        apply_config(&mut cli, &matches, &path).map_err(Parse::Config)?;
    }
    Ok(cli)
}

/// A negative number given to a flag that takes a count (`--episodes -1`), which clap reads as
/// an unknown flag `-1`: said as what it is.
fn negative_count(args: &[std::ffi::OsString]) -> Option<anyhow::Error> {
    let args: Vec<String> = args.iter().map(|a| a.to_string_lossy().into_owned()).collect();
    let i = args.iter().position(|a| {
        a.strip_prefix('-').is_some_and(|n| !n.is_empty() && n.parse::<f64>().is_ok_and(f64::is_finite))
    })?;
    let flag = args.get(i.checked_sub(1)?).filter(|f| f.starts_with("--"))?;
    Some(anyhow::anyhow!("{flag} {}: a negative number, where {flag} takes 0 or more", args[i]))
}

fn apply_config(cli: &mut Cli, matches: &clap::ArgMatches, path: &std::path::Path) -> anyhow::Result<()> {
    let Some((name, sub)) = matches.subcommand() else { anyhow::bail!("--config needs a subcommand") };
    let command = Cli::command();
    let sub_command = command.find_subcommand(name).ok_or_else(|| anyhow::anyhow!("no subcommand {name}"))?;
    match &mut cli.command {
        Command::Run(a) => config::apply(a, sub_command, sub, path),
        Command::Collect(a) => config::apply(a, sub_command, sub, path),
        Command::Train(a) => config::apply(a, sub_command, sub, path),
        Command::Rollout(a) => config::apply(a, sub_command, sub, path),
        Command::FitCost(a) => config::apply(a, sub_command, sub, path),
        Command::Eval(a) | Command::Sweep(a) => config::apply(a, sub_command, sub, path),
        Command::Suite(a) => config::apply(a, sub_command, sub, path),
        Command::Baselines(a) => config::apply(a, sub_command, sub, path),
        Command::Online(a) => config::apply(a, sub_command, sub, path),
        _ => anyhow::bail!("--config works with {}, not {name}", config::WITH_CONFIG.join(", ")),
    }
}

/// Checks a command line of the binary (its arguments, the binary's name left out) without
/// running it: the flags exist and their values parse, and an evaluating subcommand's settings
/// pass their range checks. The grid checks every job's this way before any runs.
pub(crate) fn check_command_line(args: &[String]) -> anyhow::Result<()> {
    let argv = std::iter::once("fbsafe".to_string()).chain(args.iter().cloned());
    let cli = match parse(argv.map(Into::into)) {
        Ok(cli) => cli,
        Err(Parse::Clap(e)) => {
            let text = e.render().to_string();
            let first =
                text.lines().find(|l| !l.trim().is_empty()).unwrap_or("").trim_start_matches("error: ");
            anyhow::bail!("`fbsafe {}` would be refused: {first}", args.join(" "))
        }
        Err(Parse::Config(e)) => return Err(e),
    };
    match &cli.command {
        Command::Eval(a) | Command::Sweep(a) => a.opts.check(),
        Command::Baselines(a) => a.opts.check().and_then(|()| a.training.check()),
        _ => Ok(()),
    }
}

fn run_command(cli: Cli) -> anyhow::Result<()> {
    // The bridge reads its configuration from the environment (envs::GymConfig::from_env), so
    // every subcommand that takes an env name accepts `gym:ID` the same way.
    if let Some(python) = &cli.gym_python {
        std::env::set_var("FBSAFE_PYTHON", python);
    }
    if let Some(imports) = &cli.gym_import {
        std::env::set_var("FBSAFE_GYM_IMPORTS", imports);
    }
    for (flag, var, value) in [
        ("--gym-timeout", "FBSAFE_GYM_TIMEOUT", cli.gym_timeout),
        ("--gym-make-timeout", "FBSAFE_GYM_MAKE_TIMEOUT", cli.gym_make_timeout),
    ] {
        match value {
            Some(secs) => {
                jobkit::limits::finite_in(flag, secs, envs::TIMEOUT_SECS).map_err(anyhow::Error::msg)?;
                std::env::set_var(var, secs.to_string());
            }
            // Checked here too, so a bad one is refused before any work, not when an env is made.
            None => drop(envs::timeout_from_env(var)?),
        }
    }
    match cli.command {
        Command::Envs => env_list::run(),
        Command::Rollout(args) => rollout::run(&args),
        Command::Collect(args) => collect::run(&args),
        Command::Train(args) => train::run(&args),
        Command::Run(args) => run::run(&args),
        Command::FitCost(args) => fit_cost::run(&args),
        Command::Eval(args) => eval::run(&args, methods::Selection::All),
        Command::Sweep(args) => eval::run(&args, methods::Selection::Sweep),
        Command::Suite(args) => suite::run(&args),
        Command::Baselines(args) => offline::run(&args),
        Command::Online(args) => online::run(&args),
        Command::Bench(cmd) => bench::run(&cmd),
        Command::Grid(cmd) => grid::run(&cmd),
        Command::Report(args) => report::run(&args),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_negative_count_is_said_to_be_one() {
        let argv = |a: &[&str]| a.iter().map(std::ffi::OsString::from).collect::<Vec<_>>();
        let Err(Parse::Config(e)) =
            parse(argv(&["fbsafe", "collect", "--out", "x.npz", "--transitions", "-5"]))
        else {
            panic!("not refused as a negative count")
        };
        assert!(e.to_string().contains("--transitions -5: a negative number"), "{e}");
        // An unknown flag is still clap's error.
        assert!(matches!(
            parse(argv(&["fbsafe", "collect", "--out", "x.npz", "--nope"])),
            Err(Parse::Clap(_))
        ));
    }

    #[test]
    fn a_config_file_supplies_flags_clap_requires() {
        let dir = std::env::temp_dir().join(format!("fbsafe-config-required-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("collect.toml");
        std::fs::write(&file, "out = \"runs/from-file.hdf5\"\ntransitions = 500\n").unwrap();
        let argv = |extra: &[&str]| {
            let mut a: Vec<std::ffi::OsString> =
                ["fbsafe", "collect", "--config", file.to_str().unwrap()].map(Into::into).to_vec();
            a.extend(extra.iter().map(Into::into));
            a
        };
        let Ok(Cli { command: Command::Collect(args), .. }) = parse(argv(&[])) else { panic!("not parsed") };
        assert_eq!((args.out.to_str(), args.transitions), (Some("runs/from-file.hdf5"), 500));
        // The command line still wins.
        let Ok(Cli { command: Command::Collect(args), .. }) = parse(argv(&["--out", "x.npz"])) else {
            panic!()
        };
        assert_eq!(args.out.to_str(), Some("x.npz"));
        // Without the key the flag is still required.
        std::fs::write(&file, "transitions = 500\n").unwrap();
        assert!(matches!(parse(argv(&[])), Err(Parse::Clap(_))));
        std::fs::remove_dir_all(&dir).ok();
    }
}
