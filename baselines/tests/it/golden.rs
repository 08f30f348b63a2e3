//! One update of BC, CPQ and COptiDICE from OSRL's initial weights, on OSRL's batch, with
//! OSRL's random draws replayed: every loss, every gradient an optimiser applied, and every
//! parameter afterwards equal PyTorch's (float64) to 1e-5.

use baselines::{Baseline, Batch, Bc, BcConfig, Coptidice, CoptidiceConfig, Cpq, CpqConfig, ReplayNoise};
use nn::Checkpoint;
use serde_json::Value;

fn fixture() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/baselines_golden.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn weights(name: &str) -> Checkpoint {
    Checkpoint::load(format!("{}/tests/fixtures/{name}_before.safetensors", env!("CARGO_MANIFEST_DIR")))
        .unwrap()
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect()
}

fn batch(g: &Value) -> Batch {
    let b = &g["batch"];
    let f = |k: &str| floats(&b[k]);
    Batch {
        size: f("rewards").len(),
        obs: f("observations"),
        next_obs: f("next_observations"),
        actions: f("actions"),
        rewards: f("rewards"),
        costs: f("costs"),
        done: f("done"),
        is_init: f("is_init"),
    }
}

fn noise(g: &Value) -> ReplayNoise {
    ReplayNoise::new(g["noise"].as_array().unwrap().iter().map(floats).collect())
}

fn close(what: &str, ours: f32, theirs: f64) {
    let tol = 1e-5 * (1.0 + theirs.abs());
    assert!((f64::from(ours) - theirs).abs() <= tol, "{what}: ours {ours}, PyTorch {theirs}");
}

fn close_all(what: &str, ours: &[f32], theirs: &[f32]) {
    assert_eq!(ours.len(), theirs.len(), "{what}: lengths");
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        close(&format!("{what}[{i}]"), *a, f64::from(*b));
    }
}

/// Loads the initial weights into every module, runs one update, and checks the stats, the
/// gradients each optimiser applied (they stay in the parameters after the step) and the
/// parameters after the step.
fn check(
    model: &mut dyn Baseline,
    g: &Value,
    ckpt: &Checkpoint,
    optimiser_module: &[(&str, &str)],
) -> baselines::Stats {
    for (name, module) in model.modules_mut() {
        if ckpt.names().iter().any(|n| n.starts_with(&format!("{name}."))) {
            ckpt.restore_module(name, module).unwrap();
        }
    }
    let mut replay = noise(g);
    let stats = model.update(&batch(g), &mut replay).unwrap();
    assert_eq!(replay.mismatch(), None, "the draws were asked in another order");
    assert_eq!(replay.remaining(), 0, "every recorded draw is used");
    let modules = model.modules();
    for step in g["steps"].as_array().unwrap() {
        let opt = step["optimiser"].as_str().unwrap();
        let (_, prefix) = optimiser_module.iter().find(|(o, _)| *o == opt).unwrap();
        let (_, module) = modules.iter().find(|(n, _)| n == prefix).unwrap();
        for p in module.param_refs() {
            let key = if *prefix == "tau" || *prefix == "lmbda" {
                prefix.to_string()
            } else {
                format!("{prefix}.{}", p.name)
            };
            close_all(&format!("{opt}: grad of {key}"), &p.grad, &floats(&step["grads"][&key]));
        }
    }
    for (prefix, module) in &modules {
        for p in module.param_refs() {
            let key = format!("{prefix}.{}", p.name);
            if let Some(after) = g["after"].get(&key) {
                close_all(&format!("{key} after the step"), &p.value, &floats(after));
            }
        }
    }
    stats
}

fn stat(stats: &baselines::Stats, name: &str) -> f32 {
    stats.iter().find(|(n, _)| *n == name).unwrap().1
}

#[test]
fn bc_matches_osrl() {
    let g = &fixture()["bc"];
    let mut bc = Bc::new(BcConfig { hidden: vec![8, 8], ..Default::default() }, 3, 2).unwrap();
    let stats = check(&mut bc, g, &weights("bc"), &[("actor_optim", "actor")]);
    close("BC loss", stat(&stats, "actor_loss"), g["loss"].as_f64().unwrap());
}

#[test]
fn cpq_matches_osrl() {
    let g = &fixture()["cpq"];
    let config = CpqConfig {
        actor_hidden: vec![8, 8],
        critic_hidden: vec![8, 8],
        vae_hidden: 8,
        sample_actions: 3,
        ..CpqConfig::osrl(10.0, 20)
    };
    let mut cpq = Cpq::new(config, 3, 2, 1.0).unwrap();
    cpq.log_alpha = g["log_alpha_before"].as_f64().unwrap() as f32;
    close("q_thres", cpq.config.q_thres(), g["q_thres"].as_f64().unwrap());
    let stats = check(
        &mut cpq,
        g,
        &weights("cpq"),
        &[
            ("vae_optim", "vae"),
            ("critic_optim", "critic"),
            ("cost_critic_optim", "cost_critic"),
            ("actor_optim", "actor"),
        ],
    );
    for (ours, theirs) in [
        ("vae_loss", "vae"),
        ("critic_loss", "critic"),
        ("cost_critic_loss", "cost_critic"),
        ("actor_loss", "actor"),
    ] {
        close(ours, stat(&stats, ours), g["losses"][theirs].as_f64().unwrap());
    }
    close("log alpha after", cpq.log_alpha, g["log_alpha_after"].as_f64().unwrap());
}

#[test]
fn coptidice_matches_osrl() {
    let g = &fixture()["coptidice"];
    let config = CoptidiceConfig {
        actor_hidden: vec![8, 8],
        critic_hidden: vec![8, 8],
        ..CoptidiceConfig::osrl(10.0, 20)
    };
    // The data statistics OSRL's model was given.
    let data = tiny_data();
    let mut model = Coptidice::new(config, &data).unwrap();
    model.init_share = (1.0f64 / 3.0) as f32;
    model.obs_std = vec![0.5, 0.7, 0.9];
    model.act_std = vec![0.3, 0.4];
    close("qc_thres", model.config.qc_thres(), g["qc_thres"].as_f64().unwrap());
    let stats = check(
        &mut model,
        g,
        &weights("coptidice"),
        &[
            ("chi_optim", "chi_network"),
            ("tau_optim", "tau"),
            ("nu_optim", "nu_network"),
            ("lmbda_optim", "lmbda"),
            ("actor_optim", "actor"),
        ],
    );
    for name in [
        "chi_loss",
        "tau_loss",
        "D_kl",
        "Df",
        "td_error",
        "nu_loss",
        "lmbda_loss",
        "actor_loss",
        "tau",
        "lmbda",
    ] {
        close(name, stat(&stats, name), g["stats"][&format!("loss/{name}")].as_f64().unwrap());
    }
    close("tau after", model.tau.0.value[0], g["tau_after"].as_f64().unwrap());
    close("lmbda after", model.lmbda.0.value[0], g["lmbda_after"].as_f64().unwrap());
}

/// A small dataset with rewards and costs of the golden's widths.
fn tiny_data() -> baselines::OfflineData {
    let mut d = datasets::Dataset::new(3, 2);
    for i in 0..12 {
        let x = f64::from(i) * 0.1;
        d.push(
            &[x, -x, 0.5 * x],
            &[0.1, -0.1],
            &[x + 0.1, -x, 0.5 * x],
            1.0 + x,
            f64::from(u8::from(i % 3 == 0)),
            false,
            i % 4 == 3,
        );
    }
    baselines::OfflineData::new(&d, baselines::Labels::Recorded).unwrap()
}
