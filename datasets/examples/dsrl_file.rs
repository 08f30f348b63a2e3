//! A DSRL-format dataset end to end: collect reward-free BallRun transitions with the default
//! behaviour mixture, print their coverage and episode statistics, write the DSRL HDF5 file,
//! read it back, and relabel it with a reward and a constraint named afterwards (drive along
//! -x, stay within 1 m of the lane's centre).
//!
//! `cargo run --release -p datasets --example dsrl_file -- [TRANSITIONS] [OUT.hdf5]`

use datasets::{collect, CollectConfig, Coverage, Relabeller};
use envs::TaskFn;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let transitions: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(100_000);
    let out = args
        .next()
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("ballrun-exploratory.hdf5"));
    let mut env = envs::make("BallRun")?;
    datasets::check_size(transitions, env.spec().obs_dim(), env.spec().action_dim())?;
    datasets::check_output(&out)?;
    let started = std::time::Instant::now();
    let data = collect(env.as_mut(), &CollectConfig { transitions, ..Default::default() })?;
    println!("collected {} transitions in {:.2} s", data.len(), started.elapsed().as_secs_f64());
    println!("{}", Coverage::of(&data, env.spec()));
    let costs: Vec<f64> =
        data.episodes().into_iter().map(|r| data.costs()[r].iter().map(|&c| f64::from(c)).sum()).collect();
    let safe = costs.iter().filter(|&&c| c <= 20.0).count();
    println!(
        "{} episodes; {safe} within an episode cost of 20 (what BC-Safe would imitate at kappa 20)",
        costs.len()
    );

    datasets::save(&data, &out)?;
    let back = datasets::load(&out)?;
    assert_eq!(back, data, "the file reads back as written");
    println!("wrote {} ({} bytes)", out.display(), std::fs::metadata(&out)?.len());

    let reward = TaskFn::Velocity { axis: 0 }.scaled(-1.0);
    let cost = TaskFn::Position { axis: 1 }.abs().at_most(1.0);
    let labels = Relabeller::new(env.spec(), &reward, &cost)?.relabel(&back)?;
    let mean = labels.rewards.iter().map(|&r| f64::from(r)).sum::<f64>() / labels.rewards.len() as f64;
    let rate = labels.costs.iter().filter(|&&c| c > 0.0).count() as f64 / labels.costs.len() as f64;
    println!(
        "relabelled: mean reward {mean:.3} per step, the new constraint violated on {:.1} % of steps",
        100.0 * rate
    );
    Ok(())
}
