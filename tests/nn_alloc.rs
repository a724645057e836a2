//! A counting global allocator proves that MLP forward + backward allocates nothing of its own in
//! steady state.
//!
//! nalgebra's `gemm` hands large products to matrixmultiply, which allocates its packing buffer
//! on every call (matrixmultiply 0.3 `make_packing_buffer`); no safe API avoids that. So the
//! tests count the allocations of the bare products of the same shapes, done the same way, and
//! require the MLP to allocate exactly that many: every buffer of ours is reused.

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
fn mlp_steady_state_allocates_only_inside_matrixmultiply_and_adam_nothing() {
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
    // the first call sizes every buffer
    mlp.forward(&store, &x, &mut cache).unwrap();
    mlp.backward(&mut store, &mut cache, &dout).unwrap();
    adam.step(&mut store).unwrap();
    // the bare products of one call: per layer W·X, dY·Xᵀ, Wᵀ·dY, each allocating inside
    // matrixmultiply only when every dimension exceeds nalgebra's small-matrix threshold of 5
    let gemm_path = |a: usize, b: usize, c: usize| usize::from(a > 5 && b > 5 && c > 5);
    let per_call: u64 = [(242, 128), (128, 128), (128, 4)]
        .iter()
        .map(|&(i, o)| (gemm_path(o, i, 250) + gemm_path(o, 250, i) + gemm_path(i, o, 250)) as u64)
        .sum();
    assert_eq!(per_call, 6);
    // steady state: nothing beyond matrixmultiply's packing buffers
    let before = allocs();
    for _ in 0..20 {
        store.zero_grad();
        mlp.forward(&store, &x, &mut cache).unwrap();
        mlp.backward(&mut store, &mut cache, &dout).unwrap();
    }
    let n = allocs() - before;
    assert_eq!(
        n,
        20 * per_call,
        "{n} allocations in 20 steady-state calls, expected {}",
        20 * per_call
    );
    // the optimiser step allocates nothing at all
    let before = allocs();
    for _ in 0..5 {
        adam.step(&mut store).unwrap();
    }
    assert_eq!(allocs() - before, 0);
    // and a smaller batch, after its own first call, is steady too
    let x2 = x.columns(0, 7).into_owned();
    let d2 = dout.columns(0, 7).into_owned();
    mlp.forward(&store, &x2, &mut cache).unwrap();
    mlp.backward(&mut store, &mut cache, &d2).unwrap();
    // batch 7 (> 5): the same six products take the matrixmultiply path
    let before = allocs();
    mlp.forward(&store, &x2, &mut cache).unwrap();
    mlp.backward(&mut store, &mut cache, &d2).unwrap();
    assert_eq!(allocs() - before, 6);
}

#[test]
fn bench_mlp_allocates_no_more_than_the_bare_products() {
    let opts = bench::BenchOptions {
        seconds: 0.5,
        alloc_counter: Some(allocs),
        ..Default::default()
    };
    let report = bench::run(&opts).unwrap();
    println!("{report}");
    println!("{}", serde_json::to_string(&report).unwrap());
    assert_eq!(
        report.allocations_per_call,
        report.gemm_allocations_per_call
    );
    assert_eq!(report.allocations_per_call, Some(6.0));
    assert!(report.mlp_gflops > 0.0 && report.peak_gflops > 0.0);
}
