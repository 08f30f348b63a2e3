//! Integration tests of the `envs` crate (one binary, as the workspace convention asks).

mod behaviour;
mod episode;
mod fidelity;
mod tasks;
