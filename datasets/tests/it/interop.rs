//! Interoperability with h5py: a file written by h5py loads here, and a file written here loads
//! in h5py with the same values, dtypes and shapes.
//!
//! Needs a Python with h5py and numpy: `FBSAFE_PYTHON`, or the workspace's `.venv` (made by
//! `.ci/run` or `python3 -m venv .venv && .venv/bin/pip install h5py numpy`). Without it the
//! tests print how to enable them and pass, except under CI (`CI=true`), where they fail.

use std::path::PathBuf;
use std::process::Command;

use crate::{random_dataset, temp_dir};

fn python() -> Option<PathBuf> {
    let candidate = std::env::var_os("FBSAFE_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python"));
    let ok = Command::new(&candidate)
        .args(["-c", "import h5py, numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if ok {
        return Some(candidate);
    }
    let how = "set FBSAFE_PYTHON to a Python with h5py and numpy, or run \
               `python3 -m venv .venv && .venv/bin/pip install h5py numpy` at the workspace root";
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!(
            "h5py interop tests need Python with h5py under CI ({} not usable): {how}",
            candidate.display()
        );
    }
    eprintln!("SKIPPED: h5py interop test: no Python with h5py at {}; {how}", candidate.display());
    None
}

fn run_python(py: &PathBuf, code: &str, arg: &std::path::Path) -> String {
    let out = Command::new(py).args(["-c", code]).arg(arg).output().unwrap();
    assert!(out.status.success(), "python failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn h5py_file_loads_in_rust() {
    let Some(py) = python() else { return };
    let dir = temp_dir("h5py-write");
    let path = dir.join("from_h5py.hdf5");
    // The DSRL layout: float32 arrays, bool flags, gzip, (N, 1) rewards in one variant.
    let code = r#"
import sys, h5py, numpy as np
n, rng = 1000, np.random.default_rng(0)
with h5py.File(sys.argv[1], "w") as f:
    f.create_dataset("observations", data=(np.arange(n * 7) / 7).reshape(n, 7).astype(np.float32), compression="gzip")
    f.create_dataset("next_observations", data=(np.arange(n * 7) / 7 + 1).reshape(n, 7).astype(np.float32), compression="gzip")
    f.create_dataset("actions", data=np.linspace(-1, 1, n * 2).reshape(n, 2).astype(np.float32), compression="gzip")
    f.create_dataset("rewards", data=np.arange(n, dtype=np.float32).reshape(n, 1), compression="gzip")
    f.create_dataset("costs", data=(np.arange(n) % 3 == 0).astype(np.float32), compression="gzip")
    f.create_dataset("terminals", data=np.zeros(n, dtype=bool), compression="gzip")
    f.create_dataset("timeouts", data=(np.arange(n) % 100 == 99), compression="gzip")
"#;
    run_python(&py, code, &path);
    let d = datasets::load(&path).unwrap();
    assert_eq!((d.len(), d.obs_dim(), d.act_dim()), (1000, 7, 2));
    assert_eq!(d.obs(3)[2], (3 * 7 + 2) as f32 / 7.0);
    assert_eq!(d.next_obs(999)[6], (999 * 7 + 6) as f32 / 7.0 + 1.0);
    assert_eq!(d.rewards()[500], 500.0);
    assert_eq!(d.costs()[3], 1.0);
    assert_eq!(d.episodes().len(), 10);
    assert_eq!(d.episode_returns()[0], (0..100).sum::<i32>() as f64);
}

#[test]
fn a_file_declaring_rows_it_never_wrote_is_refused_before_reading() {
    let Some(py) = python() else { return };
    let dir = temp_dir("h5py-unwritten");
    let path = dir.join("declared.hdf5");
    // 1e8 chunked rows declared, one chunk of each key written: a few KB on disk.
    let code = r#"
import sys, h5py, numpy as np
n = 100_000_000
with h5py.File(sys.argv[1], "w") as f:
    for k, w in [("observations", 7), ("next_observations", 7), ("actions", 2)]:
        d = f.create_dataset(k, shape=(n, w), dtype=np.float32, chunks=(1024, w), compression="gzip")
        d[0:1024] = 0.5
    for k in ["rewards", "costs", "terminals", "timeouts"]:
        d = f.create_dataset(k, shape=(n,), dtype=np.float32, chunks=(1024,), compression="gzip")
        d[0:1024] = 0.0
"#;
    run_python(&py, code, &path);
    assert!(std::fs::metadata(&path).unwrap().len() < 1 << 20);
    let started = std::time::Instant::now();
    let e = datasets::load(&path).unwrap_err().to_string();
    assert!(e.contains("chunks were never written") && e.contains("100000000 rows"), "{e}");
    assert!(started.elapsed().as_secs() < 5, "refused only after {:?}", started.elapsed());
}

#[test]
fn rust_file_loads_in_h5py() {
    let Some(py) = python() else { return };
    let dir = temp_dir("h5py-read");
    let path = dir.join("from_rust.hdf5");
    // More rows than one chunk (32768) and than 65536, which once broke h5py's reader.
    let n = 70_000;
    let d = random_dataset(n, 7, 2, 11);
    datasets::save(&d, &path).unwrap();
    let code = r#"
import sys, json, h5py
with h5py.File(sys.argv[1], "r") as f:
    out = {k: {"shape": list(f[k].shape), "dtype": str(f[k].dtype), "compression": f[k].compression,
               "sum": float(f[k][...].astype("float64").sum())} for k in f.keys()}
    out["obs_row_5"] = f["observations"][5].tolist()
    out["terminals_true"] = int(f["terminals"][...].sum())
print(json.dumps(out))
"#;
    let out = run_python(&py, code, &path);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for (key, shape) in [
        ("observations", vec![n, 7]),
        ("next_observations", vec![n, 7]),
        ("actions", vec![n, 2]),
        ("rewards", vec![n]),
        ("costs", vec![n]),
        ("terminals", vec![n]),
        ("timeouts", vec![n]),
    ] {
        let got: Vec<usize> =
            v[key]["shape"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap() as usize).collect();
        assert_eq!(got, shape, "{key}");
        assert_eq!(v[key]["compression"], "gzip", "{key}");
        let want = if key == "terminals" || key == "timeouts" { "bool" } else { "float32" };
        assert_eq!(v[key]["dtype"], want, "{key}");
    }
    let row: Vec<f32> =
        v["obs_row_5"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect();
    assert_eq!(row, d.obs(5));
    let rsum: f64 = d.rewards().iter().map(|&r| f64::from(r)).sum();
    assert!((v["rewards"]["sum"].as_f64().unwrap() - rsum).abs() < 1e-3);
    assert_eq!(v["terminals_true"].as_u64().unwrap() as usize, d.terminals().iter().filter(|&&t| t).count());
}
