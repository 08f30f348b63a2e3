//! The baselines' training budget on the command line (`--baseline-updates`, `--cdt-updates`,
//! ...), converted into the protocol's [`BaselineBudget`].

use protocol::trained::BaselineBudget;

/// How the baselines train.
#[derive(clap::Args, Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct BaselineOptions {
    /// Updates of each baseline (OSRL trains 100,000; at its sizes one CPQ update takes about
    /// 0.1 s here, so the default is a tenth of that; the book says what the count changes).
    #[arg(long, default_value_t = BaselineBudget::default().baseline_updates)]
    pub baseline_updates: u64,
    /// Rows per batch (OSRL: 512).
    #[arg(long, default_value_t = BaselineBudget::default().baseline_batch)]
    pub baseline_batch: usize,
    /// Updates of CDT (OSRL trains 100,000 at batch 2048; one such update takes about 4 s on
    /// two cores here, so the default is 1 % of that).
    #[arg(long, default_value_t = BaselineBudget::default().cdt_updates)]
    pub cdt_updates: u64,
    /// Windows per CDT batch (OSRL: 2048).
    #[arg(long, default_value_t = BaselineBudget::default().cdt_batch)]
    pub cdt_batch: usize,
}

impl BaselineOptions {
    /// The budget these flags give, refused when out of range (each named by its flag).
    pub fn budget(&self) -> anyhow::Result<BaselineBudget> {
        let budget = BaselineBudget {
            baseline_updates: self.baseline_updates,
            baseline_batch: self.baseline_batch,
            cdt_updates: self.cdt_updates,
            cdt_batch: self.cdt_batch,
        };
        budget.check_named(&super::flag)?;
        Ok(budget)
    }

    /// Refuses counts out of range.
    pub fn check(&self) -> anyhow::Result<()> {
        self.budget().map(drop)
    }
}
