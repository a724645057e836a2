//! Neural-network core on nalgebra: layers, graph layers, distributions and optimisers, each
//! backward pass written by hand and checked against finite differences.
//!
//! Layout: a batch is a matrix with one sample per column, shape (features, batch); layers keep
//! [`ParamId`]s into a [`ParamStore`] that holds every tensor and its gradient. Everything is
//! generic over [`Scalar`] (`f32` to train, `f64` for gradient checks). This module does not
//! define losses or learners; those are built from these parts elsewhere.
//!
//! | module | what it holds |
//! |---|---|
//! | [`scalar`], [`error`], [`params`], [`init`] | the scalar trait, [`NnError`], the named store, initialisers |
//! | [`matmul`], [`simd`] | every matrix product (in place, transposes as views, no allocation); element-wise loops at full vector width |
//! | [`linear`], [`activation`], [`mlp`], [`lstm`] | dense layers and the LSTM, forward and backward |
//! | [`graph`] | Chebyshev, exact spectral and mean-aggregation graph layers for ψ |
//! | [`dist`] | Gaussian, tanh squashing, the tanh-Gaussian policy, Bernoulli, hard-concrete gate |
//! | [`optim`], [`flat`] | Adam, RMSprop, clipping; flat vectors, CG, Fisher-vector product |
//! | [`checkpoint`] | safetensors save and load of parameters and optimiser state |
//! | [`gradcheck`], [`bench`](mod@bench) | finite-difference helpers; the `smal bench nn` measurement |

pub mod activation;
pub mod bench;
pub mod checkpoint;
pub mod dist;
pub mod error;
pub mod flat;
pub mod gradcheck;
pub mod graph;
pub mod init;
pub mod linear;
pub mod lstm;
pub mod matmul;
pub mod mlp;
pub mod optim;
pub mod params;
pub mod scalar;
pub mod simd;

pub use activation::Activation;
pub use error::{NnError, Result};
pub use linear::{Linear, LinearCache};
pub use mlp::{Mlp, MlpCache};
pub use optim::{Adam, RmsProp};
pub use params::{ParamId, ParamStore};
pub use scalar::Scalar;
