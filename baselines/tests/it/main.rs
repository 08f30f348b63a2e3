//! Integration tests of `baselines`: one update of each algorithm against OSRL's own code
//! (golden values of `scripts/peers/baselines_golden.py`), data preparation, training sanity,
//! checkpoints and bad input.

mod cdt;
mod data;
mod golden;
