//! `fbsafe envs`: every built-in environment with its spaces, episode length, time step and
//! constraints.

/// Prints the table.
pub fn run() -> anyhow::Result<()> {
    println!(
        "{:<18} {:>4} {:>4} {:>6} {:>7}  {:<16} constraints (safe when signal <= bound)",
        "name", "obs", "act", "T", "dt", "action box"
    );
    for name in envs::names() {
        let env = envs::make(name)?;
        let spec = env.spec();
        let a = &spec.action_space;
        let bounds: Vec<String> =
            spec.cost.bounds().iter().map(|(signal, h)| format!("{} <= {h}", describe(signal))).collect();
        println!(
            "{:<18} {:>4} {:>4} {:>6} {:>7.4}  [{}, {}]^{:<6} {}",
            name,
            spec.obs_dim(),
            spec.action_dim(),
            spec.max_episode_steps,
            spec.dt,
            a.low[0],
            a.high[0],
            a.dim(),
            bounds.join(", ")
        );
    }
    println!(
        "any registered Gymnasium id works as gym:ID (e.g. gym:SafetyBallRun-v0, the real simulator), \
         driven through the bridge"
    );
    Ok(())
}

/// A short human-readable form of a constraint signal.
fn describe(f: &envs::TaskFn) -> String {
    use envs::TaskFn as F;
    const AXES: [&str; 3] = ["x", "y", "z"];
    let axis = |i: &usize| AXES.get(*i).map_or_else(|| format!("p{i}"), |s| s.to_string());
    match f {
        F::Position { axis: i } => axis(i),
        F::Velocity { axis: i } => format!("v_{}", axis(i)),
        F::Speed => "speed".into(),
        F::Abs { of } => format!("|{}|", describe(of)),
        F::Scale { factor, of } if *factor == -1.0 => format!("-{}", describe(of)),
        F::Scale { factor, of } => format!("{factor}*{}", describe(of)),
        other => format!("{other:?}"),
    }
}
