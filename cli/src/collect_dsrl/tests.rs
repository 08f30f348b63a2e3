//! The recipe's training runs and flags.

#[test]
fn a_limit_sweep_spreads_fixed_limits_and_splits_the_epochs() {
    let cfg = onpolicy::TrainConfig { epochs: 30, ..onpolicy::TrainConfig::dsrl("BallRun") };
    assert_eq!(super::runs(&cfg, 0), vec![cfg.clone()]);
    let runs = super::runs(&cfg, 3);
    let limits: Vec<f64> = runs.iter().map(|r| r.schedule.at(0)).collect();
    assert_eq!(limits, vec![5.0, 52.5, 100.0]);
    assert!(runs.iter().all(|r| r.epochs == 10) && runs[2].seed == cfg.seed + 2);
}

#[derive(clap::Parser)]
struct Flags {
    #[command(flatten)]
    dsrl: super::DsrlArgs,
}

fn config(env: &str, flags: &[&str]) -> anyhow::Result<onpolicy::TrainConfig> {
    use clap::Parser;
    let flags = Flags::try_parse_from(std::iter::once("collect").chain(flags.iter().copied()))?;
    super::config(env, &flags.dsrl, 10)
}

#[test]
fn the_task_s_ramp_is_scaled_to_the_epochs_asked_for() {
    use onpolicy::CostSchedule::Linear;
    let drone = config("DroneRun", &["--epochs", "300"]).unwrap();
    let ramp = Linear { start: 100.0, end: 5.0, epoch_start: 15, epoch_end: 240 };
    assert_eq!((drone.schedule, drone.target_kl), (ramp, 0.0005));
    let circle = config("gym:SafetyDroneCircle-v0", &[]).unwrap();
    assert_eq!((circle.epochs, circle.collect_in_train), (2600, false));
    let ball = config("BallRun", &["--epochs", "300", "--cost-limits", "0,50"]).unwrap();
    assert_eq!(ball.schedule, Linear { start: 0.0, end: 50.0, epoch_start: 30, epoch_end: 270 });
    let err = config("BallRun", &["--epochs", "0"]).unwrap_err().to_string();
    assert!(err.contains("--epochs 0: at least 1"), "{err}");
    let err = config("BallRun", &["--epochs", "100", "--ramp-epochs", "10,200"]).unwrap_err().to_string();
    assert!(err.contains("START < END <= --epochs (100)"), "{err}");
}
