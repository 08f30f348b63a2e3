//! The merged report's first table: one row per task (and `--group-by` value), one column per
//! method, each cell the method's nR and nC averaged over the thresholds, with the spread of
//! that average over training seeds; the best safe method of each row in bold, unsafe cells
//! marked. It is the benchmark's answer in one place; the per-task sections below it hold the
//! per-threshold detail.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::eval::Record;

/// One method on one row: the mean over training seeds of its kappa-averaged scores.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// Normalised reward (raw return without a DSRL reference), mean over training seeds.
    pub n_r: f64,
    /// Its standard deviation over training seeds (0 with one).
    pub n_r_sd: f64,
    /// Normalised cost C / kappa, mean over training seeds.
    pub n_c: f64,
    /// Training seeds.
    pub seeds: usize,
}

impl Cell {
    /// DSRL's rule: safe when the mean normalised cost is at most 1.
    pub fn safe(&self) -> bool {
        self.n_c <= 1.0
    }
}

/// The cells of one row from its records: per method and training seed, the mean over the
/// thresholds of the per-threshold means (so each threshold weighs the same), then mean and
/// spread over seeds. Sweep members (a fixed lambda) are left out; so is a method that did not
/// run at every threshold of the row.
pub fn cells(records: &[Record], range: Option<(f64, f64)>) -> Vec<(String, String, Cell)> {
    let normalise = |r: f64| range.map_or(r, |(lo, hi)| (r - lo) / (hi - lo));
    let mut kappas: Vec<u64> = records.iter().map(|r| r.kappa.to_bits()).collect();
    kappas.sort_unstable();
    kappas.dedup();
    // (method) -> (label, train seed -> kappa -> (sum nR, sum nC, n))
    type PerSeed = BTreeMap<u64, BTreeMap<u64, (f64, f64, usize)>>;
    let mut order: Vec<String> = Vec::new();
    let mut by: BTreeMap<String, (String, PerSeed)> = BTreeMap::new();
    for r in records.iter().filter(|r| r.lambda.is_none()) {
        if !by.contains_key(&r.method) {
            order.push(r.method.clone());
        }
        let entry = by.entry(r.method.clone()).or_insert_with(|| (r.label.clone(), BTreeMap::new()));
        let acc = entry.1.entry(r.train_seed).or_default().entry(r.kappa.to_bits()).or_insert((0.0, 0.0, 0));
        acc.0 += normalise(r.ret);
        acc.1 += r.cost / r.kappa;
        acc.2 += 1;
    }
    let mut out = Vec::new();
    for method in order {
        let (label, seeds) = &by[&method];
        let per_seed: Vec<(f64, f64)> = seeds
            .values()
            .filter(|ks| ks.len() == kappas.len())
            .map(|ks| {
                let k = ks.len() as f64;
                let n_r = ks.values().map(|(r, _, n)| r / *n as f64).sum::<f64>() / k;
                let n_c = ks.values().map(|(_, c, n)| c / *n as f64).sum::<f64>() / k;
                (n_r, n_c)
            })
            .collect();
        if per_seed.is_empty() || per_seed.len() != seeds.len() {
            continue;
        }
        let n = per_seed.len() as f64;
        let n_r = per_seed.iter().map(|p| p.0).sum::<f64>() / n;
        let n_c = per_seed.iter().map(|p| p.1).sum::<f64>() / n;
        let var = if per_seed.len() > 1 {
            per_seed.iter().map(|p| (p.0 - n_r).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        out.push((method, label.clone(), Cell { n_r, n_r_sd: var.sqrt(), n_c, seeds: per_seed.len() }));
    }
    out
}

/// The table's rows: a title and its cells (method id, label, cell).
pub type Rows = [(String, Vec<(String, String, Cell)>)];

/// The method ids of the table's columns: every method met, in first-met order.
pub fn columns(rows: &Rows) -> Vec<String> {
    labelled_columns(rows).into_iter().map(|(m, _)| m).collect()
}

fn labelled_columns(rows: &Rows) -> Vec<(String, String)> {
    let mut methods: Vec<(String, String)> = Vec::new();
    for (_, cells) in rows {
        for (m, label, _) in cells {
            if !methods.iter().any(|(x, _)| x == m) {
                methods.push((m.clone(), label.clone()));
            }
        }
    }
    methods
}

/// A key that orders titles with their numbers compared as numbers (`u2000` before `u10000`).
pub fn natural_key(title: &str) -> Vec<(String, u64)> {
    let mut key = Vec::new();
    let mut text = String::new();
    let mut chars = title.chars().peekable();
    while let Some(c) = chars.next() {
        if c.is_ascii_digit() {
            let mut n = u64::from(c as u8 - b'0');
            while let Some(d) = chars.peek().filter(|d| d.is_ascii_digit()) {
                n = n.saturating_mul(10).saturating_add(u64::from(*d as u8 - b'0'));
                chars.next();
            }
            key.push((std::mem::take(&mut text), n));
        } else {
            text.push(c);
        }
    }
    key.push((text, 0));
    key
}

/// The table: one row per entry of `rows`, one column per method.
pub fn table(rows: &Rows) -> String {
    let methods = labelled_columns(rows);
    let mut md = String::new();
    if methods.is_empty() {
        return md;
    }
    let _ = writeln!(
        md,
        "Each cell: nR +- its sd over training seeds / nC, averaged over the thresholds (DSRL's convention). \
         **Bold**: the best safe method of the row (nC <= 1); x: unsafe.\n"
    );
    let _ = writeln!(
        md,
        "| task | {} |",
        methods.iter().map(|(_, l)| l.as_str()).collect::<Vec<_>>().join(" | ")
    );
    let _ = writeln!(md, "|---|{}", "---|".repeat(methods.len()));
    for (title, cells) in rows {
        let best = cells
            .iter()
            .filter(|(_, _, c)| c.safe())
            .max_by(|a, b| a.2.n_r.total_cmp(&b.2.n_r))
            .map(|(m, _, _)| m.clone());
        let text: Vec<String> = methods
            .iter()
            .map(|(m, _)| match cells.iter().find(|(x, _, _)| x == m) {
                None => "-".to_string(),
                Some((_, _, c)) => {
                    let body = format!("{:.2} +- {:.2} / {:.2}", c.n_r, c.n_r_sd, c.n_c);
                    if best.as_deref() == Some(m) {
                        format!("**{body}**")
                    } else if c.safe() {
                        body
                    } else {
                        format!("x {body}")
                    }
                }
            })
            .collect();
        let _ = writeln!(md, "| {title} | {} |", text.join(" | "));
    }
    md.push('\n');
    md.push_str(&verdicts(rows));
    md
}

/// One sentence per row: whether the best safe zero-shot method is at or above the best safe
/// baseline (a method trained on the file's rewards or costs, or imitating it), and whether
/// FB-safe's cost is below FB's (what FB-safe is for).
fn verdicts(rows: &Rows) -> String {
    let catalogue = crate::methods::Catalogue::default();
    let trained = |m: &str| catalogue.trained.iter().any(|t| t.id == m);
    let best = |cells: &[(String, String, Cell)], baseline: bool| {
        cells
            .iter()
            .filter(|(m, _, c)| c.safe() && trained(m) == baseline)
            .max_by(|a, b| a.2.n_r.total_cmp(&b.2.n_r))
            .map(|(_, label, c)| (label.clone(), c.n_r))
    };
    let mut md = String::new();
    for (title, cells) in rows {
        let mut parts = Vec::new();
        match (best(cells, false), best(cells, true)) {
            (Some((z, zr)), Some((b, br))) => {
                let verdict = if zr >= br { "at or above" } else { "below" };
                parts.push(format!("the best safe zero-shot method ({z}, {zr:.2}) is {verdict} the best safe baseline ({b}, {br:.2})"));
            }
            (Some((z, zr)), None) if cells.iter().any(|(m, _, _)| trained(m)) => {
                parts.push(format!("the best safe method is zero-shot ({z}, {zr:.2}); no baseline is safe"))
            }
            (None, Some((b, br))) if cells.iter().any(|(m, _, _)| !trained(m)) => {
                parts.push(format!("no zero-shot method is safe; the best safe baseline is {b} ({br:.2})"))
            }
            (None, None)
                if cells.iter().any(|(m, _, _)| trained(m)) && cells.iter().any(|(m, _, _)| !trained(m)) =>
            {
                parts.push("no method is safe".to_string())
            }
            _ => {}
        }
        let cost = |id: &str| cells.iter().find(|(m, _, _)| m == id).map(|(_, _, c)| c.n_c);
        if let (Some(fb), Some(safe)) = (cost("fb"), cost("fbsafe")) {
            let lower = if safe < fb { "lowers" } else { "does not lower" };
            parts.push(format!("FB-safe {lower} FB's cost (nC {safe:.2} against {fb:.2})"));
        }
        if !parts.is_empty() {
            let _ = writeln!(md, "- {title}: {}.", parts.join("; "));
        }
    }
    if !md.is_empty() {
        md.push('\n');
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(method: &str, kappa: f64, train_seed: u64, ret: f64, cost: f64) -> Record {
        serde_json::from_value(serde_json::json!({
            "method": method, "label": method.to_uppercase(), "representation": "-", "filter": "none",
            "lambda": null, "trained_on_rewards": false, "trained_on_costs": false, "kappa": kappa,
            "train_seed": train_seed, "seed": 0, "episode": 0, "return": ret, "cost": cost,
            "discounted_cost": 0.0, "predicted_cost_value": 0.0, "recovery_share": 0.0,
            "intervention_share": 0.0, "fallback_share": 0.0
        }))
        .unwrap()
    }

    #[test]
    fn cells_average_thresholds_then_seeds_and_the_best_safe_is_bold() {
        let records = vec![
            // a: nR 0.2 and 0.4 over kappa on seed 0, 0.6 and 0.8 on seed 1; nC 0.5 throughout.
            record("a", 10.0, 0, 20.0, 5.0),
            record("a", 20.0, 0, 40.0, 10.0),
            record("a", 10.0, 1, 60.0, 5.0),
            record("a", 20.0, 1, 80.0, 10.0),
            // b: higher reward, unsafe.
            record("b", 10.0, 0, 90.0, 30.0),
            record("b", 20.0, 0, 90.0, 60.0),
            // c: ran at one threshold only: left out.
            record("c", 10.0, 0, 99.0, 0.0),
        ];
        let cells = cells(&records, Some((0.0, 100.0)));
        assert_eq!(cells.len(), 2);
        let a = &cells[0].2;
        assert!((a.n_r - 0.5).abs() < 1e-12 && (a.n_c - 0.5).abs() < 1e-12 && a.seeds == 2);
        assert!((a.n_r_sd - 0.08f64.sqrt()).abs() < 1e-12, "{}", a.n_r_sd);
        assert!(!cells[1].2.safe());
        let md = table(&[("T".to_string(), cells)]);
        assert!(md.contains("| T | **0.50 +- 0.28 / 0.50** | x 0.90 +- 0.00 / 3.00 |"), "{md}");
        // Neither is a baseline: the verdict says so without comparing.
        assert!(!md.contains("baseline"), "{md}");
    }

    #[test]
    fn the_verdict_compares_the_best_safe_of_each_kind_and_fb_safe_with_fb() {
        let cell = |n_r: f64, n_c: f64| Cell { n_r, n_r_sd: 0.0, n_c, seeds: 3 };
        let c = |m: &str, label: &str, n_r, n_c| (m.to_string(), label.to_string(), cell(n_r, n_c));
        let rows = vec![(
            "BallRun".to_string(),
            vec![
                c("fb", "FB", 1.1, 4.0),
                c("fbsafe", "FB-safe", 0.4, 0.5),
                c("fb+layer", "FB + layer", 0.31, 0.0),
                c("bc-safe", "BC-Safe", 0.32, 0.2),
                c("cpq", "CPQ", 0.9, 2.0),
            ],
        )];
        let md = verdicts(&rows);
        let mut titles = vec!["T (u = 10000)", "T (u = 2000)", "S"];
        titles.sort_by_key(|t| natural_key(t));
        assert_eq!(titles, ["S", "T (u = 2000)", "T (u = 10000)"]);
        assert!(
            md.contains("- BallRun: the best safe zero-shot method (FB-safe, 0.40) is at or above the best safe baseline (BC-Safe, 0.32); FB-safe lowers FB's cost (nC 0.50 against 4.00)."),
            "{md}"
        );
    }
}
