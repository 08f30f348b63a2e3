//! A bridge to Python Gymnasium environments: [`GymEnv`] implements [`Env`] by driving the
//! environment in a child Python process over a length-prefixed binary protocol on its pipes
//! (`envs/python/fbsafe_gym_bridge.py`, embedded in this crate and passed with `python -c`).
//!
//! - Spaces come from the Python side. For the Bullet-Safety-Gym ids this crate re-implements
//!   (`SafetyBallRun-v0`, ...), the spec's task description (layout, reward, constraint) and name
//!   are the native environment's, after checking the dimensions agree, so tasks, checkpoints and
//!   DSRL reference ranges carry over; any other id gets a spec named `gym:ID` with no layout.
//! - Seeds go to `reset(seed=...)` and to numpy's and Python's global generators
//!   (bullet-safety-gym 1.4.0 ignores the former and draws from numpy's generator).
//! - `info["cost"]` is the step's cost; `info["cost_*"]` entries are kept
//!   ([`GymEnv::extra_costs`]) and are the constraint signals of an unknown env.
//! - Robust: a child that dies, hangs past the timeout, prints something that is not a reply, or
//!   returns the wrong number of values gives an [`Error::Bridge`] naming what was expected and
//!   what came (with the tail of the child's stderr); it is killed and always reaped. Since
//!   [`Env::reset`] cannot fail, a failed reset returns zeros and its error comes back from the
//!   next step ([`GymEnv::try_reset`] returns it directly).

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rustix::event::{PollFd, PollFlags, Timespec};
use rustix::fs::OFlags;
use rustix::io::Errno;

use crate::env::{Env, EnvSpec, ObsLayout, Step};
use crate::error::{Error, Result};
use crate::space::BoxSpace;
use crate::task::{BoundConstraint, Constraint, Transition};

/// The child's program.
const BRIDGE_PY: &str = include_str!("../python/fbsafe_gym_bridge.py");
/// Protocol version passed to the child (it refuses another).
const PROTOCOL: &str = "1";
/// The first word of every reply.
const MAGIC: u32 = 0xFB5A_FE01;
/// Bytes of stderr kept for error messages.
const STDERR_TAIL: usize = 4096;
/// Bounds at or beyond this magnitude are infinite (JSON has no infinity).
const INFINITE: f64 = 1e307;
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
    /// exists in the working directory, else `python3`) and the imports from
    /// `FBSAFE_GYM_IMPORTS` (comma-separated) when set.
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
        GymConfig { python, imports, ..GymConfig::default() }
    }
}

/// A Gymnasium environment in a child Python process.
pub struct GymEnv {
    id: String,
    spec: EnvSpec,
    child: Child,
    stdin: Option<ChildStdin>,
    stdout: ChildStdout,
    inbox: Vec<u8>,
    stderr: Arc<Mutex<VecDeque<u8>>>,
    timeout: Duration,
    spin: Duration,
    /// Set once the child is unusable; every later call returns it.
    dead: Option<String>,
    /// An error of a reset, returned by the next step.
    deferred: Option<Error>,
    constraint: Option<BoundConstraint>,
    extra: Vec<f64>,
    started: bool,
    over: bool,
    steps: usize,
    last_obs: Vec<f64>,
    buf: Vec<u8>,
}

impl std::fmt::Debug for GymEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GymEnv").field("id", &self.id).field("spec", &self.spec.name).finish()
    }
}

impl GymEnv {
    /// Starts the child and makes the environment `id` (a registered Gymnasium id).
    pub fn make(id: &str, config: &GymConfig) -> Result<Self> {
        let bridge = |what: String| Error::Bridge { id: id.to_string(), what };
        let mut child = Command::new(&config.python)
            .arg("-u")
            .arg("-c")
            .arg(BRIDGE_PY)
            .arg(PROTOCOL)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                bridge(format!(
                    "could not start the Python interpreter {}: {e} (set FBSAFE_PYTHON or run \
                     scripts/setup-python.sh)",
                    config.python.display()
                ))
            })?;
        let stdin = child.stdin.take();
        let stdout = child.stdout.take().ok_or_else(|| bridge("no stdout pipe".into()))?;
        let stderr_pipe = child.stderr.take().ok_or_else(|| bridge("no stderr pipe".into()))?;
        let stderr = Arc::new(Mutex::new(VecDeque::with_capacity(STDERR_TAIL)));
        spawn_stderr_reader(stderr_pipe, Arc::clone(&stderr));
        // Non-blocking replies: waits spin briefly, then sleep in poll with the timeout.
        rustix::fs::fcntl_getfl(&stdout)
            .and_then(|flags| rustix::fs::fcntl_setfl(&stdout, flags | OFlags::NONBLOCK))
            .map_err(|e| bridge(format!("could not make the reply pipe non-blocking: {e}")))?;
        let imports = config.imports.clone().unwrap_or_else(|| {
            if id.starts_with("Safety") {
                vec!["bullet_safety_gym".to_string()]
            } else {
                Vec::new()
            }
        });
        let native = crate::registry::make(id).ok().map(|e| e.spec().clone());
        let mut env = GymEnv {
            id: id.to_string(),
            spec: native.clone().unwrap_or_else(|| placeholder_spec(id)),
            child,
            stdin,
            stdout,
            inbox: Vec::new(),
            stderr,
            timeout: config.timeout,
            spin: config.spin,
            dead: None,
            deferred: None,
            constraint: None,
            extra: Vec::new(),
            started: false,
            over: false,
            steps: 0,
            last_obs: Vec::new(),
            buf: Vec::new(),
        };
        let kwargs: serde_json::Value = serde_json::from_str(&config.kwargs_json)
            .map_err(|e| bridge(format!("kwargs {:?} are not a JSON object: {e}", config.kwargs_json)))?;
        let paths: Vec<String> = config.sys_path.iter().map(|p| p.display().to_string()).collect();
        let request =
            serde_json::json!({ "id": id, "imports": imports, "kwargs": kwargs, "sys_path": paths });
        let mut body = vec![b'M'];
        body.extend(request.to_string().as_bytes());
        let reply = env.request(&body, config.make_timeout, "make")?;
        let made: MadeSpec = serde_json::from_slice(&reply)
            .map_err(|e| env.fail(format!("the reply to make is not the expected JSON: {e}")))?;
        env.spec = match native {
            Some(native) => {
                if native.obs_dim() != made.obs_dim || native.action_dim() != made.act_dim {
                    return Err(env.fail(format!(
                        "{id} has {} observation and {} action dims, the native {} has {} and {}",
                        made.obs_dim,
                        made.act_dim,
                        native.name,
                        native.obs_dim(),
                        native.action_dim()
                    )));
                }
                EnvSpec {
                    observation_space: made.obs_space(),
                    action_space: made.act_space(),
                    max_episode_steps: if made.max_episode_steps > 0 {
                        made.max_episode_steps
                    } else {
                        native.max_episode_steps
                    },
                    ..native
                }
            }
            None => EnvSpec {
                observation_space: made.obs_space(),
                action_space: made.act_space(),
                max_episode_steps: made.max_episode_steps,
                ..placeholder_spec(id)
            },
        };
        if made.obs_space().dim() != made.obs_dim || made.act_space().dim() != made.act_dim {
            return Err(env.fail("the space bounds do not have the stated dimensions".into()));
        }
        env.constraint = env.spec.cost.bind(&env.spec).ok();
        Ok(env)
    }

    /// The Gymnasium id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The `info["cost_*"]` values of the last step, sorted by key.
    pub fn extra_costs(&self) -> &[f64] {
        &self.extra
    }

    /// Like [`Env::reset`], returning the error instead of deferring it.
    pub fn try_reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        self.deferred = None;
        let mut body = vec![b'R', u8::from(seed.is_some())];
        body.extend(seed.unwrap_or(0).to_le_bytes());
        let reply = self.request(&body, self.timeout, "reset")?;
        let (obs, _) = self.observation(&reply, "reset")?;
        self.started = true;
        self.over = false;
        self.steps = 0;
        self.last_obs.clone_from(&obs);
        Ok(obs)
    }

    /// The error of a dead child, with its exit status and stderr.
    fn fail(&mut self, what: String) -> Error {
        let _ = self.child.kill();
        let status = self.child.wait().map(|s| s.to_string()).unwrap_or_else(|e| e.to_string());
        let tail = self.stderr_tail();
        let what = if tail.is_empty() {
            format!("{what} (child {status})")
        } else {
            format!("{what} (child {status}; its stderr ends with:\n{tail})")
        };
        self.dead = Some(what.clone());
        self.stdin = None;
        Error::Bridge { id: self.id.clone(), what }
    }

    fn stderr_tail(&self) -> String {
        // Give the reader thread a moment to drain what the child wrote before it died.
        std::thread::sleep(Duration::from_millis(50));
        let tail = self.stderr.lock().map(|t| t.iter().copied().collect::<Vec<u8>>()).unwrap_or_default();
        String::from_utf8_lossy(&tail).trim().to_string()
    }

    /// Sends one request and waits for its reply body (status byte stripped).
    fn request(&mut self, body: &[u8], timeout: Duration, what: &str) -> Result<Vec<u8>> {
        if let Some(why) = &self.dead {
            return Err(Error::Bridge { id: self.id.clone(), what: format!("the child is gone: {why}") });
        }
        let mut frame = (body.len() as u32).to_le_bytes().to_vec();
        frame.extend_from_slice(body);
        let sent = match self.stdin.as_mut() {
            Some(stdin) => stdin.write_all(&frame).and_then(|()| stdin.flush()),
            None => Err(std::io::Error::other("stdin closed")),
        };
        if let Err(e) = sent {
            return Err(self.fail(format!("could not send the {what} request: {e}")));
        }
        let reply = match self.read_frame(timeout) {
            Ok(reply) => reply,
            Err(why) => return Err(self.fail(format!("no reply to {what}: {why}"))),
        };
        match reply.split_first() {
            Some((0, rest)) => Ok(rest.to_vec()),
            Some((1, rest)) => Err(Error::Bridge {
                id: self.id.clone(),
                what: format!("Python raised during {what}:\n{}", String::from_utf8_lossy(rest).trim()),
            }),
            _ => Err(self.fail(format!("malformed reply to {what}: status byte {:?}", reply.first()))),
        }
    }

    /// The next reply frame's body, within `timeout`; anything that is not a frame, the end of
    /// the stream and the timeout are errors.
    fn read_frame(&mut self, timeout: Duration) -> std::result::Result<Vec<u8>, String> {
        let started = Instant::now();
        let mut chunk = [0u8; 4096];
        loop {
            if self.inbox.len() >= 4 {
                let magic = u32::from_le_bytes([self.inbox[0], self.inbox[1], self.inbox[2], self.inbox[3]]);
                if magic != MAGIC {
                    let shown = &self.inbox[..self.inbox.len().min(200)];
                    return Err(format!(
                        "the child wrote something that is not a bridge reply: {:?}",
                        String::from_utf8_lossy(shown)
                    ));
                }
            }
            if self.inbox.len() >= 8 {
                let len =
                    u32::from_le_bytes([self.inbox[4], self.inbox[5], self.inbox[6], self.inbox[7]]) as usize;
                if self.inbox.len() >= 8 + len {
                    let body = self.inbox[8..8 + len].to_vec();
                    self.inbox.drain(..8 + len);
                    return Ok(body);
                }
            }
            match rustix::io::read(&self.stdout, &mut chunk) {
                Ok(0) => return Err("the child closed its output (it exited)".into()),
                Ok(n) => self.inbox.extend_from_slice(&chunk[..n]),
                Err(Errno::AGAIN) | Err(Errno::INTR) => {
                    let waited = started.elapsed();
                    if waited >= timeout {
                        return Err(format!(
                            "nothing within {:.1} s (hung?); killed it",
                            waited.as_secs_f64()
                        ));
                    }
                    if waited < self.spin {
                        std::hint::spin_loop();
                        continue;
                    }
                    let left = timeout - waited;
                    let ts = Timespec { tv_sec: left.as_secs() as _, tv_nsec: left.subsec_nanos() as _ };
                    let mut fds = [PollFd::new(&self.stdout, PollFlags::IN)];
                    match rustix::event::poll(&mut fds, Some(&ts)) {
                        Ok(_) | Err(Errno::INTR) => {}
                        Err(e) => return Err(format!("poll failed: {e}")),
                    }
                }
                Err(e) => return Err(format!("reading the reply failed: {e}")),
            }
        }
    }

    /// The observation at the start of a reply (`u32 n`, then `n` f64), checked to have the
    /// spec's length; returns it and the rest of the reply.
    fn observation<'a>(&mut self, bytes: &'a [u8], what: &str) -> Result<(Vec<f64>, &'a [u8])> {
        let want = self.spec.obs_dim();
        let n = bytes.get(..4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
        match n {
            Some(n) if n == want && bytes.len() >= 4 + 8 * n => Ok((
                bytes[4..4 + 8 * n]
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                    .collect(),
                &bytes[4 + 8 * n..],
            )),
            Some(n) if n != want => {
                Err(self
                    .fail(format!("the observation of {what} has {n} values, the observation space {want}")))
            }
            _ => Err(self.fail(format!("the reply to {what} is cut short ({} bytes)", bytes.len()))),
        }
    }
}

impl Env for GymEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        match self.try_reset(seed) {
            Ok(obs) => obs,
            Err(e) => {
                self.deferred = Some(e);
                vec![0.0; self.spec.obs_dim()]
            }
        }
    }

    fn step_into(&mut self, action: &[f64], out: &mut Step) -> Result<()> {
        if let Some(e) = self.deferred.take() {
            return Err(e);
        }
        if !self.started {
            return Err(Error::NotReset);
        }
        if self.over {
            return Err(Error::EpisodeOver { steps: self.steps });
        }
        let mut clipped = vec![0.0; self.spec.action_dim()];
        self.spec.action_space.clip_action(action, &mut clipped)?;
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        buf.push(b'S');
        for v in &clipped {
            buf.extend(v.to_le_bytes());
        }
        let reply = self.request(&buf, self.timeout, "step");
        self.buf = buf;
        let reply = reply?;
        let (obs, tail) = self.observation(&reply, "step")?;
        if tail.len() < 22 {
            return Err(self.fail(format!(
                "the reply to step has {} bytes after the observation, expected at least 22 (reward, cost, flags)",
                tail.len()
            )));
        }
        let f = |i: usize| f64::from_le_bytes(tail[i..i + 8].try_into().unwrap_or([0; 8]));
        let (reward, cost) = (f(0), f(8));
        let (terminated, truncated) = (tail[16] != 0, tail[17] != 0);
        let n_extra = u32::from_le_bytes(tail[18..22].try_into().unwrap_or([0; 4])) as usize;
        if tail.len() != 22 + 8 * n_extra {
            return Err(self.fail(format!(
                "the reply to step has {} bytes after the observation, expected {} for {n_extra} extra costs",
                tail.len(),
                22 + 8 * n_extra
            )));
        }
        self.extra =
            tail[22..].chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect();
        out.constraints.clear();
        match &self.constraint {
            Some(c) => {
                out.constraints.resize(c.num_signals(), 0.0);
                c.signals_into(
                    &Transition { obs: &self.last_obs, action: &clipped, next_obs: &obs },
                    &mut out.constraints,
                );
            }
            None => out.constraints.extend_from_slice(&self.extra),
        }
        out.reward = reward;
        out.cost = cost;
        out.terminated = terminated;
        out.truncated = truncated;
        out.obs.clone_from(&obs);
        self.last_obs = obs;
        self.steps += 1;
        self.over = terminated || truncated;
        Ok(())
    }
}

impl Drop for GymEnv {
    fn drop(&mut self) {
        if self.dead.is_none() {
            if let Some(mut stdin) = self.stdin.take() {
                let _ = stdin.write_all(&1u32.to_le_bytes()).and_then(|()| stdin.write_all(b"C"));
                // Closing stdin also ends the child's loop.
            }
            let deadline = Instant::now() + Duration::from_secs(2);
            while Instant::now() < deadline {
                if let Ok(Some(_)) = self.child.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The spec of an id this crate does not re-implement.
fn placeholder_spec(id: &str) -> EnvSpec {
    EnvSpec {
        name: format!("gym:{id}"),
        observation_space: BoxSpace::uniform(0, 0.0, 0.0),
        action_space: BoxSpace::uniform(0, 0.0, 0.0),
        max_episode_steps: 0,
        dt: 0.0,
        layout: ObsLayout::default(),
        reward: None,
        cost: Constraint::All { of: Vec::new() },
    }
}

#[derive(serde::Deserialize)]
struct MadeSpec {
    obs_dim: usize,
    act_dim: usize,
    obs_low: Vec<f64>,
    obs_high: Vec<f64>,
    act_low: Vec<f64>,
    act_high: Vec<f64>,
    max_episode_steps: usize,
}

impl MadeSpec {
    fn space(low: &[f64], high: &[f64]) -> BoxSpace {
        let inf = |v: f64, sign: f64| if v.abs() >= INFINITE { sign * f64::INFINITY } else { v };
        BoxSpace {
            low: low.iter().map(|&v| inf(v, -1.0)).collect(),
            high: high.iter().map(|&v| inf(v, 1.0)).collect(),
        }
    }
    fn obs_space(&self) -> BoxSpace {
        Self::space(&self.obs_low, &self.obs_high)
    }
    fn act_space(&self) -> BoxSpace {
        Self::space(&self.act_low, &self.act_high)
    }
}

/// Keeps the last [`STDERR_TAIL`] bytes of the child's stderr.
fn spawn_stderr_reader(mut stderr: impl Read + Send + 'static, tail: Arc<Mutex<VecDeque<u8>>>) {
    std::thread::spawn(move || {
        let mut buf = [0u8; 1024];
        while let Ok(n) = stderr.read(&mut buf) {
            if n == 0 {
                return;
            }
            if let Ok(mut t) = tail.lock() {
                t.extend(&buf[..n]);
                let excess = t.len().saturating_sub(STDERR_TAIL);
                t.drain(..excess);
            }
        }
    });
}
