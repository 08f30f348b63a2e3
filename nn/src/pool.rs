//! Two-way fork-join on one persistent helper thread that spins between jobs, so handing half a
//! product to the other core costs microseconds, not the 50-100 µs of waking a sleeping pool
//! thread on a small VM (measured in the book's "Performance" chapter).
//!
//! [`join`] runs `a` on the calling thread and `b` on the helper, and returns when both are
//! done. The helper exists only while [`crate::set_threads`] is above 1; it spins for
//! [`SPIN_BEFORE_PARK`] after each job, then parks until the next one. When the helper is
//! taken (another thread is inside a `join`, or a `join` is nested) `b` simply runs after `a`
//! on the calling thread, so two callers never oversubscribe the cores and nothing deadlocks.
//! A panic in `b` is resumed on the calling thread.

// The helper runs a closure that borrows the caller's stack; the caller does not return from
// `join` until the helper has finished with it. That lifetime erasure is the one unsafe step
// (`JobRef::new`), the same contract as `std::thread::scope`.
#![allow(unsafe_code)]

use std::any::Any;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Condvar, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// How long the helper spins for the next job before it parks.
pub const SPIN_BEFORE_PARK: Duration = Duration::from_millis(2);

/// A type-erased pointer to the caller's job. Only dereferenced between the post and the
/// completion of one `join`, while the caller waits.
#[derive(Clone, Copy)]
struct JobRef(*mut (dyn FnMut() + Send + 'static));

// SAFETY: the pointee is `Send`; the pointer is only used while the owning `join` waits.
unsafe impl Send for JobRef {}

impl JobRef {
    fn new<'a>(job: &'a mut (dyn FnMut() + Send + 'a)) -> Self {
        let ptr: *mut (dyn FnMut() + Send + 'a) = job;
        // SAFETY: only the lifetime changes; `join` outlives every use (it waits for `done`).
        JobRef(unsafe {
            std::mem::transmute::<*mut (dyn FnMut() + Send + 'a), *mut (dyn FnMut() + Send)>(ptr)
        })
    }
}

struct Helper {
    /// Taken by the thread inside a `join`.
    claimed: AtomicBool,
    /// Incremented for every posted job.
    posted: AtomicU64,
    /// The last job number the helper finished.
    done: AtomicU64,
    job: Mutex<Option<JobRef>>,
    panic: Mutex<Option<Box<dyn Any + Send>>>,
    parked: Mutex<bool>,
    wake: Condvar,
}

static HELPER: OnceLock<&'static Helper> = OnceLock::new();

fn helper() -> &'static Helper {
    HELPER.get_or_init(|| {
        let h: &'static Helper = Box::leak(Box::new(Helper {
            claimed: AtomicBool::new(false),
            posted: AtomicU64::new(0),
            done: AtomicU64::new(0),
            job: Mutex::new(None),
            panic: Mutex::new(None),
            parked: Mutex::new(false),
            wake: Condvar::new(),
        }));
        std::thread::Builder::new()
            .name("nn-helper".into())
            .spawn(move || h.serve())
            .expect("spawning the nn helper thread");
        h
    })
}

impl Helper {
    fn serve(&self) {
        let mut seen = 0u64;
        loop {
            let start = Instant::now();
            let mut spins = 0u32;
            while self.posted.load(Ordering::Acquire) == seen {
                std::hint::spin_loop();
                spins = spins.wrapping_add(1);
                if spins.is_multiple_of(256) && start.elapsed() > SPIN_BEFORE_PARK {
                    let mut parked = self.parked.lock().unwrap_or_else(|e| e.into_inner());
                    *parked = true;
                    while self.posted.load(Ordering::Acquire) == seen {
                        parked = self.wake.wait(parked).unwrap_or_else(|e| e.into_inner());
                    }
                    *parked = false;
                }
            }
            seen = self.posted.load(Ordering::Acquire);
            let job = self.job.lock().unwrap_or_else(|e| e.into_inner()).take();
            if let Some(JobRef(ptr)) = job {
                // SAFETY: the poster waits for `done == seen` before its closure goes out of scope.
                let run = AssertUnwindSafe(|| unsafe { (*ptr)() });
                if let Err(p) = catch_unwind(run) {
                    *self.panic.lock().unwrap_or_else(|e| e.into_inner()) = Some(p);
                }
            }
            self.done.store(seen, Ordering::Release);
        }
    }

    fn post(&self, job: JobRef) -> u64 {
        *self.job.lock().unwrap_or_else(|e| e.into_inner()) = Some(job);
        let ticket = self.posted.fetch_add(1, Ordering::AcqRel) + 1;
        let parked = self.parked.lock().unwrap_or_else(|e| e.into_inner());
        if *parked {
            self.wake.notify_one();
        }
        drop(parked);
        ticket
    }

    fn wait(&self, ticket: u64) {
        let mut spins = 0u32;
        while self.done.load(Ordering::Acquire) < ticket {
            std::hint::spin_loop();
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(4096) {
                std::thread::yield_now();
            }
        }
    }
}

/// Runs `a` here and `b` on the helper thread (or after `a` here when [`crate::threads`] is 1
/// or the helper is busy), returning when both have finished.
pub fn join<A: FnOnce() + Send, B: FnOnce() + Send>(a: A, b: B) {
    if crate::threads() < 2 {
        a();
        b();
        return;
    }
    let h = helper();
    if h.claimed.compare_exchange(false, true, Ordering::Acquire, Ordering::Relaxed).is_err() {
        a();
        b();
        return;
    }
    let mut b = Some(b);
    let mut run_b = || {
        if let Some(b) = b.take() {
            b();
        }
    };
    let ticket = h.post(JobRef::new(&mut run_b));
    let a_result = catch_unwind(AssertUnwindSafe(a));
    h.wait(ticket);
    let b_panic = h.panic.lock().unwrap_or_else(|e| e.into_inner()).take();
    h.claimed.store(false, Ordering::Release);
    if let Err(p) = a_result {
        resume_unwind(p);
    }
    if let Some(p) = b_panic {
        resume_unwind(p);
    }
}

/// Elementwise passes over fewer elements than this are not split.
pub const MIN_SPLIT_ELEMS: usize = 1 << 14;

/// Where a pass over `len` elements splits in two (a multiple of `unit`, e.g. a row width),
/// or `None` when it runs whole: one thread, or too little work.
pub fn split_at(len: usize, unit: usize) -> Option<usize> {
    let unit = unit.max(1);
    let units = len / unit;
    (crate::threads() > 1 && len >= MIN_SPLIT_ELEMS && units >= 2).then_some(units / 2 * unit)
}

/// Where the columns of a reduction over `len` elements of `width`-wide rows split in two
/// (each half sums its columns over every row, in row order), or `None` when it runs whole.
pub fn column_split(len: usize, width: usize) -> Option<usize> {
    (width >= 32 && split_at(len, 1).is_some()).then_some(width / 2)
}

/// `f(out, a)` over the whole slices, as two halves on two threads when worth it (`f` must be
/// elementwise, so the split changes nothing).
pub fn map2(out: &mut [f32], a: &[f32], f: impl Fn(&mut [f32], &[f32]) + Sync) {
    match split_at(out.len(), 16) {
        Some(mid) => {
            let ((o0, o1), (a0, a1)) = (out.split_at_mut(mid), a.split_at(mid));
            join(|| f(o0, a0), || f(o1, a1));
        }
        None => f(out, a),
    }
}

/// `f(out, a, b)` over the whole slices, split like [`map2`].
pub fn map3(out: &mut [f32], a: &[f32], b: &[f32], f: impl Fn(&mut [f32], &[f32], &[f32]) + Sync) {
    match split_at(out.len(), 16) {
        Some(mid) => {
            let ((o0, o1), (a0, a1), (b0, b1)) = (out.split_at_mut(mid), a.split_at(mid), b.split_at(mid));
            join(|| f(o0, a0, b0), || f(o1, a1, b1));
        }
        None => f(out, a, b),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    #[test]
    fn both_halves_run_and_borrow_the_callers_data() {
        crate::set_threads(2);
        let mut left = vec![0u32; 1000];
        let mut right = vec![0u32; 1000];
        for round in 0..200u32 {
            join(
                || left.iter_mut().for_each(|v| *v += round),
                || right.iter_mut().for_each(|v| *v += 2 * round),
            );
        }
        let total: u32 = (0..200).sum();
        assert!(left.iter().all(|&v| v == total));
        assert!(right.iter().all(|&v| v == 2 * total));
    }

    #[test]
    fn nested_and_concurrent_joins_fall_back_to_one_thread() {
        crate::set_threads(2);
        let count = AtomicUsize::new(0);
        let bump = || {
            count.fetch_add(1, Ordering::Relaxed);
        };
        std::thread::scope(|s| {
            for _ in 0..3 {
                s.spawn(|| {
                    for _ in 0..100 {
                        join(|| join(bump, bump), bump);
                    }
                });
            }
        });
        assert_eq!(count.load(Ordering::Relaxed), 900);
    }

    #[test]
    fn split_points_fall_on_units_and_only_for_enough_work() {
        crate::set_threads(2);
        assert_eq!(split_at(MIN_SPLIT_ELEMS, 256), Some(MIN_SPLIT_ELEMS / 2));
        assert_eq!(split_at(MIN_SPLIT_ELEMS - 1, 1), None);
        assert_eq!(split_at(3 * 10_000, 10_000), Some(10_000));
        assert_eq!(split_at(MIN_SPLIT_ELEMS, MIN_SPLIT_ELEMS), None, "one row cannot split");
        let a: Vec<f32> = (0..40_000).map(|i| i as f32).collect();
        let mut out = vec![0.0; a.len()];
        map3(&mut out, &a, &a, |o, x, y| {
            o.iter_mut().zip(x.iter().zip(y)).for_each(|(o, (x, y))| *o = x * y)
        });
        assert!(out.iter().zip(&a).all(|(o, x)| *o == x * x));
    }

    #[test]
    fn a_panic_on_the_helper_reaches_the_caller() {
        crate::set_threads(2);
        let r = catch_unwind(|| join(|| (), || panic!("helper half failed")));
        assert!(r.is_err());
        let mut x = 0;
        join(|| x += 1, || ());
        assert_eq!(x, 1, "the helper still serves after a panic");
    }
}
