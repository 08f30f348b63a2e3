//! Latency of one projection for n in {1, 2, 4, 8} action dims and K in {1, 2, 4} constraints,
//! beside Clarabel on the same instance, and of the cost model's forward pass.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use safety_layer::projection::{project, project_clarabel, Polytope};

/// Constraints with positive rows and b = 0.2: x = 0 is feasible, x0 = 0.9 * 1 is not.
fn instance(n: usize, k: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let g: Vec<f64> = (0..n * k).map(|i| 0.2 + 0.8 * ((i as f64 * 0.618).fract())).collect();
    (g, vec![0.2; k], vec![0.9; n])
}

fn benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("projection");
    for k in [1usize, 2, 4] {
        for n in [1usize, 2, 4, 8] {
            let (g, b, x0) = instance(n, k);
            let (lo, hi) = (vec![-1.0; n], vec![1.0; n]);
            let p = Polytope { g: &g, b: &b, lo: &lo, hi: &hi };
            let ours = project(&x0, &p);
            let reference = project_clarabel(&x0, &p).expect("feasible instance");
            assert!(ours.x.iter().zip(&reference.x).all(|(a, r)| (a - r).abs() < 1e-6));
            let id = format!("K{k} n{n}");
            group.bench_with_input(BenchmarkId::new("exact", &id), &(), |bch, _| {
                bch.iter(|| project(&x0, &p))
            });
            group.bench_with_input(BenchmarkId::new("clarabel", &id), &(), |bch, _| {
                bch.iter(|| project_clarabel(&x0, &p))
            });
        }
    }
    group.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
