//! Integration tests of fb-core.

mod golden;
mod learning;
