//! # nn: the training core of fbsafe
//!
//! **Not built yet** (issue "`nn`: the small, fast, exact training core"). It will hold
//! Linear, LayerNorm, Tanh and ReLU layers with explicit forward and backward passes on
//! `faer`/`gemm`, batched ensembles, in-place Adam/AdamW, Polyak averaging and safetensors
//! checkpoints with PyTorch-compatible names.
