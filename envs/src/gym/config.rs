//! How the bridge starts its child: interpreter, imports, timeouts.

use std::path::PathBuf;
use std::time::Duration;

use crate::error::{Error, Result};

/// The timeouts' range in seconds, for the environment variables and the command line's flags.
pub const TIMEOUT_SECS: std::ops::RangeInclusive<f64> = 0.001..=86_400.0;

/// The default of [`GymConfig::spin`].
const SPIN: Duration = Duration::from_micros(1000);

/// How to start the child.
#[derive(Clone, Debug, PartialEq)]
pub struct GymConfig {
    /// The Python interpreter (of a venv with gymnasium and the environment's package).
    pub python: PathBuf,
    /// Modules to import before `gymnasium.make` (they register the ids). `None`:
    /// `bullet_safety_gym` for `Safety*` ids, nothing otherwise.
    pub imports: Option<Vec<String>>,
    /// Directories put in front of Python's `sys.path` (where the imports live).
    pub sys_path: Vec<PathBuf>,
    /// Keyword arguments of `gymnasium.make`, as a JSON object.
    pub kwargs_json: String,
    /// Longest wait for the reply to a reset or step.
    pub timeout: Duration,
    /// Longest wait for the environment to be made (imports included).
    pub make_timeout: Duration,
    /// How long a wait for a reply spins before it sleeps in `poll` (default 1 ms). A process
    /// wake-up costs 25-60 µs on a VM, as much as a Ball step, so spinning through a typical
    /// step is what keeps the bridge's overhead under 20 %; it keeps one core busy while the
    /// child steps. Set it to zero when many bridged environments share few cores.
    pub spin: Duration,
}

impl Default for GymConfig {
    fn default() -> Self {
        GymConfig {
            python: PathBuf::from("python3"),
            imports: None,
            sys_path: Vec::new(),
            kwargs_json: "{}".into(),
            timeout: Duration::from_secs(30),
            make_timeout: Duration::from_secs(120),
            spin: SPIN,
        }
    }
}

impl GymConfig {
    /// The defaults with the interpreter from `FBSAFE_PYTHON` (else `.venv/bin/python` when it
    /// exists in the working directory, else `python3`), the imports from
    /// `FBSAFE_GYM_IMPORTS` (comma-separated) when set, and the timeouts from
    /// `FBSAFE_GYM_TIMEOUT` and `FBSAFE_GYM_MAKE_TIMEOUT` (seconds, in [`TIMEOUT_SECS`]) when
    /// set; a timeout that is not a number in that range is refused, naming the variable.
    pub fn from_env() -> Result<Self> {
        let python = std::env::var_os("FBSAFE_PYTHON").map(PathBuf::from).unwrap_or_else(|| {
            let venv = PathBuf::from(".venv/bin/python");
            if venv.exists() {
                venv
            } else {
                PathBuf::from("python3")
            }
        });
        let imports = std::env::var("FBSAFE_GYM_IMPORTS")
            .ok()
            .map(|s| s.split(',').map(str::trim).filter(|m| !m.is_empty()).map(String::from).collect());
        let defaults = GymConfig::default();
        Ok(GymConfig {
            python,
            imports,
            timeout: timeout_from_env("FBSAFE_GYM_TIMEOUT")?.unwrap_or(defaults.timeout),
            make_timeout: timeout_from_env("FBSAFE_GYM_MAKE_TIMEOUT")?.unwrap_or(defaults.make_timeout),
            ..defaults
        })
    }
}

/// The timeout in the environment variable `var`, when it is set: seconds in [`TIMEOUT_SECS`].
pub fn timeout_from_env(var: &str) -> Result<Option<Duration>> {
    match std::env::var(var) {
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(std::env::VarError::NotUnicode(v)) => Err(timeout_error(var, &v.to_string_lossy())),
        Ok(text) => parse_timeout(&text).map(Some).ok_or_else(|| timeout_error(var, &text)),
    }
}

/// Seconds in [`TIMEOUT_SECS`] as a duration; `None` for anything else.
fn parse_timeout(text: &str) -> Option<Duration> {
    let secs = text.trim().parse::<f64>().ok().filter(|s| TIMEOUT_SECS.contains(s))?;
    Duration::try_from_secs_f64(secs).ok()
}

fn timeout_error(var: &str, value: &str) -> Error {
    Error::Setting {
        name: var.to_string(),
        value: value.to_string(),
        expected: format!("seconds in {}..={}", TIMEOUT_SECS.start(), TIMEOUT_SECS.end()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timeouts_outside_their_range_are_refused_not_replaced() {
        assert_eq!(parse_timeout("2.5"), Some(Duration::from_millis(2500)));
        assert_eq!(parse_timeout(" 86400 "), Some(Duration::from_secs(86_400)));
        for bad in ["1e20", "1e300", "nan", "inf", "0", "-1", "1e-300", "abc", ""] {
            assert_eq!(parse_timeout(bad), None, "{bad}");
        }
        let err = timeout_error("FBSAFE_GYM_TIMEOUT", "1e20").to_string();
        assert!(err.contains("FBSAFE_GYM_TIMEOUT") && err.contains("0.001..=86400"), "{err}");
    }
}
