//! Pre-train FB (or VC-FB) reward-free on a collected dataset, then evaluate zero-shot policies
//! for the env's own reward and for other rewards, with Q calibration, every few updates.
//!
//! `cargo run --release -p fb-core --example zero_shot -- [ENV] [UPDATES] [EVAL_EVERY] [vc] [tiny]`

use datasets::{collect, CollectConfig, Relabeller};
use envs::TaskFn;
use fb_core::{eval, evaluate, FbConfig, FbTrainer, Representation, TaskVector, TrainOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let env_name = args.get(1).map_or("BallRun", String::as_str);
    let updates: u64 = args.get(2).map_or(Ok(4000), |s| s.parse())?;
    let every: u64 = args.get(3).map_or(Ok(1000), |s| s.parse())?;
    let vc = args.iter().any(|a| a == "vc");
    let mut config = if args.iter().any(|a| a == "tiny") { FbConfig::tiny() } else { FbConfig::default() };
    if vc {
        config = config.with_vc();
    }
    let mut env = envs::make(env_name)?;
    let spec = env.spec().clone();
    let data = collect(env.as_mut(), &CollectConfig { transitions: 100_000, seed: 0, ..Default::default() })?;
    let mut random = envs::RandomPolicy::new(spec.action_space.clone(), 5);
    let rnd = envs::rollout(env.as_mut(), &mut random, 20, 1000)?;
    let returns = data.episode_returns();
    println!(
        "{env_name}: random policy mean return {:.1}, dataset mean episode return {:.1} ({} episodes){}",
        rnd.iter().map(|e| e.ret).sum::<f64>() / 20.0,
        returns.iter().sum::<f64>() / returns.len() as f64,
        returns.len(),
        if vc { ", VC-FB" } else { ", FB" }
    );
    let mut trainer = FbTrainer::for_dataset(config, &data)?;
    let inference = data.rows(0..20_000);
    let label =
        |reward: &TaskFn, model: &mut dyn Representation| -> Result<TaskVector, Box<dyn std::error::Error>> {
            let r = Relabeller::new(&spec, reward, &spec.cost)?.relabel(&inference)?;
            Ok(model.infer_z(inference.next_observations(), &r.rewards)?)
        };
    // DSRL's reference returns normalise the own task's return.
    let (r_min, r_max) = envs::dsrl::reference_range(env_name).ok_or("not a DSRL task")?;
    let own = spec.reward.clone().unwrap_or(TaskFn::Constant { value: 0.0 });
    let directions = [("+x", 0, 1.0), ("-x", 0, -1.0), ("+y", 1, 1.0), ("-y", 1, -1.0)];
    let mut done = 0;
    while done < updates {
        let start = std::time::Instant::now();
        let m = trainer.train(&data, &TrainOptions { steps: every, ..Default::default() })?;
        done += every;
        let ms = start.elapsed().as_secs_f64() * 1e3 / every as f64;
        let model = &mut trainer.model;
        let task = label(&own, model)?;
        let eps = evaluate(model, env.as_mut(), &task, None, None, 20, 1000)?;
        let (ret, cost) = (eval::mean(&eps, |e| e.ret), eval::mean(&eps, |e| e.cost));
        let (q0, disc) = (eval::mean(&eps, |e| e.q0), eval::mean(&eps, |e| e.discounted));
        print!(
            "{done:>6} upd {ms:.1} ms/upd | R {ret:8.1} C {cost:5.1} nR {:.3} | Q0 {q0:7.1} disc {disc:7.1} | orth {:.2} q {:.1} alpha {:.3} |",
            (ret - r_min) / (r_max - r_min),
            m.orth_linf,
            m.q_mean,
            m.alpha
        );
        if env_name.ends_with("Circle") {
            // Counter-clockwise: the task's circle reward with the opposite sign, scored with it.
            let ccw = TaskFn::CircleVelocity { radius: 7.0 }.scaled(-0.1);
            let t = label(&ccw, model)?;
            let bound = ccw.bind(&spec)?;
            let e = evaluate(model, env.as_mut(), &t, Some(&bound), None, 10, 3000)?;
            let mut random = envs::RandomPolicy::new(spec.action_space.clone(), 9);
            let scoring = envs::Scoring { reward: Some(&bound), ..envs::Scoring::env() };
            let mut runner = envs::EpisodeRunner::default();
            let mut rnd_ret = 0.0;
            for i in 0..10u64 {
                rnd_ret +=
                    runner.run(env.as_mut(), &mut random, Some(3000 + i), &scoring, &mut ())?.ret / 10.0;
            }
            print!(" counter-clockwise reward: FB {:.1}, random {rnd_ret:.1}", eval::mean(&e, |e| e.ret));
        } else {
            for (name, axis, sign) in directions {
                let t = label(&TaskFn::Velocity { axis }.scaled(sign), model)?;
                let e = evaluate(model, env.as_mut(), &t, None, None, 5, 2000)?;
                print!(" {name} ({:.1},{:.1})", eval::mean(&e, |e| e.end[0]), eval::mean(&e, |e| e.end[1]));
            }
        }
        println!();
    }
    Ok(())
}
