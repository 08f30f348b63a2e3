//! # datasets: offline transitions for fbsafe
//!
//! **Not built yet** (issue "The `datasets` crate"). This crate will hold struct-of-arrays f32
//! transition storage in the DSRL convention, reward-free collection from any `envs::Env`,
//! DSRL HDF5 and NPZ files, relabelling with `envs::TaskFn`, and seeded mini-batch sampling.
