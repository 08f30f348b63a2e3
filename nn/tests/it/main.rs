//! Integration tests of `nn`: PyTorch golden values, finite differences, ensembles, the FB
//! matrix helpers and checkpoints.

mod checkpoint;
mod ensemble;
mod finite_diff;
mod golden;
mod jvp;
mod threads;
mod transformer;
