//! A training step allocates nothing after warm-up: forward, backward, Adam, Polyak, on an MLP
//! an ensemble and a transformer block, counted by a wrapping global allocator.
//!
//! Built without libtest (`harness = false`): the counter sees every thread of the process, and
//! libtest's main thread allocates its channel context the first time it waits for a result,
//! which under load can fall inside a counted step (seen on CI: 4 allocations of 96 bytes, none
//! of them ours). Here the only threads are this one and `nn`'s helper.
#![allow(unsafe_code)] // a GlobalAlloc wrapper is the only way to count allocations

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use nn::{loss, optim::Adam, BlockConfig, Ensemble, Mlp, Module, TransformerBlock};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: delegates to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn main() {
    // Small (nothing splits), then large enough on two threads that products, elementwise
    // passes and Adam run as halves on the helper thread.
    steps_allocate_nothing(64, 64, 1);
    steps_allocate_nothing(512, 256, 2);
    println!("training steps allocate nothing after warm-up: ok");
}

fn steps_allocate_nothing(batch: usize, hidden: usize, threads: usize) {
    nn::set_threads(threads);
    let (inp, out) = (12, 6);
    let mut net = Mlp::fb_style(inp, hidden, 2, out, 0);
    let mut target = net.clone();
    let mut ens = Ensemble::new(2, 1, |s| Mlp::fb_style(inp, 32, 2, out, s));
    let mut adam = Adam::new(1e-3);
    let mut adam_ens = Adam::new(1e-3);
    let x: Vec<f32> = (0..batch * inp).map(|i| (i as f32 * 0.1).sin()).collect();
    let t: Vec<f32> = vec![0.1; batch * out];
    let mut dy = vec![0.0f32; batch * out];
    let mut dy_ens = vec![0.0f32; 2 * batch * out];
    let t_ens = vec![0.1; 2 * batch * out];
    // A transformer block with dropout on: sequences of 8 rows of width 16.
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(0);
    let c = BlockConfig { dim: 16, heads: 4, attention_dropout: 0.1, residual_dropout: 0.1 };
    let mut blk = TransformerBlock::new("b", c, 0, &mut rng).unwrap();
    let (seqs, rows) = (batch / 8, 8);
    let xb: Vec<f32> = (0..seqs * rows * 16).map(|i| (i as f32 * 0.3).cos()).collect();
    let (mut yb, mut dxb) = (vec![0.0f32; xb.len()], vec![0.0f32; xb.len()]);
    let mut adam_blk = Adam::adamw(1e-3);

    let mut step = |count: bool| {
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        net.zero_grad();
        let y = net.forward(&x, batch).unwrap();
        dy.fill(0.0);
        loss::mse(y, &t, 1.0, &mut dy);
        net.backward(&dy).unwrap();
        adam.step_module(&mut net);
        target.polyak_from(&net, 0.01);

        ens.zero_grad();
        let y = ens.forward_shared(&x, batch).unwrap();
        dy_ens.fill(0.0);
        loss::mse(y, &t_ens, 1.0, &mut dy_ens);
        ens.backward_shared(&dy_ens).unwrap();
        adam_ens.step_module(&mut ens);

        blk.zero_grad();
        blk.forward(&xb, &mut yb, seqs, rows).unwrap();
        blk.backward(&xb, &xb, &mut dxb).unwrap();
        adam_blk.step_module(&mut blk);
        let after = ALLOCATIONS.load(Ordering::Relaxed);
        if count {
            assert_eq!(after - before, 0, "allocations in one training step after warm-up");
        }
    };
    step(false);
    step(false);
    for _ in 0..5 {
        step(true);
    }
}
