//! A seeded random-policy rollout of any built-in environment.
//!
//! `cargo run --release -p envs --example random_rollout -- BallRun 5 0`
//! (arguments: environment name, episodes, seed).

use envs::{rollout, RandomPolicy};

fn main() -> Result<(), envs::Error> {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "BallRun".to_string());
    let episodes: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(5);
    let seed: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(0);

    let mut env = envs::make(&name)?;
    let spec = env.spec().clone();
    println!(
        "{}: obs {}, action {}, {} steps per episode, dt {:.4} s",
        spec.name,
        spec.obs_dim(),
        spec.action_dim(),
        spec.max_episode_steps,
        spec.dt
    );
    let mut policy = RandomPolicy::new(spec.action_space.clone(), seed);
    for (i, ep) in rollout(env.as_mut(), &mut policy, episodes, seed)?.iter().enumerate() {
        println!("episode {i}: return {:8.2}  cost {:4}  steps {}", ep.ret, ep.cost, ep.len);
    }
    Ok(())
}
