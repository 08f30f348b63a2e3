//! # nn: the training core of fbsafe
//!
//! **Partly built** (issue "`nn`: the small, fast, exact training core"). What exists:
//! named f32 parameters in PyTorch layout ([`Param`]), `Linear`, `LayerNorm` (eps 1e-5,
//! affine), `Tanh` and `ReLU` with explicit forward passes into reusable buffers and backward
//! passes from them ([`Mlp`]), MSE and mean log-sum-exp losses with their gradients
//! ([`loss`]), Adam/AdamW in place with PyTorch's defaults, Polyak averaging and gradient-norm
//! clipping ([`optim`]). The products run on faer (`matmul`), the seam a GPU backend would
//! replace. Reproduces the PyTorch golden values of `tests/fixtures/mlp_golden.json`.
//!
//! Not built yet: batched ensembles, safetensors checkpoints and optimizer-state saving,
//! orthogonal initialisation, the FB matrix helpers, threading options, the criterion bench
//! against PyTorch.
//!
//! ```
//! use nn::{loss, optim::Adam, Mlp, Module};
//! let mut net = Mlp::fb_style(4, 16, 2, 2, 0);
//! let mut adam = Adam::new(1e-2);
//! let (x, target) = (vec![0.5f32; 8 * 4], vec![1.0f32; 8 * 2]);
//! let mut first = None;
//! for _ in 0..50 {
//!     net.zero_grad();
//!     let y = net.forward(&x, 8)?.to_vec();
//!     let mut dy = vec![0.0; y.len()];
//!     let l = loss::mse(&y, &target, 1.0, &mut dy);
//!     first.get_or_insert(l);
//!     net.backward(&dy)?;
//!     adam.step(&mut net.params_mut());
//! }
//! let y = net.forward(&x, 8)?.to_vec();
//! assert!(loss::mse(&y, &target, 1.0, &mut vec![0.0; 16]) < 0.1 * first.unwrap());
//! # Ok::<(), nn::Error>(())
//! ```

pub mod activation;
mod checkpoint;
mod ensemble;
mod error;
pub mod init;
mod layers;
pub mod loss;
pub mod matmul;
pub mod matrix;
mod mlp;
pub mod ops;
pub mod optim;
mod param;

pub use checkpoint::{Checkpoint, ModuleRef};
pub use ensemble::Ensemble;
pub use error::{Error, Result};
pub use layers::{Layer, LayerNorm, Linear};
pub use matmul::{set_threads, threads};
pub use mlp::{Mlp, MlpBuilder};
pub use param::{Module, Param};
