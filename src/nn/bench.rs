//! The `smal bench nn` measurement: forward + backward of the paper's MLP against the
//! bare matrix products of the same shapes, in the same run, on one thread.
//!
//! The network is Waterworld's: input 242, two hidden layers of 128 with ReLU, 4 linear outputs
//! (a 2-D action's mean and log-std), batch 250, f32. One call is a forward and a backward pass
//! (parameter and input gradients); its flop count is 6 · batch · Σ in·out (three products per
//! layer, elementwise work not counted). The peak is the same 3 products per layer done by
//! [`crate::nn::matmul`] on preallocated buffers (the MLP's own product helpers, nothing else). Rounds of both alternate and the best round of each is kept.
//! It does not spawn threads or print anything.

use std::fmt;
use std::time::Instant;

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::activation::Activation;
use super::error::{NnError, Result};
use super::init;
use super::matmul::{gemm, gemm_nt, gemm_tn};
use super::mlp::{Mlp, MlpCache};
use super::params::ParamStore;

// one layer's buffers for the bare products: W, X, Y, dW, dX
type LayerBufs = (
    DMatrix<f32>,
    DMatrix<f32>,
    DMatrix<f32>,
    DMatrix<f32>,
    DMatrix<f32>,
);

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// samples per call
    pub batch: usize,
    /// layer widths, input first, output last
    pub widths: Vec<usize>,
    /// total seconds to spend measuring (split between the MLP and the peak)
    pub seconds: f64,
    /// seed for weights and inputs
    pub seed: u64,
    /// reads a global allocation counter, if the binary installed one; used for allocations per call
    pub alloc_counter: Option<fn() -> u64>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            batch: 250,
            widths: vec![242, 128, 128, 4],
            seconds: 2.0,
            seed: 0,
            alloc_counter: None,
        }
    }
}

/// The result of [`run`].
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// layer widths, input first
    pub widths: Vec<usize>,
    /// samples per call
    pub batch: usize,
    /// scalar type
    pub dtype: &'static str,
    /// threads used
    pub threads: usize,
    /// flops of one forward + backward call
    pub flops_per_call: u64,
    /// calls of the MLP measured, over all rounds
    pub calls: u64,
    /// best seconds per MLP forward + backward call
    pub mlp_seconds_per_call: f64,
    /// best seconds per set of bare products
    pub peak_seconds_per_call: f64,
    /// MLP forward + backward rate, GFLOP/s
    pub mlp_gflops: f64,
    /// bare matrix-product rate at the same shapes, GFLOP/s
    pub peak_gflops: f64,
    /// mlp_gflops / peak_gflops
    pub ratio: f64,
    /// heap allocations per MLP call in steady state, when a counter was given
    pub allocations_per_call: Option<f64>,
    /// heap allocations per set of bare products, when a counter was given (0: the backend keeps
    /// its packing buffers per thread)
    pub gemm_allocations_per_call: Option<f64>,
}

impl fmt::Display for BenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "nn: MLP {:?}, batch {}, {}, {} thread",
            self.widths, self.batch, self.dtype, self.threads
        )?;
        writeln!(
            f,
            "  forward+backward  {:8.2} GFLOP/s  ({:.1} µs/call, {} calls)",
            self.mlp_gflops,
            self.mlp_seconds_per_call * 1e6,
            self.calls
        )?;
        writeln!(
            f,
            "  bare gemm (peak)  {:8.2} GFLOP/s  ({:.1} µs/call)",
            self.peak_gflops,
            self.peak_seconds_per_call * 1e6
        )?;
        writeln!(f, "  ratio             {:8.3}", self.ratio)?;
        match self.allocations_per_call {
            Some(a) => write!(
                f,
                "  allocations/call  {a:8.3}  (bare products alone: {:.3})",
                self.gemm_allocations_per_call.unwrap_or(f64::NAN)
            ),
            None => write!(
                f,
                "  allocations/call  not measured (no counting allocator; see tests/nn_alloc.rs)"
            ),
        }
    }
}

/// Runs the benchmark described by `opts`.
pub fn run(opts: &BenchOptions) -> Result<BenchReport> {
    if opts.widths.len() < 2 || opts.batch == 0 || opts.seconds.is_nan() || opts.seconds <= 0.0 {
        return Err(NnError::InvalidArgument {
            what: "bench options".to_string(),
            message: format!(
                "widths {:?}, batch {}, seconds {}",
                opts.widths, opts.batch, opts.seconds
            ),
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut store = ParamStore::<f32>::new();
    let mlp = Mlp::new(
        &mut store,
        "bench",
        &opts.widths,
        Activation::Relu,
        Activation::Identity,
        &mut rng,
    )?;
    let b = opts.batch;
    let x: DMatrix<f32> = init::uniform(mlp.in_dim(), b, -1.0, 1.0, &mut rng);
    let dout: DMatrix<f32> = init::uniform(mlp.out_dim(), b, -1.0, 1.0, &mut rng);
    let mut cache = MlpCache::default();
    // the bare products' buffers, one set per layer
    let bufs: Vec<_> = opts
        .widths
        .windows(2)
        .map(|w| {
            let (i, o) = (w[0], w[1]);
            (
                init::uniform::<f32, _>(o, i, -0.1, 0.1, &mut rng),
                init::uniform::<f32, _>(i, b, -1.0, 1.0, &mut rng),
                DMatrix::<f32>::zeros(o, b),
                DMatrix::<f32>::zeros(o, i),
                DMatrix::<f32>::zeros(i, b),
            )
        })
        .collect();
    let mut bufs = bufs;
    let flops = 6 * b as u64 * mlp.macs_per_sample() as u64;

    let mlp_call = |store: &mut ParamStore<f32>, cache: &mut MlpCache<f32>| -> Result<()> {
        mlp.forward(store, &x, cache)?;
        mlp.backward(store, cache, &dout)?;
        Ok(())
    };
    let peak_call = |bufs: &mut Vec<LayerBufs>| {
        for (w, xin, y, dw, dx) in bufs.iter_mut() {
            gemm(y, 1.0, w, xin, 0.0);
            gemm_nt(dw, 1.0, y, xin, 1.0);
            gemm_tn(dx, 1.0, w, y, 0.0);
        }
    };
    // warm up both and size the rounds to about 20 ms
    mlp_call(&mut store, &mut cache)?;
    peak_call(&mut bufs);
    let t0 = Instant::now();
    mlp_call(&mut store, &mut cache)?;
    let one = t0.elapsed().as_secs_f64().max(1e-7);
    let per_round = ((0.02 / one) as u64).max(1);
    let rounds = ((opts.seconds / 2.0 / 0.02) as u64).max(3);

    let mut best_mlp = f64::INFINITY;
    let mut best_peak = f64::INFINITY;
    let mut calls = 0u64;
    let mut allocs = 0u64;
    let mut gemm_allocs = 0u64;
    for _ in 0..rounds {
        // the MLP round, counting allocations if we can
        let a0 = opts.alloc_counter.map(|c| c());
        let t = Instant::now();
        for _ in 0..per_round {
            mlp_call(&mut store, &mut cache)?;
        }
        let dt = t.elapsed().as_secs_f64() / per_round as f64;
        if let (Some(c), Some(a0)) = (opts.alloc_counter, a0) {
            allocs += c() - a0;
        }
        calls += per_round;
        best_mlp = best_mlp.min(dt);
        // the same products, bare
        let a0 = opts.alloc_counter.map(|c| c());
        let t = Instant::now();
        for _ in 0..per_round {
            peak_call(&mut bufs);
        }
        if let (Some(c), Some(a0)) = (opts.alloc_counter, a0) {
            gemm_allocs += c() - a0;
        }
        best_peak = best_peak.min(t.elapsed().as_secs_f64() / per_round as f64);
    }
    let mlp_gflops = flops as f64 / best_mlp / 1e9;
    let peak_gflops = flops as f64 / best_peak / 1e9;
    Ok(BenchReport {
        widths: opts.widths.clone(),
        batch: b,
        dtype: "f32",
        threads: 1,
        flops_per_call: flops,
        calls,
        mlp_seconds_per_call: best_mlp,
        peak_seconds_per_call: best_peak,
        mlp_gflops,
        peak_gflops,
        ratio: mlp_gflops / peak_gflops,
        allocations_per_call: opts.alloc_counter.map(|_| allocs as f64 / calls as f64),
        gemm_allocations_per_call: opts
            .alloc_counter
            .map(|_| gemm_allocs as f64 / calls as f64),
    })
}
