//! Checkpoints in safetensors with PyTorch-compatible tensor names, optimizer state included.
//!
//! A checkpoint is a set of named f32 tensors plus string metadata. Modules are stored under a
//! prefix (`"forward.0.weight"`); with an empty prefix the names are exactly a PyTorch
//! `state_dict`'s, so `safetensors.torch.load_file` gives a dict `load_state_dict` accepts.
//! Adam state is stored as `"{name}.exp_avg.{param}"` and `"{name}.exp_avg_sq.{param}"` with the
//! step count in the metadata (`"{name}.step"`), as PyTorch names them.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::{Error, Result};
use crate::optim::Adam;
use crate::param::Module;

/// An in-memory checkpoint: tensors by name and metadata.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Checkpoint {
    tensors: Vec<(String, Vec<usize>, Vec<f32>)>,
    metadata: HashMap<String, String>,
}

fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}

impl Checkpoint {
    /// An empty checkpoint.
    pub fn new() -> Self {
        Self::default()
    }

    /// Stores every parameter of `module` under `prefix` (`""` for bare PyTorch names).
    pub fn add_module(&mut self, prefix: &str, module: &dyn ModuleRef) {
        for p in module.param_refs() {
            self.tensors.push((join(prefix, &p.name), p.shape.clone(), p.value.clone()));
        }
    }

    /// Stores an Adam optimizer's moments for `module`'s parameters, under `name`.
    pub fn add_adam(&mut self, name: &str, adam: &Adam, module: &dyn ModuleRef) {
        let params = module.param_refs();
        let (m, v) = adam.moments();
        for (i, p) in params.iter().enumerate() {
            let zeros = || vec![0.0; p.len()];
            let mi = m.get(i).cloned().unwrap_or_else(zeros);
            let vi = v.get(i).cloned().unwrap_or_else(zeros);
            self.tensors.push((format!("{name}.exp_avg.{}", p.name), p.shape.clone(), mi));
            self.tensors.push((format!("{name}.exp_avg_sq.{}", p.name), p.shape.clone(), vi));
        }
        self.metadata.insert(format!("{name}.step"), adam.steps().to_string());
        self.metadata.insert(format!("{name}.lr"), adam.lr.to_string());
    }

    /// Sets a metadata entry (dimensions, hyper-parameters, versions...).
    pub fn set_meta(&mut self, key: &str, value: impl ToString) {
        self.metadata.insert(key.to_string(), value.to_string());
    }

    /// A metadata entry.
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata.get(key).map(String::as_str)
    }

    /// Every metadata entry.
    pub fn metadata(&self) -> &HashMap<String, String> {
        &self.metadata
    }

    /// Stores a tensor of the given shape (its length must be the shape's product).
    pub fn add_tensor(&mut self, name: &str, shape: &[usize], values: Vec<f32>) -> Result<()> {
        let len: usize = shape.iter().product();
        if len != values.len() {
            return Err(Error::Checkpoint(format!(
                "{name}: shape {shape:?} holds {len} values, {} given",
                values.len()
            )));
        }
        self.tensors.push((name.to_string(), shape.to_vec(), values));
        Ok(())
    }

    /// Names of the stored tensors.
    pub fn names(&self) -> Vec<&str> {
        self.tensors.iter().map(|(n, _, _)| n.as_str()).collect()
    }

    /// A stored tensor's shape and values.
    pub fn tensor(&self, name: &str) -> Option<(&[usize], &[f32])> {
        self.tensors.iter().find(|(n, _, _)| n == name).map(|(_, s, v)| (s.as_slice(), v.as_slice()))
    }

    /// Copies the tensors stored under `prefix` into `module`; every parameter must be present
    /// with its shape.
    pub fn restore_module(&self, prefix: &str, module: &mut dyn Module) -> Result<()> {
        for p in module.params_mut() {
            let name = join(prefix, &p.name);
            let (shape, values) = self.tensor(&name).ok_or_else(|| Error::UnknownParam(name.clone()))?;
            if shape != p.shape.as_slice() {
                return Err(Error::Checkpoint(format!(
                    "{name} has shape {shape:?}, the model expects {:?}",
                    p.shape
                )));
            }
            p.value.copy_from_slice(values);
        }
        Ok(())
    }

    /// Restores Adam moments and step count stored under `name` for `module`'s parameters.
    pub fn restore_adam(&self, name: &str, adam: &mut Adam, module: &dyn ModuleRef) -> Result<()> {
        let params = module.param_refs();
        let mut m = Vec::with_capacity(params.len());
        let mut v = Vec::with_capacity(params.len());
        for p in &params {
            for (key, out) in [("exp_avg", &mut m), ("exp_avg_sq", &mut v)] {
                let t = format!("{name}.{key}.{}", p.name);
                let (shape, values) = self.tensor(&t).ok_or_else(|| Error::UnknownParam(t.clone()))?;
                if shape != p.shape.as_slice() {
                    return Err(Error::Checkpoint(format!(
                        "{t} has shape {shape:?}, expected {:?}",
                        p.shape
                    )));
                }
                out.push(values.to_vec());
            }
        }
        let step_key = format!("{name}.step");
        let step = self
            .meta(&step_key)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| Error::Checkpoint(format!("metadata {step_key} missing or not a number")))?;
        adam.set_state(step, m, v);
        Ok(())
    }

    /// Serialises to safetensors bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = self
            .tensors
            .iter()
            .map(|(n, s, v)| (n.clone(), s.clone(), v.iter().flat_map(|x| x.to_le_bytes()).collect()))
            .collect();
        let views = bytes
            .iter()
            .map(|(n, s, b)| {
                TensorView::new(Dtype::F32, s.clone(), b)
                    .map(|t| (n.clone(), t))
                    .map_err(|e| Error::Checkpoint(e.to_string()))
            })
            .collect::<Result<Vec<_>>>()?;
        let meta = if self.metadata.is_empty() { None } else { Some(self.metadata.clone()) };
        safetensors::serialize(views, meta).map_err(|e| Error::Checkpoint(e.to_string()))
    }

    /// Parses safetensors bytes (f32 tensors; f64 tensors, as PyTorch float64 models write them,
    /// are converted).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let st =
            SafeTensors::deserialize(bytes).map_err(|e| Error::Checkpoint(describe_unreadable(bytes, &e)))?;
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| Error::Checkpoint(e.to_string()))?;
        let mut tensors = Vec::new();
        for (name, view) in st.tensors() {
            let values: Vec<f32> = match view.dtype() {
                Dtype::F32 => view
                    .data()
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
                Dtype::F64 => view
                    .data()
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")) as f32)
                    .collect(),
                other => {
                    return Err(Error::Checkpoint(format!(
                        "tensor {name} has dtype {other:?}, expected F32 or F64"
                    )))
                }
            };
            tensors.push((name, view.shape().to_vec(), values));
        }
        tensors.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(Self { tensors, metadata: header.metadata().clone().unwrap_or_default() })
    }

    /// Writes the checkpoint atomically (a temporary file in the same folder, synced, then a
    /// rename: [`jobkit::atomic`]).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        tracing::debug!(path = %path.as_ref().display(), tensors = self.tensors.len(), "writing a checkpoint");
        jobkit::atomic::write_bytes(path.as_ref(), &self.to_bytes()?).map_err(|e| Error::Io(e.to_string()))
    }

    /// Reads a safetensors file (an HDF5, NPZ or truncated file is refused saying so).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| Error::Io(format!("{}: {e}", path.display())))?;
        Self::from_bytes(&bytes).map_err(|e| match e {
            Error::Checkpoint(m) => Error::Checkpoint(format!("{}: {m}", path.display())),
            other => other,
        })
    }
}

/// What a file that safetensors cannot read is, for the error message.
fn describe_unreadable(bytes: &[u8], e: &safetensors::SafeTensorError) -> String {
    const HDF5: &[u8] = b"\x89HDF\r\n\x1a\n";
    if bytes.starts_with(HDF5) {
        "an HDF5 file (a dataset?), not a safetensors file".into()
    } else if bytes.starts_with(b"PK") {
        "a zip archive (an NPZ dataset?), not a safetensors file".into()
    } else if bytes.len() < 8 {
        format!("{} bytes: too short for a safetensors file", bytes.len())
    } else {
        let header = u64::from_le_bytes(bytes[..8].try_into().unwrap_or([0; 8]));
        if header > bytes.len() as u64 {
            format!(
                "not a safetensors file, or cut short: its header claims {header} bytes of {} ({e})",
                bytes.len()
            )
        } else {
            format!("not a whole safetensors file (truncated or corrupt: {e})")
        }
    }
}

/// Read-only access to a module's parameters (object-safe, for checkpoint writing).
pub trait ModuleRef {
    /// The parameters in order.
    fn param_refs(&self) -> Vec<&crate::Param>;
}

impl<T: Module> ModuleRef for T {
    fn param_refs(&self) -> Vec<&crate::Param> {
        self.params()
    }
}
