//! A counting global allocator proves that MLP forward + backward and an Adam step allocate
//! nothing in steady state: every buffer is reused, and the product backend (`nn::matmul`, faer)
//! keeps its packing buffers per thread.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use smal::nn::{bench, init, Activation, Adam, Mlp, MlpCache, ParamStore};

// counts every allocation of the calling thread (tests run in parallel), then defers to the
// system allocator
struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

fn bump() {
    // try_with: the slot may be gone while a thread shuts down
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocs() -> u64 {
    ALLOCS.with(|c| c.get())
}

#[test]
fn mlp_steady_state_and_adam_allocate_nothing() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut store = ParamStore::<f32>::new();
    let mlp = Mlp::new(
        &mut store,
        "pi",
        &[242, 128, 128, 4],
        Activation::Relu,
        Activation::Tanh,
        &mut rng,
    )
    .unwrap();
    let x: DMatrix<f32> = init::uniform(242, 250, -1.0, 1.0, &mut rng);
    let dout: DMatrix<f32> = init::uniform(4, 250, -1.0, 1.0, &mut rng);
    let mut cache = MlpCache::default();
    let mut adam = Adam::new(1e-3);
    // the first call sizes every buffer (and the thread's packing buffers)
    mlp.forward(&store, &x, &mut cache).unwrap();
    mlp.backward(&mut store, &mut cache, &dout).unwrap();
    adam.step(&mut store).unwrap();
    let before = allocs();
    for _ in 0..20 {
        store.zero_grad();
        mlp.forward(&store, &x, &mut cache).unwrap();
        mlp.backward(&mut store, &mut cache, &dout).unwrap();
    }
    let n = allocs() - before;
    assert_eq!(n, 0, "{n} allocations in 20 steady-state calls");
    let before = allocs();
    for _ in 0..5 {
        adam.step(&mut store).unwrap();
    }
    assert_eq!(allocs() - before, 0);
    // the fused step (MADDPG's) too, given its scales
    let mut target = store.clone();
    let scales = vec![0.5f32; store.len()];
    adam.step_fused(&mut store, &scales, &mut target, 0.01)
        .unwrap();
    let before = allocs();
    for _ in 0..5 {
        adam.step_fused(&mut store, &scales, &mut target, 0.01)
            .unwrap();
    }
    assert_eq!(allocs() - before, 0, "step_fused");
    // a thin batch (the rollout's one column per agent), after its own first call, is steady too
    for cols in [4, 1] {
        let x2 = x.columns(0, cols).into_owned();
        let d2 = dout.columns(0, cols).into_owned();
        mlp.forward(&store, &x2, &mut cache).unwrap();
        mlp.backward(&mut store, &mut cache, &d2).unwrap();
        let before = allocs();
        mlp.forward(&store, &x2, &mut cache).unwrap();
        mlp.backward(&mut store, &mut cache, &d2).unwrap();
        assert_eq!(allocs() - before, 0, "batch {cols}");
    }
}

#[test]
fn bench_reports_no_allocation_per_call() {
    let opts = bench::BenchOptions {
        seconds: 0.5,
        alloc_counter: Some(allocs),
        ..Default::default()
    };
    let report = bench::run(&opts).unwrap();
    println!("{report}");
    println!("{}", serde_json::to_string(&report).unwrap());
    assert_eq!(report.allocations_per_call, Some(0.0));
    assert_eq!(report.gemm_allocations_per_call, Some(0.0));
    assert!(report.mlp_gflops > 0.0 && report.peak_gflops > 0.0);
}
