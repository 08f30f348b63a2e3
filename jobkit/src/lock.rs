//! One writer per output: an advisory lock (`flock`) on a hidden file beside the output,
//! `.NAME.lock`, held while the writer lives and removed when it is done. The kernel drops a
//! dead process's lock, so a crash never leaves an output locked (and a signal's clean-up
//! removes the file).

use std::fs::File;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

use rustix::fs::{flock, FlockOperation};

use crate::Error;

/// The lock of one output path, released when dropped.
#[derive(Debug)]
pub struct OutputLock {
    path: PathBuf,
    file: File,
    /// A signal's clean-up removes the lock file too.
    _guard: crate::cleanup::TempGuard,
}

impl OutputLock {
    /// Takes the lock of `output` (a file or directory, present or not), or fails at once when
    /// another process holds it. Its parent is created when missing.
    pub fn acquire(output: &Path) -> Result<Self, Error> {
        let name =
            output.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
        let parent = output.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(|e| Error::new(parent, e))?;
        let path = parent.join(format!(".{name}.lock"));
        // A holder that finished removes the file it locked; a lock taken on a file that was
        // removed (or replaced) in between is taken again on the one at the path now.
        loop {
            let file = File::options()
                .create(true)
                .truncate(false)
                .write(true)
                .open(&path)
                .map_err(|e| Error::new(&path, e))?;
            if let Err(e) = flock(&file, FlockOperation::NonBlockingLockExclusive) {
                let held = e == rustix::io::Errno::WOULDBLOCK;
                let cause = if held {
                    std::io::Error::new(
                        std::io::ErrorKind::WouldBlock,
                        format!(
                            "another process is writing {} (it holds this lock): wait for it to finish, \
                             or write somewhere else",
                            output.display()
                        ),
                    )
                } else {
                    std::io::Error::from(e)
                };
                return Err(Error::new(&path, cause));
            }
            let ours = file.metadata().map_err(|e| Error::new(&path, e))?;
            match std::fs::metadata(&path) {
                Ok(now) if now.ino() == ours.ino() && now.dev() == ours.dev() => {
                    let guard = crate::cleanup::track_temp(&path);
                    return Ok(OutputLock { path, file, _guard: guard });
                }
                _ => continue,
            }
        }
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Removed while still locked, so a waiting writer retries on a fresh file.
        let _ = std::fs::remove_file(&self.path);
        let _ = flock(&self.file, FlockOperation::Unlock);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_writer_is_refused_until_the_first_is_done() {
        let dir = std::env::temp_dir().join(format!("jobkit-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let out = dir.join("run");
        let first = OutputLock::acquire(&out).unwrap();
        assert!(first.path().ends_with(".run.lock") && first.path().exists());
        // flock locks belong to open files, so a second open in this process conflicts too.
        let err = OutputLock::acquire(&out).unwrap_err().to_string();
        assert!(err.contains("another process is writing") && err.contains("run"), "{err}");
        // Another output is independent.
        let other = OutputLock::acquire(&dir.join("other")).unwrap();
        drop(first);
        assert!(!dir.join(".run.lock").exists(), "the lock file goes with the lock");
        let again = OutputLock::acquire(&out).unwrap();
        drop((again, other));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
