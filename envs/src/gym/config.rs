//! How the bridge starts its child: interpreter, imports, timeouts.

use std::path::PathBuf;
use std::time::Duration;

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
    /// `FBSAFE_GYM_TIMEOUT` and `FBSAFE_GYM_MAKE_TIMEOUT` (seconds) when set.
    pub fn from_env() -> Self {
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
        let secs = |var: &str, default: Duration| {
            std::env::var(var)
                .ok()
                .and_then(|v| v.parse::<f64>().ok())
                .filter(|s| s.is_finite() && *s > 0.0)
                .map_or(default, Duration::from_secs_f64)
        };
        GymConfig {
            python,
            imports,
            timeout: secs("FBSAFE_GYM_TIMEOUT", defaults.timeout),
            make_timeout: secs("FBSAFE_GYM_MAKE_TIMEOUT", defaults.make_timeout),
            ..defaults
        }
    }
}
