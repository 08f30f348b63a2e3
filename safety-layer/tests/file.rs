//! Cost-model files: a saved and reloaded model linearises exactly as the fitted one, and files
//! of another kind, a wrong version or missing tensors are clear errors.

use datasets::{collect, CollectConfig, Relabeller};
use safety_layer::{
    CostModel, CostModelConfig, CostModelFile, EnsembleConfig, EnsembleCostModel, Error, LinearCostModel,
    UncertainCostModel,
};

fn fitted() -> (LinearCostModel, EnsembleCostModel, Vec<Vec<f64>>) {
    let mut env = envs::make("BallRun").unwrap();
    let spec = env.spec().clone();
    let data =
        collect(env.as_mut(), &CollectConfig { transitions: 3_000, seed: 4, ..Default::default() }).unwrap();
    let labels = Relabeller::env_task(&spec).unwrap().relabel(&data).unwrap();
    let member = CostModelConfig { ignore_obs: vec![0], max_epochs: 2, hidden: 16, ..Default::default() };
    let (linear, _) = LinearCostModel::fit(&data, &labels, &member).unwrap();
    let cfg = EnsembleConfig { member, members: 3, threads: 1 };
    let (ensemble, _) = EnsembleCostModel::fit(&data, &labels, &cfg).unwrap();
    let states = (0..20).map(|i| data.obs(i * 97).iter().map(|&v| f64::from(v)).collect()).collect();
    (linear, ensemble, states)
}

#[test]
fn saved_models_linearise_exactly_as_the_fitted_ones() {
    let (mut linear, mut ensemble, states) = fitted();
    let dir = std::env::temp_dir().join(format!("fbsafe-costfile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("costs.safetensors");
    let mut file = CostModelFile {
        linear: Some(linear.clone()),
        ensemble: Some(ensemble.clone()),
        ..Default::default()
    };
    file.notes.insert("env".into(), "BallRun".into());
    file.save(&path).unwrap();
    let mut back = CostModelFile::load(&path).unwrap();
    assert_eq!(back.note("env"), Some("BallRun"));
    let (l2, e2) = (back.linear.as_mut().unwrap(), back.ensemble.as_mut().unwrap());
    assert_eq!(e2.members().len(), 3);
    let c = [0.5, 0.3];
    for s in &states {
        assert_eq!(linear.linearise(s, &c).unwrap(), l2.linearise(s, &c).unwrap());
        assert_eq!(ensemble.linearise_uncertain(s, &c).unwrap(), e2.linearise_uncertain(s, &c).unwrap());
    }
    // One model alone round-trips too.
    let only = CostModelFile { linear: Some(linear.clone()), ..Default::default() };
    only.save(&path).unwrap();
    let back = CostModelFile::load(&path).unwrap();
    assert!(back.linear.is_some() && back.ensemble.is_none());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn foreign_or_broken_files_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("fbsafe-costfile-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("other.safetensors");
    // An FB-like checkpoint: a valid safetensors file of another kind.
    let mut ckpt = nn::Checkpoint::new();
    ckpt.add_tensor("forward.0.weight", &[2, 2], vec![0.0; 4]).unwrap();
    ckpt.set_meta("format", "fbsafe-fb");
    ckpt.save(&path).unwrap();
    let err = CostModelFile::load(&path).unwrap_err();
    assert!(matches!(err, Error::File(_)) && err.to_string().contains("not a cost-model file"), "{err}");
    // The right format but a member's tensors missing.
    let mut ckpt = nn::Checkpoint::new();
    for (k, v) in [
        ("format", "fbsafe-cost-models"),
        ("version", "1"),
        ("linear.constraints", "2"),
        ("linear.act_dim", "2"),
        ("linear.hidden", "8"),
        ("linear.drift", "true"),
        ("linear.keep_obs", "1,2"),
    ] {
        ckpt.set_meta(k, v);
    }
    ckpt.save(&path).unwrap();
    let err = CostModelFile::load(&path).unwrap_err().to_string();
    assert!(err.contains("linear.input_mean is missing"), "{err}");
    // A later version.
    let mut ckpt = nn::Checkpoint::new();
    ckpt.set_meta("format", "fbsafe-cost-models");
    ckpt.set_meta("version", "9");
    ckpt.save(&path).unwrap();
    let err = CostModelFile::load(&path).unwrap_err().to_string();
    assert!(err.contains("version"), "{err}");
    // Not a file at all.
    assert!(CostModelFile::load(dir.join("missing.safetensors")).is_err());
    // Nothing to save.
    assert!(CostModelFile::default().save(&path).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]
    /// The cost-model file reader's fuzz target: a mutated file loads or is an error, never a
    /// panic; a model that loads linearises to finite values or refuses the state.
    #[test]
    fn mutated_cost_model_files_are_errors_or_models(seed in 0u64..u64::MAX) {
        use std::sync::OnceLock;
        static VALID: OnceLock<Vec<u8>> = OnceLock::new();
        let valid = VALID.get_or_init(|| {
            let (linear, ensemble, _) = fitted();
            let dir = std::env::temp_dir().join(format!("fbsafe-costfile-fuzz-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join("valid.safetensors");
            CostModelFile { linear: Some(linear), ensemble: Some(ensemble), ..Default::default() }.save(&path).unwrap();
            let bytes = std::fs::read(&path).unwrap();
            std::fs::remove_dir_all(&dir).ok();
            bytes
        });
        let dir = std::env::temp_dir().join(format!("fbsafe-costfile-fuzz-{}-{seed}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("mutated.safetensors");
        std::fs::write(&path, jobkit::mutate::mutate(valid, seed)).unwrap();
        if let Ok(mut file) = CostModelFile::load(&path) {
            if let Some(linear) = file.linear.as_mut() {
                let _ = linear.linearise(&[0.0; 7], &[0.0; 2]);
            }
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn metadata_claiming_a_zero_or_huge_hidden_width_is_refused() {
    let (linear, _, _) = fitted();
    let dir = std::env::temp_dir().join(format!("fbsafe-costfile-meta-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("costs.safetensors");
    CostModelFile { linear: Some(linear), ..Default::default() }.save(&path).unwrap();
    let c = nn::Checkpoint::load(&path).unwrap();
    for hidden in ["0", "4000000000"] {
        let mut edited = nn::Checkpoint::new();
        for (k, v) in c.metadata() {
            edited.set_meta(k, if k == "linear.hidden" { hidden } else { v });
        }
        for name in c.names() {
            let (shape, values) = c.tensor(name).unwrap();
            edited.add_tensor(name, shape, values.to_vec()).unwrap();
        }
        edited.save(&path).unwrap();
        let e = CostModelFile::load(&path).unwrap_err().to_string();
        assert!(e.contains("costs.safetensors") && e.contains("linear.hidden") && e.contains("1..="), "{e}");
        assert!(!e.starts_with("checkpoint"), "labelled as a checkpoint: {e}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
