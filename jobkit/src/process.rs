//! Child processes waited on with a timeout: the child is killed and reaped when it runs past
//! it, on every error, and (through [`crate::cleanup`]) on a signal.

use std::io::Read;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::cleanup;

/// Why a child gave no output.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// It could not be started.
    #[error("could not start {program}: {cause}")]
    Start {
        /// The program.
        program: String,
        /// What the system said.
        cause: std::io::Error,
    },
    /// It ran past the timeout and was killed.
    #[error("{program} ran past its {secs:.0} s timeout and was stopped")]
    Timeout {
        /// The program.
        program: String,
        /// The timeout.
        secs: f64,
    },
    /// Waiting on it failed.
    #[error("waiting for {program}: {cause}")]
    Wait {
        /// The program.
        program: String,
        /// What the system said.
        cause: std::io::Error,
    },
}

/// Runs `cmd` to completion with its stdout and stderr captured, killing it after `timeout`.
pub fn output_with_timeout(cmd: &mut Command, timeout: Duration) -> Result<Output, RunError> {
    let program = cmd.get_program().to_string_lossy().into_owned();
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|cause| RunError::Start { program: program.clone(), cause })?;
    let _guard = cleanup::track_child(child.id());
    let drain = |pipe: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_end(&mut buf);
            }
            buf
        })
    };
    let out = drain(child.stdout.take().map(|p| Box::new(p) as Box<dyn Read + Send>));
    let err = drain(child.stderr.take().map(|p| Box::new(p) as Box<dyn Read + Send>));
    let deadline = Instant::now() + timeout;
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) if Instant::now() >= deadline => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(RunError::Timeout { program, secs: timeout.as_secs_f64() });
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(10)),
            Err(cause) => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(RunError::Wait { program, cause });
            }
        }
    };
    Ok(Output { status, stdout: out.join().unwrap_or_default(), stderr: err.join().unwrap_or_default() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_child_past_its_timeout_is_stopped() {
        let started = Instant::now();
        let err =
            output_with_timeout(Command::new("sleep").arg("30"), Duration::from_millis(200)).unwrap_err();
        assert!(matches!(err, RunError::Timeout { .. }), "{err}");
        assert!(started.elapsed() < Duration::from_secs(5));
        let out = output_with_timeout(Command::new("echo").arg("hi"), Duration::from_secs(10)).unwrap();
        assert_eq!(out.stdout, b"hi\n");
        assert!(matches!(
            output_with_timeout(&mut Command::new("/no/such/program"), Duration::from_secs(1)),
            Err(RunError::Start { .. })
        ));
    }
}
