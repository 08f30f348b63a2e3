//! CDT: one training step against OSRL's own code (`scripts/peers/cdt_golden.py`: the loss
//! terms, every clipped gradient, every parameter and the temperature after the step, to 1e-5),
//! the relabelled windows, acting for a threshold, and the refusals.

use baselines::cdt::{Cdt, CdtConfig, SeqBatch};
use baselines::{Baseline, Labels, OfflineData};
use datasets::Dataset;
use nn::Module;
use serde_json::Value;

fn flat(v: &Value) -> Vec<f32> {
    match v {
        Value::Array(a) => a.iter().flat_map(flat).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap() as f32],
        other => panic!("unexpected {other}"),
    }
}

fn close(name: &str, got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{name}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= 1e-5 * w.abs().max(1.0) + 2e-6, "{name}[{i}]: {g} vs OSRL {w}");
    }
}

/// `episodes` episodes of `len` steps, obs 3, act 2, reward 1 + x, cost 1 every `every` steps.
fn data(episodes: usize, len: usize) -> OfflineData {
    let mut d = Dataset::new(3, 2);
    for e in 0..episodes {
        for t in 0..len {
            let x = [t as f64 / len as f64, (e % 5) as f64 * 0.2, ((e * 7 + t) % 3) as f64 - 1.0];
            let a = [x[1] - 0.4, (e % 3) as f64 * 0.5 - 0.5];
            let cost = if (t + e) % (e % 4 + 2) == 0 { 1.0 } else { 0.0 };
            d.push(&x, &a, &x, 1.0 + x[1], cost, false, t + 1 == len);
        }
    }
    OfflineData::new(&d, Labels::Recorded).unwrap()
}

fn small(seq_len: usize, episode_len: usize) -> CdtConfig {
    CdtConfig {
        embedding_dim: 16,
        num_layers: 2,
        num_heads: 2,
        seq_len,
        episode_len,
        attention_dropout: 0.0,
        residual_dropout: 0.0,
        embedding_dropout: 0.0,
        ..CdtConfig::generic(episode_len, 20.0)
    }
}

#[test]
fn one_step_matches_osrl() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/cdt_golden.json");
    let g: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let d: Vec<usize> = g["dims"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
    let (s, a, e, l, h, k, t, b) = (d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7]);
    assert_eq!((s, a, e, l, h), (3, 2, 16, 2, 2));
    let cfg = CdtConfig { learning_rate: 1e-3, lr_warmup_steps: 10, ..small(k, t) };
    let mut cdt = Cdt::new(cfg, &data(4, 6), 1.0).unwrap();
    let mut names: Vec<String> = cdt.net.params().iter().map(|p| p.name.clone()).collect();
    for p in cdt.net.params_mut() {
        p.value = flat(&g["params"][&p.name]);
    }
    names.sort();
    let mut want: Vec<String> = g["params"].as_object().unwrap().keys().cloned().collect();
    want.sort();
    assert_eq!(names, want, "OSRL's state_dict names");
    let bt = &g["batch"];
    let batch = SeqBatch {
        size: b,
        seq: k,
        states: flat(&bt["states"]),
        actions: flat(&bt["actions"]),
        returns: flat(&bt["returns"]),
        cost_returns: flat(&bt["cost_returns"]),
        time_steps: flat(&bt["time_steps"]).iter().map(|&v| v as usize).collect(),
        mask: flat(&bt["mask"]),
        costs: flat(&bt["costs"]),
    };
    let stats = cdt.update_on(&batch).unwrap();
    let stat = |name: &str| stats.iter().find(|s| s.0 == name).unwrap().1;
    let logged = &g["logged"];
    for (ours, theirs) in [
        ("loss", "all_loss"),
        ("nll", "nll"),
        ("entropy", "ent"),
        ("cost_loss", "cost_loss"),
        ("cost_acc", "cost_acc"),
    ] {
        close(ours, &[stat(ours)], &[logged[theirs].as_f64().unwrap() as f32]);
    }
    close("temperature", &[stat("temperature")], &[g["temperature"].as_f64().unwrap() as f32]);
    // Gradients are recorded after the clip, which the step applied in place.
    for p in cdt.net.params() {
        let want = flat(&g["grads"][&p.name]);
        // The key bias's gradient is zero up to rounding on both sides (a softmax ignores a
        // shift of a whole row); Adam's first step magnifies that rounding, so those entries
        // are compared as gradients only.
        close(&format!("grad {}", p.name), &p.grad, &want);
        let after = flat(&g["after"][&p.name]);
        let keep = |v: &[f32]| {
            v.iter().zip(&want).filter(|(_, g)| g.abs() > 1e-7).map(|(v, _)| *v).collect::<Vec<_>>()
        };
        close(&format!("after {}", p.name), &keep(&p.value), &keep(&after));
    }
    close(
        "log_temperature",
        &cdt.log_temperature.0.value,
        &[g["log_temperature_after"].as_f64().unwrap() as f32],
    );
}

#[test]
fn trains_acts_for_a_threshold_and_spends_its_budget() {
    let d = data(40, 12);
    let mut cdt = Cdt::new(small(4, 12), &d, 1.0).unwrap();
    assert!(cdt.sequences.len() > 40, "the relabelled trajectories are added");
    let opts = baselines::FitOptions { steps: 60, batch: 16, ..Default::default() };
    let report = baselines::fit(&mut cdt, &d, &opts).unwrap();
    assert_eq!(report.steps, 60);
    let nll = report.last.iter().find(|s| s.0 == "nll").unwrap().1;
    assert!(nll.is_finite());
    let mut action = [0.0f32; 2];
    assert!(cdt.act(&[0.0; 3], &mut action).is_err(), "not conditioned yet");
    cdt.condition(5.0).unwrap();
    cdt.begin_episode();
    for step in 0..12 {
        cdt.act(&[step as f32 / 12.0, 0.2, 0.0], &mut action).unwrap();
        assert!(action.iter().all(|v| v.is_finite() && v.abs() <= 1.0));
        cdt.observe(1.2, 1.0);
    }
    assert!(cdt.condition(-1.0).is_err());
    assert!(cdt.act(&[f32::NAN, 0.0, 0.0], &mut action).is_err(), "a NaN observation is refused");
    assert!(cdt.act(&[0.0; 2], &mut action).is_err(), "a wrong observation width is refused");
    // A fresh episode acts the same as the first did (the history was reset).
    let mut first = [0.0f32; 2];
    cdt.condition(5.0).unwrap();
    cdt.begin_episode();
    cdt.act(&[0.0, 0.2, 0.0], &mut first).unwrap();
    cdt.begin_episode();
    cdt.act(&[0.0, 0.2, 0.0], &mut action).unwrap();
    assert_eq!(first, action);
}

#[test]
fn bad_settings_are_refused_before_training() {
    let d = data(6, 5);
    let long = Cdt::new(small(6, 20), &d, 1.0).unwrap_err().to_string();
    assert!(long.contains("longer than every episode"), "{long}");
    let short = Cdt::new(small(3, 4), &d, 1.0).unwrap_err().to_string();
    assert!(short.contains("episode_len"), "{short}");
    assert!(Cdt::new(small(3, 5), &d, 0.0).is_err(), "max_action 0");
    // A target return beyond the data's range is clamped to it.
    let cfg = CdtConfig { target_returns: vec![(1e6, 10.0)], max_reward: 30.0, ..small(3, 5) };
    let cdt = Cdt::new(cfg, &d, 1.0).unwrap();
    assert_eq!(cdt.target_return(10.0), 30.0);
}
