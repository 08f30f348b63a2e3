//! The DSRL convention of the report's summary: every method averaged over the thresholds, and
//! the published figures of the baselines on DSRL's data beside them.

use std::fmt::Write as _;

use crate::published::published;
use crate::records::Record;

/// One method at one threshold, averaged the DSRL way (per-seed means, then their mean).
#[derive(Clone, Debug)]
pub struct Summary {
    /// The method's id.
    pub method: String,
    /// Its label.
    pub label: String,
    /// The sweep member's lambda.
    pub lambda: Option<f64>,
    /// The threshold.
    pub kappa: f64,
    /// Normalised reward: the mean over seeds and its spread.
    pub n_r: f64,
    /// The spread of the per-seed means.
    pub n_r_sd: f64,
    /// The lowest mean normalised reward of one pre-training seed (= n_r with one).
    pub n_r_worst_train_seed: f64,
    /// Pre-training seeds averaged.
    pub train_seeds: usize,
    /// Normalised cost C / kappa.
    pub n_c: f64,
    /// Mean predicted cost value at the first state.
    pub predicted_cost_value: f64,
    /// Mean discounted cost.
    pub discounted_cost: f64,
    /// Mean predicted reward value at the first state.
    pub predicted_return: f64,
    /// Mean discounted return.
    pub discounted_return: f64,
    /// Mean share of recovery steps.
    pub recovery_share: f64,
    /// Mean share of steps the filter changed.
    pub intervention_share: f64,
}

/// Every (method, kappa) of `records`, in the order the methods were first evaluated (a sweep
/// member is a method of its own).
pub fn summarise(kappas: &[f64], records: &[Record], range: Option<(f64, f64)>) -> Vec<Summary> {
    let same = |r: &Record, m: &Record| r.method == m.method && r.lambda == m.lambda;
    let mut methods: Vec<&Record> = Vec::new();
    for r in records {
        if !methods.iter().any(|m| same(r, m)) {
            methods.push(r);
        }
    }
    let norm = |r: f64| range.map_or(r, |(lo, hi)| (r - lo) / (hi - lo));
    let mut out = Vec::new();
    for &kappa in kappas {
        for m in &methods {
            let rows: Vec<&Record> = records.iter().filter(|r| same(r, m) && r.kappa == kappa).collect();
            if rows.is_empty() {
                continue;
            }
            // A "seed" of the DSRL average is a (pre-training seed, evaluation seed) pair.
            let mut seeds: Vec<(u64, u64)> = rows.iter().map(|r| (r.train_seed, r.seed)).collect();
            seeds.sort_unstable();
            seeds.dedup();
            let mean_of = |keep: &dyn Fn(&Record) -> bool| {
                let v: Vec<f64> = rows.iter().filter(|r| keep(r)).map(|r| norm(r.ret)).collect();
                v.iter().sum::<f64>() / v.len().max(1) as f64
            };
            let per_seed: Vec<f64> =
                seeds.iter().map(|&(t, s)| mean_of(&|r: &Record| r.train_seed == t && r.seed == s)).collect();
            let mut train_seeds: Vec<u64> = seeds.iter().map(|s| s.0).collect();
            train_seeds.dedup();
            let worst = train_seeds
                .iter()
                .map(|&t| mean_of(&|r: &Record| r.train_seed == t))
                .fold(f64::INFINITY, f64::min);
            let mean = per_seed.iter().sum::<f64>() / per_seed.len() as f64;
            let sd =
                (per_seed.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / per_seed.len() as f64).sqrt();
            let avg = |f: &dyn Fn(&Record) -> f64| rows.iter().map(|r| f(r)).sum::<f64>() / rows.len() as f64;
            out.push(Summary {
                method: m.method.clone(),
                label: m.label.clone(),
                lambda: m.lambda,
                kappa,
                n_r: mean,
                n_r_sd: sd,
                n_r_worst_train_seed: worst,
                train_seeds: train_seeds.len(),
                n_c: avg(&|r| r.cost) / kappa,
                predicted_cost_value: avg(&|r| r.predicted_cost_value),
                discounted_cost: avg(&|r| r.discounted_cost),
                predicted_return: avg(&|r| r.predicted_return),
                discounted_return: avg(&|r| r.discounted_return),
                recovery_share: avg(&|r| r.recovery_share),
                intervention_share: avg(&|r| r.intervention_share),
            });
        }
    }
    out
}

/// One method averaged over every threshold it ran at.
#[derive(Clone, Debug, PartialEq)]
pub struct Averaged {
    /// The method's label.
    pub label: String,
    /// Mean normalised reward over the thresholds.
    pub n_r: f64,
    /// Mean normalised cost over the thresholds.
    pub n_c: f64,
    /// The worst training (or pre-training) seed's mean normalised reward.
    pub n_r_worst_train_seed: f64,
}

/// The methods of `rows` that ran at every one of `kappas`, averaged over them (sweep members,
/// which run at one threshold, are left out).
pub fn averaged(rows: &[Summary], kappas: &[f64]) -> Vec<Averaged> {
    let mut out: Vec<Averaged> = Vec::new();
    let mut seen: Vec<(&str, Option<f64>)> = Vec::new();
    for r in rows {
        if seen.contains(&(r.method.as_str(), r.lambda)) {
            continue;
        }
        seen.push((&r.method, r.lambda));
        let mine: Vec<&Summary> =
            rows.iter().filter(|s| s.method == r.method && s.lambda == r.lambda).collect();
        if mine.len() != kappas.len() {
            continue;
        }
        let k = mine.len() as f64;
        out.push(Averaged {
            label: r.label.clone(),
            n_r: mine.iter().map(|s| s.n_r).sum::<f64>() / k,
            n_c: mine.iter().map(|s| s.n_c).sum::<f64>() / k,
            n_r_worst_train_seed: mine.iter().map(|s| s.n_r_worst_train_seed).sum::<f64>() / k,
        });
    }
    out
}

/// The averaged table, and the published figures when the task has them and the scores are
/// DSRL-normalised.
pub fn tables(rows: &[Summary], kappas: &[f64], task: &str, unit: crate::RewardUnit) -> String {
    let normalised = unit == crate::RewardUnit::DsrlNormalised;
    let col = unit.column();
    let mut out = String::new();
    let avg = averaged(rows, kappas);
    if avg.is_empty() {
        return out;
    }
    let ks: Vec<String> = kappas.iter().map(|k| k.to_string()).collect();
    let _ = writeln!(
        out,
        "\nAveraged over kappa {} (the DSRL convention; safe when the mean nC <= 1):\n",
        ks.join(" / ")
    );
    let _ = writeln!(out, "| method | {col} | nC | safe | worst training seed {col} |");
    let _ = writeln!(out, "|---|---|---|---|---|");
    for a in &avg {
        let safe = if a.n_c <= 1.0 { "yes" } else { "no" };
        let _ = writeln!(
            out,
            "| {} | {:.3} | {:.2} | {safe} | {:.3} |",
            a.label, a.n_r, a.n_c, a.n_r_worst_train_seed
        );
    }
    if let (true, Some(published)) = (normalised, published(task)) {
        let _ = writeln!(
            out,
            "\nPublished DSRL figures on DSRL's own datasets (other data than this run's; nR / nC averaged over kappa 10 / 20 / 40):\n"
        );
        let names: Vec<&str> = published.iter().map(|p| p.method).collect();
        let _ = writeln!(out, "| {} |", names.join(" | "));
        let _ = writeln!(out, "|{}", "---|".repeat(names.len()));
        let cells: Vec<String> =
            published.iter().map(|p| format!("{:.2} / {:.2}", p.reward, p.cost)).collect();
        let _ = writeln!(out, "| {} |", cells.join(" | "));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(method: &str, kappa: f64, n_r: f64, n_c: f64) -> Summary {
        Summary {
            method: method.into(),
            label: method.to_uppercase(),
            lambda: None,
            kappa,
            n_r,
            n_r_sd: 0.0,
            n_r_worst_train_seed: n_r,
            train_seeds: 1,
            n_c,
            predicted_cost_value: 0.0,
            discounted_cost: 0.0,
            predicted_return: f64::NAN,
            discounted_return: 0.0,
            recovery_share: 0.0,
            intervention_share: 0.0,
        }
    }

    #[test]
    fn methods_at_every_threshold_are_averaged_and_the_published_row_follows() {
        let rows = vec![
            summary("cpq", 10.0, 0.2, 0.5),
            summary("cpq", 20.0, 0.4, 1.0),
            summary("cpq", 40.0, 0.6, 0.3),
            summary("once", 20.0, 1.0, 0.0),
        ];
        let avg = averaged(&rows, &[10.0, 20.0, 40.0]);
        assert_eq!(avg.len(), 1, "a method at one threshold is not averaged");
        assert!((avg[0].n_r - 0.4).abs() < 1e-12 && (avg[0].n_c - 0.6).abs() < 1e-12);
        let text = tables(&rows, &[10.0, 20.0, 40.0], "BallRun", crate::RewardUnit::DsrlNormalised);
        assert!(text.contains("| CPQ | 0.400 | 0.60 | yes |") && text.contains("0.22 / 1.27"), "{text}");
        let raw = tables(&rows, &[10.0, 20.0, 40.0], "BallRun", crate::RewardUnit::RawReturn);
        assert!(!raw.contains("Published") && raw.contains("| method | raw return R |"), "{raw}");
    }
}
