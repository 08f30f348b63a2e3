//! Integration tests of the `envs` crate (one binary, as the workspace convention asks).

mod behaviour;
mod fidelity;
mod tasks;
