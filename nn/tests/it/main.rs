//! Integration tests of `nn`: PyTorch golden values and finite differences.

mod finite_diff;
mod golden;
