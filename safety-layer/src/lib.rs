//! # safety-layer: safety filters for actions
//!
//! **Not built yet** (issue "`safety-layer`"). It will hold the `CostModel` and
//! `SafetyFilter` traits, linear and ensemble cost models, and the deterministic and
//! probabilistic safety layers.
