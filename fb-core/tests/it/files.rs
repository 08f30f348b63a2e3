//! Checkpoint files a user may hand over: mutated ones (the reader's fuzz target), NaN
//! weights, headers claiming absurd sizes.

use fb_core::{FbConfig, FbModel, FbTrainer};

/// A scratch directory of its own for every call (the tests run in parallel).
fn scratch() -> std::path::PathBuf {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    std::env::temp_dir().join(format!("fb-core-files-{}-{n}", std::process::id()))
}

fn valid_checkpoint() -> Vec<u8> {
    let dir = scratch();
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("fb.safetensors");
    let t =
        FbTrainer::new(FbConfig { hidden: 8, z_dim: 4, batch: 4, ..FbConfig::tiny() }, 3, 1, None).unwrap();
    t.save(&path, Some("Tiny")).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    bytes
}

fn load(bytes: &[u8], name: &str) -> fb_core::Result<FbModel> {
    let dir = scratch();
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.safetensors"));
    std::fs::write(&path, bytes).unwrap();
    let result = FbModel::load(&path, None);
    std::fs::remove_dir_all(&dir).ok();
    result
}

/// A copy of `c` with `edit` applied to every tensor and `header` as its header.
fn rebuilt(c: &nn::Checkpoint, header: &str, edit: impl Fn(&str, &mut Vec<f32>)) -> Vec<u8> {
    let mut out = nn::Checkpoint::new();
    for (k, v) in c.metadata() {
        out.set_meta(k, v);
    }
    out.set_meta("header", header);
    for name in c.names() {
        let (shape, values) = c.tensor(name).unwrap();
        let mut values = values.to_vec();
        edit(name, &mut values);
        out.add_tensor(name, shape, values).unwrap();
    }
    out.to_bytes().unwrap()
}

#[test]
fn nan_weights_and_absurd_sizes_name_the_file() {
    let c = nn::Checkpoint::from_bytes(&valid_checkpoint()).unwrap();
    let header = c.meta("header").unwrap().to_string();
    let target = c.names().into_iter().find(|n| n.starts_with("actor.")).unwrap().to_string();
    let nan = rebuilt(&c, &header, |name, v| {
        if name == target {
            v[0] = f32::NAN;
        }
    });
    let e = load(&nan, "nan").unwrap_err().to_string();
    assert!(e.contains("nan.safetensors") && e.contains("NaN") && e.contains(&target), "{e}");
    // A header asking for a model the machine cannot hold is refused, not allocated.
    let big = rebuilt(&c, &header.replace("\"hidden\":8", "\"hidden\":4000000000"), |_, _| {});
    let e = load(&big, "big").unwrap_err().to_string();
    assert!(e.contains("hidden") && e.contains("1..="), "{e}");
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]
    /// The checkpoint reader's fuzz target: a mutated file loads or is an error, never a panic.
    #[test]
    fn mutated_checkpoints_are_errors_or_models(seed in 0u64..u64::MAX) {
        use std::sync::OnceLock;
        static VALID: OnceLock<Vec<u8>> = OnceLock::new();
        let valid = VALID.get_or_init(valid_checkpoint);
        let mutated = jobkit::mutate::mutate(valid, seed);
        let _ = load(&mutated, &format!("fuzz-{seed}"));
    }
}
