//! DSRL HDF5 files: the seven arrays at the file root, gzip-compressed.
//!
//! Floats are stored as `float32`, `terminals` and `timeouts` as h5py's boolean (an 8-bit
//! enum `FALSE = 0, TRUE = 1`), `rewards` and `costs` as `(N,)`; `(N, 1)` is accepted on load
//! and squeezed, as DSRL's loader does. Float64 and integer arrays are converted on load.

use std::path::Path;

use hdf5_pure::{make_i8_type, DType, Datatype, EnumTypeBuilder, File, FileBuilder};

use crate::dataset::{Columns, Dataset};
use crate::error::{Error, Result};

/// The seven keys every DSRL file holds.
pub const KEYS: [&str; 7] =
    ["observations", "next_observations", "actions", "rewards", "costs", "terminals", "timeouts"];

/// Rows per compressed chunk: large enough for fast reads, small enough to stream. Below
/// 65536: hdf5-pure 0.47 encodes chunk dimensions of 65536 or more in a way libhdf5 (h5py)
/// rejects ("stored chunk dimension encoding length does not match").
const CHUNK_ROWS: usize = 1 << 15;

/// Reads a DSRL-format HDF5 file, validating every key (see [`Dataset::from_columns`]).
pub fn read(path: impl AsRef<Path>) -> Result<Dataset> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    from_bytes(bytes, &path.display().to_string())
}

/// Reads a DSRL-format HDF5 file held in memory; `source` names it in errors.
pub fn from_bytes(bytes: Vec<u8>, source: &str) -> Result<Dataset> {
    let corrupt = |message: String| Error::Corrupt { path: source.to_string(), format: "HDF5", message };
    if bytes.is_empty() {
        return Err(corrupt("the file is 0 bytes long".into()));
    }
    let file = File::from_bytes(bytes).map_err(|e| corrupt(e.to_string()))?;
    let names = file.root().datasets().map_err(|e| corrupt(e.to_string()))?;
    let names: Vec<String> = names.into_iter().map(|n| n.trim_start_matches('/').to_string()).collect();
    for key in KEYS {
        if !names.iter().any(|n| n == key) {
            return Err(Error::MissingKey { path: source.to_string(), key: key.to_string() });
        }
    }
    let open = |key: &str| -> Result<hdf5_pure::Dataset> {
        let ds = file.dataset(key).map_err(|e| corrupt(format!("{key}: {e}")))?;
        check_chunks(&ds, key).map_err(corrupt)?;
        Ok(ds)
    };
    let shape = |ds: &hdf5_pure::Dataset, key: &str| -> Result<Vec<usize>> {
        let s = ds.shape().map_err(|e| corrupt(format!("{key}: {e}")))?;
        Ok(s.into_iter().map(|d| d as usize).collect())
    };

    // Open every key and check its shape first (cheap), then decompress in parallel.
    let matrix = |key: &str| -> Result<(hdf5_pure::Dataset, usize)> {
        let ds = open(key)?;
        let s = shape(&ds, key)?;
        if s.len() != 2 {
            return Err(Error::BadShape { key: key.into(), expected: "(N, dim)".into(), found: s });
        }
        Ok((ds, s[1]))
    };
    let vector = |key: &str| -> Result<hdf5_pure::Dataset> {
        let ds = open(key)?;
        let s = shape(&ds, key)?;
        if !(s.len() == 1 || (s.len() == 2 && s[1] == 1)) {
            return Err(Error::BadShape { key: key.into(), expected: "(N,) or (N, 1)".into(), found: s });
        }
        Ok(ds)
    };
    let (obs_ds, obs_dim) = matrix("observations")?;
    let (next_ds, next_dim) = matrix("next_observations")?;
    if next_dim != obs_dim {
        let rows = shape(&next_ds, "next_observations")?;
        return Err(Error::BadShape {
            key: "next_observations".into(),
            expected: format!("(N, {obs_dim}) like observations"),
            found: rows,
        });
    }
    let (act_ds, act_dim) = matrix("actions")?;
    let (rew_ds, cost_ds) = (vector("rewards")?, vector("costs")?);
    let (term_ds, time_ds) = (vector("terminals")?, vector("timeouts")?);
    let (observations, next_observations, rest) = std::thread::scope(|scope| {
        let obs = scope.spawn(|| read_floats(&obs_ds, "observations", source));
        let next = scope.spawn(|| read_floats(&next_ds, "next_observations", source));
        let rest = (|| -> Result<_> {
            Ok((
                read_floats(&act_ds, "actions", source)?,
                read_floats(&rew_ds, "rewards", source)?,
                read_floats(&cost_ds, "costs", source)?,
                read_flags(&term_ds, "terminals", source)?,
                read_flags(&time_ds, "timeouts", source)?,
            ))
        })();
        let join = |h: std::thread::ScopedJoinHandle<'_, Result<Vec<f32>>>| {
            h.join().unwrap_or_else(|_| Err(Error::Invalid("HDF5 reader thread panicked".into())))
        };
        (join(obs), join(next), rest)
    });
    let (actions, rewards, costs, terminals, timeouts) = rest?;
    let cols = Columns {
        obs_dim,
        act_dim,
        observations: observations?,
        next_observations: next_observations?,
        actions,
        rewards,
        costs,
        terminals,
        timeouts,
    };
    Dataset::from_columns(cols, source)
}

/// Refuses a chunked dataset some of whose chunks were never written: HDF5 reads them as the
/// fill value, so a small file declaring millions of rows would load as that many zero rows.
/// Checked from the chunk index alone, before any data is read; an index this reader cannot
/// enumerate is not checked.
fn check_chunks(ds: &hdf5_pure::Dataset, key: &str) -> std::result::Result<(), String> {
    let (Ok(Some(chunk)), Ok(shape)) = (ds.chunk_shape(), ds.shape()) else { return Ok(()) };
    let Ok(written) = ds.chunks() else { return Ok(()) };
    let expected: u64 =
        shape.iter().zip(&chunk).map(|(&d, &c)| if c == 0 { 1 } else { d.div_ceil(c) }).product();
    if (written.len() as u64) < expected {
        return Err(format!(
            "{key}: {} of its {expected} chunks were never written (it declares {} rows the file does not \
             hold: an interrupted or truncated write?)",
            expected - written.len() as u64,
            shape.first().copied().unwrap_or(0)
        ));
    }
    Ok(())
}

fn hdf5_error(source: &str, key: &str, e: hdf5_pure::Error) -> Error {
    Error::Corrupt { path: source.to_string(), format: "HDF5", message: format!("{key}: {e}") }
}

fn dtype_of(ds: &hdf5_pure::Dataset, key: &str, source: &str) -> Result<DType> {
    ds.dtype().map_err(|e| hdf5_error(source, key, e))
}

fn read_floats(ds: &hdf5_pure::Dataset, key: &str, source: &str) -> Result<Vec<f32>> {
    match dtype_of(ds, key, source)? {
        DType::F32 => ds.read_f32().map_err(|e| hdf5_error(source, key, e)),
        DType::F64
        | DType::I8
        | DType::I16
        | DType::I32
        | DType::I64
        | DType::U8
        | DType::U16
        | DType::U32
        | DType::U64 => {
            let v = ds.read_f64().map_err(|e| hdf5_error(source, key, e))?;
            Ok(v.into_iter().map(|x| x as f32).collect())
        }
        other => Err(Error::BadDtype {
            key: key.into(),
            expected: "a float or integer".into(),
            found: other.to_string(),
        }),
    }
}

fn read_flags(ds: &hdf5_pure::Dataset, key: &str, source: &str) -> Result<Vec<bool>> {
    match dtype_of(ds, key, source)? {
        DType::Enum(_) | DType::U8 | DType::I8 => {
            let raw = ds.read_raw().map_err(|e| hdf5_error(source, key, e))?;
            crate::values::flags_from(key, &raw.into_iter().map(|b| f64::from(b as i8)).collect::<Vec<_>>())
        }
        DType::F32
        | DType::F64
        | DType::I16
        | DType::I32
        | DType::I64
        | DType::U16
        | DType::U32
        | DType::U64 => {
            let values = ds.read_f64().map_err(|e| hdf5_error(source, key, e))?;
            crate::values::flags_from(key, &values)
        }
        other => Err(Error::BadDtype {
            key: key.into(),
            expected: "bool or a number".into(),
            found: other.to_string(),
        }),
    }
}

/// h5py's boolean type: an 8-bit signed enum with members FALSE = 0 and TRUE = 1.
fn h5py_bool() -> Result<Datatype> {
    EnumTypeBuilder::with_base(make_i8_type())
        .value("FALSE", 0)
        .value("TRUE", 1)
        .build()
        .map_err(|e| Error::Invalid(format!("HDF5 bool type: {e}")))
}

/// Encodes a dataset as DSRL-format HDF5 bytes (gzip level 4, chunked by rows).
pub fn to_bytes(data: &Dataset) -> Result<Vec<u8>> {
    let c = data.columns();
    let n = data.len() as u64;
    let chunk = CHUNK_ROWS.min(data.len().max(1)) as u64;
    let mut b = FileBuilder::new();
    let matrices = [
        ("observations", &c.observations, c.obs_dim),
        ("next_observations", &c.next_observations, c.obs_dim),
        ("actions", &c.actions, c.act_dim),
    ];
    for (key, v, dim) in matrices {
        let dim = dim as u64;
        b.create_dataset(key)
            .with_f32_data(v)
            .with_shape(&[n, dim])
            .with_chunks(&[chunk, dim])
            .with_deflate(4);
    }
    for (key, v) in [("rewards", &c.rewards), ("costs", &c.costs)] {
        b.create_dataset(key).with_f32_data(v).with_shape(&[n]).with_chunks(&[chunk]).with_deflate(4);
    }
    for (key, v) in [("terminals", &c.terminals), ("timeouts", &c.timeouts)] {
        let bytes: Vec<u8> = v.iter().map(|&f| u8::from(f)).collect();
        b.create_dataset(key)
            .with_enum_u8_data(h5py_bool()?, &bytes)
            .with_shape(&[n])
            .with_chunks(&[chunk])
            .with_deflate(4);
    }
    b.finish().map_err(|e| Error::Invalid(format!("HDF5 encoding failed: {e}")))
}

/// Writes a dataset as a DSRL-format HDF5 file, atomically.
pub fn write(data: &Dataset, path: impl AsRef<Path>) -> Result<()> {
    jobkit::atomic::write_bytes(path.as_ref(), &to_bytes(data)?).map_err(Error::from)
}
