//! The child Python process: started, sent length-prefixed requests, read back framed replies
//! within a timeout, killed and reaped on every way out.

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rustix::event::{PollFd, PollFlags, Timespec};
use rustix::fs::OFlags;
use rustix::io::Errno;

use super::config::GymConfig;
use super::wire::{MAGIC, PROTOCOL};
use crate::error::{Error, Result};

/// The largest reply frame the bridge reads: a make reply's JSON bounds or a step's values.
const MAX_REPLY: usize = 64 << 20;

/// The child's program.
const BRIDGE_PY: &str = include_str!("../../python/fbsafe_gym_bridge.py");
/// Bytes of stderr kept for error messages.
const STDERR_TAIL: usize = 4096;

/// A running bridge child and its pipes.
pub(crate) struct BridgeChild {
    id: String,
    child: Child,
    stdin: Option<ChildStdin>,
    stdout: ChildStdout,
    inbox: Vec<u8>,
    stderr: Arc<Mutex<VecDeque<u8>>>,
    spin: Duration,
    /// Set once the child is unusable; every later request returns it.
    dead: Option<String>,
    /// Keeps the child registered for a kill on SIGINT/SIGTERM while it lives.
    _tracked: jobkit::cleanup::ChildGuard,
}

impl BridgeChild {
    /// Starts the bridge program under `config.python` for the environment `id`.
    pub fn spawn(id: &str, config: &GymConfig) -> Result<Self> {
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
        let tracked = jobkit::cleanup::track_child(child.id());
        let stdin = child.stdin.take();
        let stdout = child.stdout.take().ok_or_else(|| bridge("no stdout pipe".into()))?;
        let stderr_pipe = child.stderr.take().ok_or_else(|| bridge("no stderr pipe".into()))?;
        let stderr = Arc::new(Mutex::new(VecDeque::with_capacity(STDERR_TAIL)));
        spawn_stderr_reader(stderr_pipe, Arc::clone(&stderr));
        // Non-blocking replies: waits spin briefly, then sleep in poll with the timeout.
        rustix::fs::fcntl_getfl(&stdout)
            .and_then(|flags| rustix::fs::fcntl_setfl(&stdout, flags | OFlags::NONBLOCK))
            .map_err(|e| bridge(format!("could not make the reply pipe non-blocking: {e}")))?;
        Ok(BridgeChild {
            id: id.to_string(),
            child,
            stdin,
            stdout,
            inbox: Vec::new(),
            stderr,
            spin: config.spin,
            dead: None,
            _tracked: tracked,
        })
    }

    /// Kills the child and returns the error `what`, with its exit status and stderr; every
    /// later request fails with it.
    pub fn fail(&mut self, what: String) -> Error {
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
    pub fn request(&mut self, body: &[u8], timeout: Duration, what: &str) -> Result<Vec<u8>> {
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

    /// The next reply frame's body (at most [`MAX_REPLY`] bytes), within `timeout`; anything that is not a frame, the end of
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
                if len > MAX_REPLY {
                    return Err(format!(
                        "the child announced a reply of {len} bytes, more than the {MAX_REPLY} a bridge \
                         reply can have (a million-value observation is 8 MB)"
                    ));
                }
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
                            "nothing within the {:.1} s timeout (hung or stopped?); killed it \
                             (--gym-timeout / --gym-make-timeout change the limits)",
                            timeout.as_secs_f64()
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
}

impl Drop for BridgeChild {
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
