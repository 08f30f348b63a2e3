//! Integration tests of onpolicy.
mod golden;
