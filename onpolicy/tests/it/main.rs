//! Integration tests of onpolicy.
mod golden;
mod learning;
mod rollout;
