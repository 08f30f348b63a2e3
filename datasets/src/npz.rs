//! NPZ archives (the ExORL convention): one `.npy` array per key, the same seven keys and shapes
//! as the DSRL HDF5 files. Float64 and integer arrays are converted to f32 on load; flags may be
//! bool, integer or float (non-zero is true).

use std::io::{Cursor, Read, Seek};
use std::path::Path;

use npyz::npz::NpzArchive;
use npyz::{NpyFile, WriterBuilder};

use crate::dataset::{Columns, Dataset};
use crate::error::{Error, Result};
use crate::hdf5::KEYS;

/// Reads an NPZ archive holding the seven DSRL keys.
pub fn read(path: impl AsRef<Path>) -> Result<Dataset> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    from_bytes(bytes, &path.display().to_string())
}

/// Reads an NPZ archive held in memory; `source` names it in errors.
pub fn from_bytes(bytes: Vec<u8>, source: &str) -> Result<Dataset> {
    let corrupt = |message: String| Error::Corrupt { path: source.to_string(), format: "NPZ", message };
    if bytes.is_empty() {
        return Err(corrupt("the file is 0 bytes long".into()));
    }
    let mut archive = NpzArchive::new(Cursor::new(bytes)).map_err(|e| corrupt(e.to_string()))?;
    let names: Vec<String> = archive.array_names().map(str::to_string).collect();
    for key in KEYS {
        if !names.iter().any(|n| n == key) {
            return Err(Error::MissingKey { path: source.to_string(), key: key.to_string() });
        }
    }
    let mut floats = |key: &str, rank2: bool| -> Result<(Vec<f32>, usize)> {
        let npy = open(&mut archive, key, source)?;
        let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
        let width = check_shape(key, &shape, rank2)?;
        Ok((to_f32(npy, key, source)?, width))
    };
    let (observations, obs_dim) = floats("observations", true)?;
    let (next_observations, next_dim) = floats("next_observations", true)?;
    if next_dim != obs_dim {
        return Err(Error::BadShape {
            key: "next_observations".into(),
            expected: format!("(N, {obs_dim}) like observations"),
            found: vec![next_observations.len() / next_dim.max(1), next_dim],
        });
    }
    let (actions, act_dim) = floats("actions", true)?;
    let (rewards, _) = floats("rewards", false)?;
    let (costs, _) = floats("costs", false)?;
    let (terminals, _) = floats("terminals", false)?;
    let (timeouts, _) = floats("timeouts", false)?;
    let cols = Columns {
        obs_dim,
        act_dim,
        observations,
        next_observations,
        actions,
        rewards,
        costs,
        terminals: crate::values::flags_from(
            "terminals",
            &terminals.iter().map(|&x| f64::from(x)).collect::<Vec<_>>(),
        )?,
        timeouts: crate::values::flags_from(
            "timeouts",
            &timeouts.iter().map(|&x| f64::from(x)).collect::<Vec<_>>(),
        )?,
    };
    Dataset::from_columns(cols, source)
}

fn open<'a, R: Read + Seek>(
    archive: &'a mut NpzArchive<R>,
    key: &str,
    source: &str,
) -> Result<NpyFile<impl Read + 'a>> {
    let corrupt = |message: String| Error::Corrupt { path: source.to_string(), format: "NPZ", message };
    archive
        .by_name(key)
        .map_err(|e| corrupt(format!("{key}: {e}")))?
        .ok_or_else(|| Error::MissingKey { path: source.to_string(), key: key.to_string() })
}

/// Checks `(N, d)` (returns d) or `(N,)` / `(N, 1)` (returns 1).
fn check_shape(key: &str, shape: &[usize], rank2: bool) -> Result<usize> {
    match (rank2, shape) {
        (true, [_, d]) => Ok(*d),
        (false, [_]) | (false, [_, 1]) => Ok(1),
        (true, _) => {
            Err(Error::BadShape { key: key.into(), expected: "(N, dim)".into(), found: shape.to_vec() })
        }
        (false, _) => {
            Err(Error::BadShape { key: key.into(), expected: "(N,) or (N, 1)".into(), found: shape.to_vec() })
        }
    }
}

/// Reads any numeric or bool array as f32.
fn to_f32<R: Read>(npy: NpyFile<R>, key: &str, source: &str) -> Result<Vec<f32>> {
    let corrupt = |e: std::io::Error| Error::Corrupt {
        path: source.to_string(),
        format: "NPZ",
        message: format!("{key}: {e}"),
    };
    let dtype = npy.dtype();
    macro_rules! try_as {
        ($npy:expr, $($t:ty),*) => {{
            let npy = $npy;
            $(
                let npy = match npy.try_data::<$t>() {
                    Ok(reader) => {
                        return reader
                            .map(|v| v.map(|x| x as f32))
                            .collect::<std::io::Result<Vec<f32>>>()
                            .map_err(corrupt);
                    }
                    Err(npy) => npy,
                };
            )*
            npy
        }};
    }
    let npy = try_as!(npy, f32, f64, i64, i32, i16, i8, u64, u32, u16, u8);
    match npy.try_data::<bool>() {
        Ok(reader) => reader
            .map(|v| v.map(|b| f32::from(u8::from(b))))
            .collect::<std::io::Result<Vec<f32>>>()
            .map_err(corrupt),
        Err(_) => Err(Error::BadDtype {
            key: key.into(),
            expected: "a float, integer or bool array".into(),
            found: dtype.descr(),
        }),
    }
}

/// Encodes a dataset as an NPZ archive (deflate-compressed entries, like `numpy.savez_compressed`).
pub fn to_bytes(data: &Dataset) -> Result<Vec<u8>> {
    let c = data.columns();
    let n = data.len() as u64;
    let mut w = npyz::npz::NpzWriter::new(Cursor::new(Vec::new()));
    let enc = |e: std::io::Error| Error::Invalid(format!("NPZ encoding failed: {e}"));
    let matrices = [
        ("observations", &c.observations, c.obs_dim),
        ("next_observations", &c.next_observations, c.obs_dim),
        ("actions", &c.actions, c.act_dim),
    ];
    for (key, v, dim) in matrices {
        write_array(&mut w, key, &[n, dim as u64], v.iter().copied()).map_err(enc)?;
    }
    for (key, v) in [("rewards", &c.rewards), ("costs", &c.costs)] {
        write_array(&mut w, key, &[n], v.iter().copied()).map_err(enc)?;
    }
    for (key, v) in [("terminals", &c.terminals), ("timeouts", &c.timeouts)] {
        write_array(&mut w, key, &[n], v.iter().copied()).map_err(enc)?;
    }
    let cursor = w.zip_writer().finish().map_err(|e| enc(std::io::Error::other(e)))?;
    Ok(cursor.into_inner())
}

/// Writes one deflate-compressed array entry of the given shape.
fn write_array<T, W>(
    w: &mut npyz::npz::NpzWriter<W>,
    key: &str,
    shape: &[u64],
    values: impl IntoIterator<Item = T>,
) -> std::io::Result<()>
where
    T: npyz::Serialize + npyz::AutoSerialize,
    W: std::io::Write + Seek,
{
    let options = zip::write::FileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    let mut a = w.array::<T>(key, options)?.default_dtype().shape(shape).begin_nd()?;
    a.extend(values)?;
    a.finish()
}

/// Writes a dataset as an NPZ archive, atomically.
pub fn write(data: &Dataset, path: impl AsRef<Path>) -> Result<()> {
    jobkit::atomic::write_bytes(path.as_ref(), &to_bytes(data)?).map_err(Error::from)
}
