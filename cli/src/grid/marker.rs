//! What marks a grid job done (`DIR/job.json`, written after it succeeded, with the arguments
//! it ran with), and which ids are job ids: `STAGE/LABEL`, a directory inside the grid's root.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::plan::Job;

/// Whether `id` is a job id the builder makes: `STAGE/LABEL`, two plain path components.
pub(super) fn is_job_id(id: &str) -> bool {
    let parts: Vec<&str> = id.split('/').collect();
    parts.len() == 2
        && parts.iter().all(|p| {
            !p.is_empty()
                && *p != "."
                && *p != ".."
                && p.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        })
}

/// What a finished job leaves in its directory: the proof it is done.
#[derive(Debug, Serialize, Deserialize)]
pub struct Marker {
    /// The job's id.
    pub id: String,
    /// The arguments it ran with.
    pub args: Vec<String>,
    /// Seconds it took.
    pub secs: f64,
}

/// The marker's file.
pub fn marker_path(root: &Path, job: &Job) -> PathBuf {
    root.join(job.dir()).join("job.json")
}

/// Whether `job` finished with these very arguments.
pub fn is_done(root: &Path, job: &Job) -> bool {
    std::fs::read_to_string(marker_path(root, job))
        .ok()
        .and_then(|t| serde_json::from_str::<Marker>(&t).ok())
        .is_some_and(|m| m.id == job.id && m.args == job.args)
}
