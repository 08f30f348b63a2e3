//! HDF5 and NPZ round trips, and every validation error on load.

use datasets::{hdf5, npz, Dataset, Error};
use hdf5_pure::FileBuilder;

use crate::{random_dataset, temp_dir};

#[test]
fn hdf5_round_trip_is_exact() {
    let dir = temp_dir("h5-round");
    let d = random_dataset(1000, 7, 2, 1);
    let path = dir.join("d.hdf5");
    datasets::save(&d, &path).unwrap();
    assert_eq!(datasets::load(&path).unwrap(), d);
}

#[test]
fn npz_round_trip_is_exact() {
    let dir = temp_dir("npz-round");
    let d = random_dataset(500, 8, 2, 2);
    let path = dir.join("d.npz");
    datasets::save(&d, &path).unwrap();
    assert_eq!(datasets::load(&path).unwrap(), d);
}

#[test]
fn writes_are_atomic_and_leave_no_temporary_files() {
    let dir = temp_dir("atomic");
    let path = dir.join("d.hdf5");
    datasets::save(&random_dataset(50, 3, 1, 3), &path).unwrap();
    let second = random_dataset(60, 3, 1, 4);
    datasets::save(&second, &path).unwrap();
    assert_eq!(datasets::load(&path).unwrap(), second);
    let names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 1, "{names:?}");
    // A failed write (missing directory) reports the path and creates nothing.
    let bad = dir.join("missing").join("d.hdf5");
    let e = datasets::save(&second, &bad).unwrap_err();
    assert!(matches!(e, Error::Io { .. }) && e.to_string().contains("missing"), "{e}");
}

/// A float array to write: key, shape, data.
type FloatKey = (&'static str, Vec<u64>, Vec<f32>);
/// A flag array to write: key, data.
type FlagKey = (&'static str, Vec<u8>);

/// Writes an HDF5 file with the given (key, shape, data) float arrays and bool flags.
fn write_h5(floats: &[FloatKey], flags: &[FlagKey]) -> Vec<u8> {
    let mut b = FileBuilder::new();
    for (key, shape, data) in floats {
        b.create_dataset(key).with_f32_data(data).with_shape(shape);
    }
    for (key, data) in flags {
        b.create_dataset(key).with_u8_data(data).with_shape(&[data.len() as u64]);
    }
    b.finish().unwrap()
}

/// The seven keys of an n-row file with obs width 3 and action width 1, with overrides.
fn keys(n: usize) -> (Vec<FloatKey>, Vec<FlagKey>) {
    let n64 = n as u64;
    let floats = vec![
        ("observations", vec![n64, 3], vec![0.5; n * 3]),
        ("next_observations", vec![n64, 3], vec![0.5; n * 3]),
        ("actions", vec![n64, 1], vec![0.1; n]),
        ("rewards", vec![n64], vec![1.0; n]),
        ("costs", vec![n64], vec![0.0; n]),
    ];
    let flags = vec![("terminals", vec![0; n]), ("timeouts", vec![1; n])];
    (floats, flags)
}

fn load_h5(bytes: Vec<u8>) -> Result<Dataset, Error> {
    hdf5::from_bytes(bytes, "test.hdf5")
}

#[test]
fn hdf5_integer_flags_and_column_vectors_load() {
    let (mut floats, flags) = keys(4);
    floats[3] = ("rewards", vec![4, 1], vec![2.0; 4]);
    let d = load_h5(write_h5(&floats, &flags)).unwrap();
    assert_eq!(d.rewards(), &[2.0; 4]);
    assert_eq!(d.episodes().len(), 4);
}

#[test]
fn missing_key_is_named() {
    let (mut floats, flags) = keys(4);
    floats.retain(|(k, _, _)| *k != "costs");
    let e = load_h5(write_h5(&floats, &flags)).unwrap_err();
    assert!(matches!(&e, Error::MissingKey { key, .. } if key == "costs"), "{e}");
    assert!(e.to_string().contains("\"costs\""));
}

#[test]
fn ragged_lengths_are_named() {
    let (mut floats, flags) = keys(4);
    floats[2] = ("actions", vec![3, 1], vec![0.1; 3]);
    let e = load_h5(write_h5(&floats, &flags)).unwrap_err();
    assert!(matches!(&e, Error::RaggedLength { key, expected: 4, found: 3 } if key == "actions"), "{e}");
    let (floats, mut flags) = keys(4);
    flags[1] = ("timeouts", vec![0; 5]);
    let e = load_h5(write_h5(&floats, &flags)).unwrap_err();
    assert!(matches!(&e, Error::RaggedLength { key, expected: 4, found: 5 } if key == "timeouts"), "{e}");
}

#[test]
fn bad_shapes_are_named() {
    let (mut floats, flags) = keys(4);
    floats[0] = ("observations", vec![12], vec![0.5; 12]);
    let e = load_h5(write_h5(&floats, &flags)).unwrap_err();
    assert!(
        matches!(&e, Error::BadShape { key, found, .. } if key == "observations" && found == &[12]),
        "{e}"
    );
    let (mut floats, flags) = keys(4);
    floats[1] = ("next_observations", vec![4, 2], vec![0.5; 8]);
    let e = load_h5(write_h5(&floats, &flags)).unwrap_err();
    assert!(matches!(&e, Error::BadShape { key, .. } if key == "next_observations"), "{e}");
    let (mut floats, flags) = keys(4);
    floats[4] = ("costs", vec![2, 2], vec![0.0; 4]);
    let e = load_h5(write_h5(&floats, &flags)).unwrap_err();
    assert!(matches!(&e, Error::BadShape { key, found, .. } if key == "costs" && found == &[2, 2]), "{e}");
}

#[test]
fn wrong_observation_dimension_for_the_env() {
    let dir = temp_dir("obsdim");
    let path = dir.join("d.hdf5");
    std::fs::write(&path, {
        let (floats, flags) = keys(4);
        write_h5(&floats, &flags)
    })
    .unwrap();
    let env = envs::make("BallRun").unwrap();
    let e = datasets::load_for(&path, env.spec()).unwrap_err();
    assert!(matches!(&e, Error::ObsDim { expected: 7, found: 3, .. }), "{e}");
    assert!(e.to_string().contains("BallRun"), "{e}");
}

#[test]
fn non_finite_values_are_located() {
    let (mut floats, flags) = keys(4);
    floats[3].2[2] = f32::INFINITY;
    let e = load_h5(write_h5(&floats, &flags)).unwrap_err();
    assert!(matches!(&e, Error::NonFinite { key, row: 2, .. } if key == "rewards"), "{e}");
    let (mut floats, flags) = keys(4);
    floats[0].2[7] = f32::NAN;
    let e = load_h5(write_h5(&floats, &flags)).unwrap_err();
    assert!(matches!(&e, Error::NonFinite { key, row: 2, .. } if key == "observations"), "{e}");
}

#[test]
fn empty_datasets_and_files_are_distinct_errors() {
    let (floats, flags) = keys(0);
    let e = load_h5(write_h5(&floats, &flags)).unwrap_err();
    assert!(matches!(e, Error::Empty(_)), "{e}");
    let e = load_h5(Vec::new()).unwrap_err();
    assert!(matches!(&e, Error::Corrupt { message, .. } if message.contains("0 bytes")), "{e}");
    let e = npz::from_bytes(Vec::new(), "x.npz").unwrap_err();
    assert!(matches!(&e, Error::Corrupt { format: "NPZ", .. }), "{e}");
}

#[test]
fn truncated_and_corrupt_files_never_panic() {
    let full = hdf5::to_bytes(&random_dataset(3000, 7, 2, 5)).unwrap();
    for cut in [8, 100, full.len() / 3, full.len() / 2, full.len() - 10] {
        let e = load_h5(full[..cut].to_vec()).unwrap_err();
        assert!(matches!(e, Error::Corrupt { .. } | Error::MissingKey { .. }), "cut at {cut}: {e}");
    }
    let e = load_h5(b"this is not an HDF5 file at all".to_vec()).unwrap_err();
    assert!(matches!(e, Error::Corrupt { format: "HDF5", .. }), "{e}");
    let zipped = npz::to_bytes(&random_dataset(300, 4, 2, 6)).unwrap();
    for cut in [10, zipped.len() / 2, zipped.len() - 5] {
        let e = npz::from_bytes(zipped[..cut].to_vec(), "x.npz").unwrap_err();
        assert!(matches!(e, Error::Corrupt { .. } | Error::MissingKey { .. }), "npz cut at {cut}: {e}");
    }
}

#[test]
fn unknown_extension_is_refused() {
    let e = datasets::load("data.csv").unwrap_err();
    assert!(e.to_string().contains(".hdf5"), "{e}");
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
    /// The readers' fuzz target: mutated HDF5 and NPZ files load or fail with an error, never
    /// a panic, and a file that loads is a valid dataset.
    #[test]
    fn mutated_files_are_errors_or_datasets(seed in 0u64..u64::MAX) {
        use std::sync::OnceLock;
        static VALID: OnceLock<(Vec<u8>, Vec<u8>)> = OnceLock::new();
        let (h5, zipped) = VALID.get_or_init(|| {
            let d = random_dataset(200, 4, 2, 9);
            (hdf5::to_bytes(&d).unwrap(), npz::to_bytes(&d).unwrap())
        });
        for (bytes, read) in [
            (h5, hdf5::from_bytes as fn(Vec<u8>, &str) -> datasets::Result<Dataset>),
            (zipped, npz::from_bytes),
        ] {
            if let Ok(d) = read(jobkit::mutate::mutate(bytes, seed), "fuzz") {
                proptest::prop_assert!(d.observations().iter().all(|v| v.is_finite()));
                proptest::prop_assert_eq!(d.observations().len(), d.len() * d.obs_dim());
            }
        }
    }
}
