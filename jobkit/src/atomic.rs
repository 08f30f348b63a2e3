//! Files and directories replaced only by complete new ones.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::cleanup;
use crate::Error;

/// The temporary path used while `path` is being written: `.NAME.tmp-PID` beside it.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Writes `bytes` to `path` so that readers see the old file or the whole new one, never a part.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    write_with(path, |f| f.write_all(bytes))
}

/// Runs `fill` on a temporary file beside `path`, syncs it and renames it over `path`. On an
/// error, or a signal while it runs (see [`cleanup`]), the temporary file is removed and `path`
/// is untouched.
pub fn write_with(
    path: &Path,
    fill: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), Error> {
    let tmp = temp_path(path);
    let guard = cleanup::track_temp(&tmp);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    drop(guard);
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::new(path, e));
    }
    Ok(())
}

/// An output directory filled in a sibling staging directory (`.NAME.partial-PID`) and moved
/// into place by [`StagedDir::commit`]: until then the old directory, if any, is untouched; a
/// staging directory that is never committed is removed (on drop, and on a signal).
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    staging: PathBuf,
    _guard: cleanup::TempGuard,
    committed: bool,
    /// One writer per target: a second `StagedDir` of the same target fails at once.
    _lock: crate::lock::OutputLock,
    /// Names of the command's own outputs: the old directory's files of these names are an
    /// earlier run's, dropped by the commit instead of carried over.
    replaced: Vec<String>,
    /// The resume directory's registration, once it is made: a signal removes it when empty.
    resume_guard: std::sync::OnceLock<cleanup::TempGuard>,
}

impl StagedDir {
    /// Starts a new version of `target` (its parent is created when missing).
    pub fn new(target: &Path) -> Result<Self, Error> {
        if target.exists() && !target.is_dir() {
            return Err(Error::new(
                target,
                std::io::Error::new(std::io::ErrorKind::AlreadyExists, "exists and is not a directory"),
            ));
        }
        let lock = crate::lock::OutputLock::acquire(target)?;
        let name =
            target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
        let parent = target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(|e| Error::new(parent, e))?;
        let staging = parent.join(format!(".{name}.partial-{}", std::process::id()));
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(|e| Error::new(&staging, e))?;
        }
        std::fs::create_dir(&staging).map_err(|e| Error::new(&staging, e))?;
        let guard = cleanup::track_temp(&staging);
        Ok(StagedDir {
            target: target.to_path_buf(),
            staging,
            _guard: guard,
            committed: false,
            _lock: lock,
            replaced: Vec::new(),
            resume_guard: std::sync::OnceLock::new(),
        })
    }

    /// Where files go until the commit.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// The directory the commit replaces.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Declares the files (by name) the command writes, whether or not this run writes each:
    /// the old directory's files of these names are outputs of an earlier run, which the commit
    /// drops instead of carrying over beside the new ones (an earlier run's figure of a method
    /// this run did not evaluate). Every other file of the old directory is carried over.
    pub fn replaces(&mut self, names: &[&str]) {
        self.replaced.extend(names.iter().map(|n| n.to_string()));
    }

    /// A directory beside the target (`.NAME.resume`) for work that should survive an
    /// interruption (finished checkpoints a rerun reuses): unlike the staging directory it is
    /// kept when the run is abandoned or killed, and removed by a successful commit. Made now.
    /// Left behind only with files in it: an interruption before any finished work removes it.
    pub fn resume_dir(&self) -> Result<PathBuf, Error> {
        let dir = self.resume_path();
        std::fs::create_dir_all(&dir).map_err(|e| Error::new(&dir, e))?;
        let _ = self.resume_guard.get_or_init(|| cleanup::track_empty_dir(&dir));
        Ok(dir)
    }

    fn resume_path(&self) -> PathBuf {
        let name = self.target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        self.target.with_file_name(format!(".{name}.resume"))
    }

    /// Replaces the target with the staged directory: files of the old one that the new one
    /// does not have are moved over (inputs and the user's own files survive), the old one is
    /// renamed aside, the new one renamed into place, then the old one removed.
    pub fn commit(mut self) -> Result<PathBuf, Error> {
        if self.target.is_dir() {
            let entries = std::fs::read_dir(&self.target).map_err(|e| Error::new(&self.target, e))?;
            for entry in entries.flatten() {
                let staged = self.staging.join(entry.file_name());
                let earlier_output = self.replaced.iter().any(|n| *n == *entry.file_name().to_string_lossy());
                if !staged.exists() && !earlier_output {
                    std::fs::rename(entry.path(), &staged).map_err(|e| Error::new(&entry.path(), e))?;
                }
            }
        }
        let old = self.staging.with_file_name(
            self.staging
                .file_name()
                .map(|n| n.to_string_lossy().replace(".partial-", ".old-"))
                .unwrap_or_default(),
        );
        let had_old = self.target.exists();
        if had_old {
            std::fs::rename(&self.target, &old).map_err(|e| Error::new(&self.target, e))?;
        }
        if let Err(e) = std::fs::rename(&self.staging, &self.target) {
            if had_old {
                let _ = std::fs::rename(&old, &self.target);
            }
            return Err(Error::new(&self.target, e));
        }
        self.committed = true;
        let resume = self.resume_path();
        if resume.is_dir() {
            std::fs::remove_dir_all(&resume).map_err(|e| Error::new(&resume, e))?;
        }
        if had_old {
            std::fs::remove_dir_all(&old).map_err(|e| Error::new(&old, e))?;
        }
        Ok(self.target.clone())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
            if self.resume_guard.get().is_some() {
                // Only when nothing finished went into it.
                let _ = std::fs::remove_dir(self.resume_path());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("jobkit-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temp() {
        let dir = scratch("write");
        let path = dir.join("f.txt");
        write_bytes(&path, b"old").unwrap();
        let err = write_with(&path, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        })
        .unwrap_err();
        assert!(err.to_string().contains("disk full"), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        assert!(!temp_path(&path).exists());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_staged_directory_replaces_the_old_one_only_on_commit() {
        let dir = scratch("staged");
        let target = dir.join("run");
        std::fs::create_dir_all(&target).unwrap();
        std::fs::write(target.join("report.md"), "old").unwrap();
        std::fs::write(target.join("notes.txt"), "mine").unwrap();
        {
            let staged = StagedDir::new(&target).unwrap();
            std::fs::write(staged.path().join("report.md"), "new, unfinished").unwrap();
            // Dropped without a commit: an interrupted run.
        }
        assert_eq!(std::fs::read_to_string(target.join("report.md")).unwrap(), "old");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1, "the staging directory is gone");
        let staged = StagedDir::new(&target).unwrap();
        std::fs::write(staged.path().join("report.md"), "new").unwrap();
        staged.commit().unwrap();
        assert_eq!(std::fs::read_to_string(target.join("report.md")).unwrap(), "new");
        assert_eq!(
            std::fs::read_to_string(target.join("notes.txt")).unwrap(),
            "mine",
            "other files are kept"
        );
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1, "the old directory is gone");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_earlier_runs_outputs_are_dropped_and_the_resume_directory_goes_with_the_commit() {
        let dir = scratch("replaced");
        let target = dir.join("run");
        std::fs::create_dir_all(&target).unwrap();
        for f in ["report.md", "sweep.png", "data.hdf5"] {
            std::fs::write(target.join(f), "old").unwrap();
        }
        let mut staged = StagedDir::new(&target).unwrap();
        staged.replaces(&["report.md", "sweep.png"]);
        let resume = staged.resume_dir().unwrap();
        std::fs::write(resume.join("ckpt"), "kept while the run lives").unwrap();
        drop(staged);
        assert!(resume.join("ckpt").exists(), "an abandoned run keeps its resume directory");
        let mut staged = StagedDir::new(&target).unwrap();
        staged.replaces(&["report.md", "sweep.png"]);
        std::fs::write(staged.path().join("report.md"), "new").unwrap();
        staged.commit().unwrap();
        assert_eq!(std::fs::read_to_string(target.join("report.md")).unwrap(), "new");
        assert!(!target.join("sweep.png").exists(), "the earlier run's figure is not carried over");
        assert!(target.join("data.hdf5").exists(), "an input is");
        assert!(!resume.exists(), "the commit removes the resume directory");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_empty_resume_directory_is_not_left_behind() {
        let dir = scratch("empty-resume");
        let target = dir.join("run");
        let staged = StagedDir::new(&target).unwrap();
        let resume = staged.resume_dir().unwrap();
        assert!(cleanup::tracked_temps().iter().all(|p| *p != resume), "a signal removes it only when empty");
        drop(staged);
        assert!(!resume.exists(), "nothing finished went into it");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
