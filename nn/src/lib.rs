//! # nn: the training core of fbsafe
//!
//! A small, exact, allocation-free training core for the networks of FB and the cost models:
//! MLPs of 2-4 layers, 256-1024 wide, batches of 256-1024, on CPU.
//!
//! - [`Param`]: a named f32 tensor in PyTorch layout (a Linear weight is `[out, in]`, names as
//!   in a `state_dict`) with its gradient; [`Module`]: anything made of them.
//! - Layers ([`Linear`], [`LayerNorm`] with eps 1e-5 and affine, tanh, ReLU) with a forward
//!   pass into buffers reused across steps and an explicit backward pass giving parameter
//!   gradients and the input gradient. [`Mlp`] chains them (`Mlp::fb_style` is the FB shape:
//!   Linear, LayerNorm, Tanh, then Linear + ReLU blocks, a linear output);
//!   [`ops::concat_rows`] builds concatenated inputs such as `[s, a]`.
//! - [`transformer`]: what a small decision transformer needs: [`Embedding`], seeded
//!   [`Dropout`], [`CausalSelfAttention`] (fused QKV, causal softmax, output projection) and the
//!   pre-LayerNorm [`TransformerBlock`] with its GELU MLP, named as PyTorch names them;
//!   [`special`]: the vectorised `exp`, `erf` and exact GELU they use.
//! - [`Ensemble`]: K identical MLPs in one call, on one shared input or one input per member.
//! - [`FrozenMlp`]: a trained linear / ReLU / tanh [`Mlp`] copied for inference on a few rows
//!   (transposed, padded weights; no packing), as a model-predictive filter calls it.
//! - [`loss`]: MSE and mean log-sum-exp with their gradients; [`matmul`]: the three row-major
//!   products (`A B`, `A B^T`, `A^T B`) every layer and the FB loss use.
//! - [`optim`]: Adam and AdamW in place with PyTorch's defaults written out (AdamW can exempt
//!   named parameters from decay), learning-rate setting and a linear warm-up, gradient clipping by global norm and by value, Polyak averaging
//!   ([`Mlp::polyak_from`]).
//! - [`Checkpoint`]: safetensors files with PyTorch-compatible names, optimizer state included,
//!   written atomically.
//! - [`init`]: PyTorch's default uniform initialisation (the layers' default) and orthogonal
//!   ([`Mlp::init_orthogonal`]).
//!
//! ## Correctness
//! `tests/it/golden.rs` reproduces PyTorch's float64 values for one MLP step (output, loss,
//! every gradient, the input gradient, the weights after one Adam step) to 1e-5 relative
//! (the FB losses are golden-tested where they live, in `fb-core`); finite differences check
//! every layer, the ensemble and the transformer block over random shapes (the block also against
//! PyTorch's, `tests/it/transformer.rs`); `tests/alloc.rs` counts allocations (none in a training step after warm-up).
//!
//! ## Threads and kernels
//! Matrix products run on faer, one thread by default. With two ([`set_threads`]) every product
//! over 2^18 multiply-adds, every elementwise pass over 16k elements, LayerNorm, the bias and
//! LayerNorm gradients, Adam and Polyak are split in two halves: one on the calling thread, one
//! on [`pool`]'s helper thread, which spins between jobs (a hand-off costs about 1 µs instead
//! of the 50-100 µs of waking a sleeping pool thread). Products split by rows or columns of the
//! result, elementwise passes by rows, reductions by columns, so no sum changes its order: two
//! threads give the same bits as one (`tests/it/threads.rs`). A `join` from a second thread
//! while the helper is busy runs both halves itself, so parallel callers never oversubscribe
//! the cores; [`matmul::with_threads`] keeps a phase that runs its own workers on one.
//! faer dispatches to AVX-512 kernels at run time where the CPU has them. Elementwise work is
//! written to vectorise: a rational `tanh` ([`activation::tanh`], within 5e-7 of the exact
//! value), a bit-mask ReLU gradient and 16-accumulator reductions.
//!
//! ## Performance
//! `fbsafe bench mlp --python .venv/bin/python` times one training step beside a PyTorch
//! peer in the same run; the figures and where the time goes are in the book's "Performance"
//! chapter.
//!
//! ## A GPU backend later
//! The algorithms touch the kernels only through `matmul` (three row-major products and a
//! transpose), the elementwise loops of `layers`/`activation`, and `optim`. The plan: a
//! `Backend` trait owning device buffers (`alloc`, `upload`, `download`), the three products
//! (cuBLAS `sgemm` with the same row-major conventions), and fused elementwise kernels
//! (LayerNorm, tanh, ReLU forward/backward, Adam), with [`Param`] holding a backend buffer
//! instead of a `Vec<f32>`. `fb-core` and `safety-layer` program against [`Mlp`],
//! [`Ensemble`], [`optim::Adam`] and [`matmul`], so they would not change. It is not
//! built: no GPU is available to these builds, and neither candle's nor burn's CUDA builds
//! compile here.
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
mod frozen;
pub mod init;
mod layers;
pub mod loss;
pub mod matmul;

mod mlp;
pub mod ops;
pub mod optim;
mod param;
pub mod pool;
pub mod special;
pub mod transformer;

pub use checkpoint::{Checkpoint, ModuleRef};
pub use ensemble::Ensemble;
pub use error::{Error, Result};
pub use frozen::FrozenMlp;
pub use layers::{Layer, LayerNorm, Linear};
pub use matmul::{set_threads, threads};
pub use mlp::{Mlp, MlpBuilder};
pub use param::{Module, Param};
pub use transformer::{BlockConfig, CausalSelfAttention, Dropout, Embedding, TransformerBlock};
