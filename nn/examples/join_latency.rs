//! Round-trip time of one `nn::pool::join` with empty halves, and of a split 512 x 41 x 256
//! product beside the one-thread product: `cargo run --release -p nn --example join_latency`.

use std::time::Instant;

fn median_us(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

fn main() {
    nn::set_threads(2);
    let empty = median_us(20_000, || nn::pool::join(|| (), || ()));
    println!("empty join (helper spinning): {empty:.2} µs");
    for (m, k, n) in [(512, 41, 256), (512, 256, 256), (512, 512, 256), (512, 256, 32)] {
        let a = vec![0.5f32; m * k];
        let b = vec![0.25f32; n * k];
        let mut c = vec![0.0f32; m * n];
        let mut time = |threads| {
            nn::set_threads(threads);
            median_us(2000, || nn::matmul::a_bt(&mut c, &a, &b, m, k, n, false))
        };
        let (one, two) = (time(1), time(2));
        println!("{m} x {k} x {n}: 1 thread {one:.1} µs, 2 threads {two:.1} µs ({:.2}x)", one / two);
    }
    nn::set_threads(1);
    for (m, k, n) in [(1, 256, 256), (1, 512, 256), (1, 9, 256), (1, 256, 32), (4, 256, 256), (9, 256, 256)] {
        let a = vec![0.5f32; m * k];
        let b = vec![0.25f32; n * k];
        let mut c = vec![0.0f32; m * n];
        let t = median_us(20_000, || nn::matmul::a_bt(&mut c, &a, &b, m, k, n, false));
        let mut c2 = vec![0.0f32; m * n];
        let d = median_us(20_000, || {
            for (ci, ai) in c2.chunks_exact_mut(n).zip(a.chunks_exact(k)) {
                for (o, bj) in ci.iter_mut().zip(b.chunks_exact(k)) {
                    *o = nn::activation::sum_zip(ai, bj, |x, y| x * y);
                }
            }
        });
        println!("{m} x {k} x {n} a b^T: faer {t:.2} µs, row dots {d:.2} µs");
    }
}
