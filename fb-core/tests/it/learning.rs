//! FB learns: the successor measure of a small MDP, and zero-shot rewards on BallRun (a CI-sized
//! version of the `zero_shot` example).

use datasets::{collect, CollectConfig, Dataset, Relabeller};
use envs::{RandomPolicy, TaskFn};
use fb_core::{eval, evaluate, FbConfig, FbModel, FbTrainer, Representation, TrainOptions};

/// A deterministic ring of `n` states (one-hot observations), s -> s + 1 whatever the action.
fn ring(n: usize, transitions: usize) -> Dataset {
    let mut d = Dataset::new(n, 1);
    let one_hot = |s: usize| (0..n).map(|i| f64::from(u8::from(i == s))).collect::<Vec<_>>();
    for t in 0..transitions {
        let s = t % n;
        let a = ((t * 7919) % 200) as f64 / 100.0 - 1.0;
        d.push(&one_hot(s), &[a], &one_hot((s + 1) % n), 0.0, 0.0, false, t % 50 == 49);
    }
    d
}

#[test]
fn recovers_the_successor_measure_of_a_ring() {
    let n = 4;
    let data = ring(n, 4000);
    let gamma = 0.5f32;
    let config = FbConfig {
        hidden: 32,
        z_dim: 8,
        batch: 64,
        gamma,
        lr_fb: 1e-3,
        lr_actor: 1e-3,
        normalize_obs: false,
        seed: 3,
        ..FbConfig::default()
    };
    let mut t = FbTrainer::for_dataset(config, &data).unwrap();
    t.train(&data, &TrainOptions { steps: 1500, ..Default::default() }).unwrap();
    let model = &mut t.model;
    // Q of "reach goal g" from s is sum_t gamma^t 1[s_{t+1} = g] = gamma^k / (1 - gamma^n),
    // k = (g - s - 1) mod n; inferred from relabelled dataset states, evaluated with F.
    let mut worst = 0.0f32;
    for g in 0..n {
        let rewards: Vec<f32> =
            (0..data.len()).map(|i| f32::from(u8::from(data.next_obs(i)[g] == 1.0))).collect();
        let task = model.infer_z(data.next_observations(), &rewards).unwrap();
        for s in 0..n {
            let obs: Vec<f32> = (0..n).map(|i| f32::from(u8::from(i == s))).collect();
            let q = model.q(&obs, &[0.3], &task.z, &task).unwrap();
            let k = (g + n - s - 1) % n;
            let truth = gamma.powi(k as i32) / (1.0 - gamma.powi(n as i32));
            worst = worst.max((q - truth).abs());
        }
    }
    println!("largest error of Q against the successor measure: {worst}");
    assert!(worst < 0.15, "largest error of Q against the successor measure: {worst}");
}

#[test]
fn training_is_reproducible_and_checkpoints_resume() {
    let data = ring(4, 1000);
    let config = FbConfig { hidden: 16, z_dim: 4, batch: 32, seed: 9, ..FbConfig::default() };
    let run = || {
        let mut t = FbTrainer::for_dataset(config.clone(), &data).unwrap();
        t.train(&data, &TrainOptions { steps: 30, ..Default::default() }).unwrap();
        t
    };
    let (mut a, mut b) = (run(), run());
    let z = vec![1.0, 0.0, 1.0, 0.0];
    let obs = [1.0, 0.0, 0.0, 0.0];
    let (mut xa, mut xb) = (vec![0.0], vec![0.0]);
    a.model.act(&obs, &z, &mut xa).unwrap();
    b.model.act(&obs, &z, &mut xb).unwrap();
    assert_eq!(xa, xb, "same seed and data must give the same weights");

    let dir = std::env::temp_dir().join(format!("fb-core-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("fb.safetensors");
    a.save(&path, Some("Ring4")).unwrap();
    let mut loaded = FbTrainer::load(&path, Some((4, 1, "Ring4"))).unwrap();
    assert_eq!(loaded.steps(), 30);
    let mut xl = vec![0.0];
    loaded.model.act(&obs, &z, &mut xl).unwrap();
    assert_eq!(xl, xa);
    loaded.train(&data, &TrainOptions { steps: 5, ..Default::default() }).unwrap();
    assert_eq!(loaded.steps(), 35);

    let e = FbModel::load(&path, Some((7, 2, "BallRun"))).unwrap_err().to_string();
    assert!(e.contains("BallRun") && e.contains('7'), "{e}");
    let e = FbModel::load(&path, Some((4, 1, "Ball3D"))).unwrap_err().to_string();
    assert!(e.contains("Ring4"), "{e}");
    std::fs::write(dir.join("bad.safetensors"), b"not a checkpoint").unwrap();
    assert!(FbModel::load(dir.join("bad.safetensors"), None).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn ballrun_zero_shot_beats_random_and_follows_four_directions() {
    let mut env = envs::make("BallRun").unwrap();
    let spec = env.spec().clone();
    let data =
        collect(env.as_mut(), &CollectConfig { transitions: 30_000, seed: 0, ..Default::default() }).unwrap();
    let mut t = FbTrainer::for_dataset(FbConfig { seed: 1, ..FbConfig::tiny() }, &data).unwrap();
    t.train(&data, &TrainOptions { steps: 400, ..Default::default() }).unwrap();
    let model = &mut t.model;
    let inference = data.rows(0..10_000);
    let infer = |reward: &TaskFn, model: &mut FbModel| {
        let r = Relabeller::new(&spec, reward, &spec.cost).unwrap().relabel(&inference).unwrap();
        model.infer_z(inference.next_observations(), &r.rewards).unwrap()
    };
    let task = infer(spec.reward.as_ref().unwrap(), model);
    let fb = eval::mean(&evaluate(model, env.as_mut(), &task, None, None, 10, 100).unwrap(), |e| e.ret);
    let mut random = RandomPolicy::new(spec.action_space.clone(), 5);
    let rnd = envs::rollout(env.as_mut(), &mut random, 10, 100).unwrap();
    let rnd = rnd.iter().map(|e| e.ret).sum::<f64>() / 10.0;
    let dataset_mean = data.episode_returns().iter().sum::<f64>() / data.episode_returns().len() as f64;
    println!("FB return {fb:.1}, random {rnd:.1}, dataset mean {dataset_mean:.1}");
    assert!(fb > rnd + 300.0 && fb > dataset_mean + 300.0, "FB {fb}, random {rnd}, dataset {dataset_mean}");
    for (axis, sign) in [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)] {
        let task = infer(&TaskFn::Velocity { axis }.scaled(sign), model);
        let eps = evaluate(model, env.as_mut(), &task, None, None, 5, 200).unwrap();
        let moved = sign * eval::mean(&eps, |e| e.end[axis]);
        let start = 0.0;
        println!("axis {axis} sign {sign}: moved {moved:.1} m");
        assert!(moved - start > 5.0, "reward {sign} v_{axis} moved {moved} m the asked way");
    }
}
