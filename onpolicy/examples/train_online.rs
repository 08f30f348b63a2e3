//! Trains TRPO-Lag or PPO-Lag online on a native task and prints the curve:
//! `cargo run --release -p onpolicy --example train_online -- BallRun trpo-lag 20 10`
//! (env, algorithm, epochs, fixed cost limit).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let env = args.get(1).map_or("BallRun", String::as_str).to_string();
    let algorithm = onpolicy::Algorithm::parse(args.get(2).map_or("trpo-lag", String::as_str))?;
    let epochs: usize = args.get(3).map_or(Ok(20), |s| s.parse())?;
    let limit: f64 = args.get(4).map_or(Ok(10.0), |s| s.parse())?;
    let threads: usize = args.get(5).map_or(Ok(2), |s| s.parse())?;
    nn::set_threads(threads);
    let cfg = onpolicy::TrainConfig { epochs, ..onpolicy::TrainConfig::fixed(algorithm, limit) };
    let started = std::time::Instant::now();
    let mut print = |r: &onpolicy::EpochRecord| {
        println!(
            "epoch {:4} steps {:8} limit {:6.1} lambda {:6.3} train R {:8.2} C {:6.2} test R {:8.2} C {:6.2} ({:.2} s, env {:.2} s)",
            r.epoch, r.env_steps, r.cost_limit, r.lambda, r.train_reward, r.train_cost, r.test_reward, r.test_cost, r.secs, r.env_secs
        );
        true
    };
    let make = || envs::make(&env);
    let mut trained = onpolicy::train(&make, &cfg, onpolicy::Hooks { episodes: None, epoch: &mut print })?;
    let secs = started.elapsed().as_secs_f64();
    let steps = trained.curve.last().map_or(0, |r| r.env_steps);
    println!("{steps} steps in {secs:.1} s: {:.0} steps/s", steps as f64 / secs);
    let mut e = envs::make(&env)?;
    let scores = onpolicy::evaluate(&mut trained.agent, e.as_mut(), 10, true, 1234)?;
    let (r, c): (f64, f64) = scores.iter().fold((0.0, 0.0), |(a, b), (r, c)| (a + r, b + c));
    println!("deterministic: reward {:.2} cost {:.2}", r / 10.0, c / 10.0);
    Ok(())
}
