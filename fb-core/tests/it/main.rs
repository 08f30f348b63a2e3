//! Integration tests of fb-core.

mod files;
mod golden;
mod learning;
