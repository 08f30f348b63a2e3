//! `fbsafe grid slurm`: the plan as Slurm job arrays, one per stage, each task of an array
//! running `fbsafe grid job --plan ROOT/plan.json --stage S --index $SLURM_ARRAY_TASK_ID`
//! (the same job runner as `grid run`: finished jobs are skipped, markers written on success),
//! and `submit.sh`, which submits the arrays with `--dependency=afterok` on the stages each
//! reads. Nothing in the scripts is specific to one cluster beyond the grid file's partition,
//! account, cores, memory and time.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;

use super::plan::{Plan, Stage};

/// Writes `ROOT/slurm/STAGE.sbatch` for every stage with jobs and `ROOT/slurm/submit.sh`;
/// returns the paths written.
pub fn write(plan: &Plan, root: &Path, exe: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let dir = root.join("slurm");
    std::fs::create_dir_all(dir.join("logs")).with_context(|| format!("creating {}", dir.display()))?;
    let root = std::path::absolute(root).with_context(|| format!("resolving {}", root.display()))?;
    let exe = std::path::absolute(exe)?;
    let r = &plan.spec.resources;
    let mut written = Vec::new();
    let stages: Vec<Stage> = Stage::ALL.into_iter().filter(|s| !plan.stage(*s).is_empty()).collect();
    for &stage in &stages {
        let n = plan.stage(stage).len();
        let mut s = String::new();
        let _ = writeln!(s, "#!/bin/bash");
        let _ =
            writeln!(s, "# {} jobs of stage {} of grid {} (fbsafe grid slurm).", n, stage.name(), plan.name);
        let _ = writeln!(s, "#SBATCH --job-name=fbsafe-{}-{}", plan.name, stage.name());
        let _ = writeln!(s, "#SBATCH --array=0-{}", n - 1);
        let _ = writeln!(s, "#SBATCH --ntasks=1");
        let _ = writeln!(s, "#SBATCH --cpus-per-task={}", r.cpus);
        let _ = writeln!(s, "#SBATCH --mem={}G", r.mem_gb);
        let _ = writeln!(s, "#SBATCH --time={}", r.time_minutes);
        let _ = writeln!(s, "#SBATCH --output={}/slurm/logs/{}-%a.out", root.display(), stage.name());
        if !r.partition.is_empty() {
            let _ = writeln!(s, "#SBATCH --partition={}", r.partition);
        }
        if !r.account.is_empty() {
            let _ = writeln!(s, "#SBATCH --account={}", r.account);
        }
        let _ = writeln!(s, "set -euo pipefail");
        let _ = writeln!(
            s,
            "exec {} grid job --plan {} --stage {} --index \"$SLURM_ARRAY_TASK_ID\"",
            quote(&exe),
            quote(&root.join("plan.json")),
            stage.name()
        );
        let path = dir.join(format!("{}.sbatch", stage.name()));
        jobkit::atomic::write_bytes(&path, s.as_bytes())?;
        written.push(path);
    }
    let mut s = String::new();
    let _ = writeln!(s, "#!/bin/bash");
    let _ = writeln!(
        s,
        "# Submits grid {}'s job arrays in dependency order; prints each array's job id.",
        plan.name
    );
    let _ = writeln!(s, "set -euo pipefail");
    let _ = writeln!(s, "cd \"$(dirname \"$0\")\"");
    for &stage in &stages {
        let after: Vec<String> = stage
            .after()
            .iter()
            .filter(|a| stages.contains(a))
            .map(|a| format!("${{{}}}", var(*a)))
            .collect();
        let dependency = if after.is_empty() {
            String::new()
        } else {
            format!(" --dependency=afterok:{}", after.join(":"))
        };
        let _ = writeln!(s, "{}=$(sbatch --parsable{dependency} {}.sbatch)", var(stage), stage.name());
        let _ = writeln!(s, "echo \"{}: job ${{{}}}\"", stage.name(), var(stage));
    }
    let path = dir.join("submit.sh");
    jobkit::atomic::write_bytes(&path, s.as_bytes())?;
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755))?;
    written.push(path);
    Ok(written)
}

/// The shell variable holding a stage's job id.
fn var(stage: Stage) -> String {
    stage.name().replace('-', "_")
}

fn quote(path: &Path) -> String {
    format!("'{}'", path.display().to_string().replace('\'', "'\\''"))
}
