//! # fb-core: Forward-Backward representations
//!
//! **Not built yet** (issue "`fb-core`"). It will hold the `Representation` trait, FB and
//! VC-FB pre-training on `nn`, zero-shot task inference and the FB-safe policy.
