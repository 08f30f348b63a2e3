//! FSRL's TRPO-Lag and PPO-Lag steps against PyTorch float64 (`scripts/peers/onpolicy_golden.py`):
//! the policy's mean and log-probabilities, the surrogate and its gradient, the Fisher-vector
//! product (PyTorch: double backward of the KL; here: forward-mode J v and a backward pass),
//! the conjugate-gradient direction, the step size and the line search, PPO's minibatch losses
//! and every gradient, and the PID multiplier.

use onpolicy::{trpo, Agent, Prepared};
use serde_json::Value;

fn golden() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/onpolicy_golden.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn vec_f64(v: &Value, key: &str) -> Vec<f64> {
    v[key].as_array().unwrap_or_else(|| panic!("{key}")).iter().map(|x| x.as_f64().unwrap()).collect()
}

fn vec_f32(v: &Value, key: &str) -> Vec<f32> {
    vec_f64(v, key).into_iter().map(|x| x as f32).collect()
}

fn close(what: &str, ours: &[f64], theirs: &[f64], tol: f64) {
    assert_eq!(ours.len(), theirs.len(), "{what}: lengths");
    let scale = theirs.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-12);
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert!((a - b).abs() <= tol * scale, "{what}[{i}]: ours {a}, PyTorch {b} (scale {scale})");
    }
}

fn setup(g: &Value) -> (Agent, Prepared) {
    let mut agent = Agent::new(3, 2, &[8, 8], 5e-4, (0.05, 0.005, 0.1), 0);
    agent.policy.set_flat_params(&vec_f32(g, "params"));
    agent.lagrangian.set_lambda(g["lambda"].as_f64().unwrap());
    let obs = vec_f32(g, "obs");
    let rows = obs.len() / 3;
    let b = Prepared {
        obs,
        actions: vec_f32(g, "act"),
        rows,
        adv_reward: vec_f64(g, "adv_r"),
        adv_cost: vec_f64(g, "adv_c"),
        ret_reward: vec_f64(g, "ret_r"),
        ret_cost: vec_f64(g, "ret_c"),
        logp_old: vec_f64(g, "logp_old"),
    };
    (agent, b)
}

#[test]
fn policy_mean_log_prob_surrogate_and_gradient() {
    let g = golden();
    let (mut agent, b) = setup(&g);
    let mean: Vec<f64> =
        agent.policy.forward(&b.obs, b.rows).unwrap().iter().map(|&x| f64::from(x)).collect();
    close("mean", &mean, &vec_f64(&g, "mean"), 1e-5);
    let mut lp = vec![0.0; b.rows];
    agent.policy.log_prob(&b.actions, &mut lp);
    close("log_prob", &lp, &vec_f64(&g, "log_prob"), 1e-5);
    let (_dir, grad, loss) = trpo::natural_direction(&mut agent, &b, &trpo::TrpoParams::default()).unwrap();
    close("surrogate", &[loss], &[g["trpo_loss"].as_f64().unwrap()], 1e-5);
    close("surrogate gradient", &grad, &vec_f64(&g, "trpo_grad"), 1e-4);
}

#[test]
fn fisher_vector_product_equals_the_double_backward_of_the_kl() {
    let g = golden();
    let (mut agent, b) = setup(&g);
    agent.policy.forward(&b.obs, b.rows).unwrap();
    let (mut out, mut scratch) = (Vec::new(), Vec::new());
    agent.policy.fisher_vector(&vec_f32(&g, "fvp_v"), 0.1, &mut out, &mut scratch).unwrap();
    let ours: Vec<f64> = out.iter().map(|&x| f64::from(x)).collect();
    close("F v", &ours, &vec_f64(&g, "fvp"), 1e-4);
}

#[test]
fn natural_direction_step_size_and_line_search() {
    let g = golden();
    let (mut agent, b) = setup(&g);
    // 5 conjugate-gradient steps, as the script (see there why not FSRL's 10 on this tiny batch).
    let p = trpo::TrpoParams { cg_iters: 5, ..trpo::TrpoParams::default() };
    let (dir, _, _) = trpo::natural_direction(&mut agent, &b, &p).unwrap();
    close("direction", &dir, &vec_f64(&g, "direction"), 1e-3);
    let step = trpo::policy_step(&mut agent, &b, &p).unwrap();
    assert_eq!(step.backtracks, g["line_search_backtracks"].as_u64().unwrap() as usize);
    let mut after = Vec::new();
    agent.policy.flat_params(&mut after);
    let after: Vec<f64> = after.iter().map(|&x| f64::from(x)).collect();
    close("parameters after the step", &after, &vec_f64(&g, "params_after_trpo"), 1e-4);
}

#[test]
fn ppo_minibatch_losses_and_gradients() {
    let g = golden();
    let (mut agent, mut b) = setup(&g);
    let critics: Vec<Vec<f32>> = g["critic_params"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect())
        .collect();
    for (net, values) in
        [(&mut agent.reward_critic.net, &critics[0]), (&mut agent.cost_critic.net, &critics[1])]
    {
        let mut k = 0;
        nn::Module::visit_mut(net, &mut |p| {
            let n = p.len();
            p.value.copy_from_slice(&values[k..k + n]);
            k += n;
        });
    }
    let losses =
        onpolicy::ppo::minibatch_loss(&mut agent, &mut b, &onpolicy::ppo::PpoParams::default()).unwrap();
    close("actor loss", &[losses.actor], &[g["ppo_actor_loss"].as_f64().unwrap()], 1e-5);
    close("critic loss", &[losses.critics], &[g["ppo_critic_loss"].as_f64().unwrap()], 1e-5);
    close("approx kl", &[losses.approx_kl], &[g["ppo_approx_kl"].as_f64().unwrap()], 1e-4);
    let mut grad = Vec::new();
    agent.policy.flat_grads(&mut grad);
    let grad: Vec<f64> = grad.iter().map(|&x| f64::from(x)).collect();
    close("policy gradient", &grad, &vec_f64(&g, "ppo_policy_grad"), 1e-4);
    let theirs: Vec<Vec<f64>> = g["ppo_critic_grads"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect())
        .collect();
    for (net, t) in [(&agent.reward_critic.net, &theirs[0]), (&agent.cost_critic.net, &theirs[1])] {
        let ours: Vec<f64> =
            nn::Module::params(net).iter().flat_map(|p| p.grad.iter().map(|&x| f64::from(x))).collect();
        close("critic gradient", &ours, t, 1e-4);
    }
}

#[test]
fn pid_multiplier_sequence() {
    let g = golden();
    let mut l = onpolicy::PidLagrangian::new((0.05, 0.005, 0.1));
    let ours: Vec<f64> = vec_f64(&g, "pid_costs")
        .into_iter()
        .map(|c| {
            l.step(c, 10.0);
            l.lambda()
        })
        .collect();
    close("lambda", &ours, &vec_f64(&g, "pid_lambdas"), 1e-12);
}
