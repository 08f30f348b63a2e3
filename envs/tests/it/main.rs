//! Integration tests of the `envs` crate (one binary, as the workspace convention asks).

mod behaviour;
mod drone;
mod episode;
mod fidelity;
mod held_out;
mod planner;
mod recorded;
mod split;
mod tasks;
