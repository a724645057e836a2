//! Checkpoints in safetensors: parameters, optimiser state and one JSON metadata entry.
//!
//! A file holds `param.{name}` for every tensor of a [`ParamStore`] (shape [rows, cols],
//! row-major as safetensors requires), the optimiser's state tensors (`adam.m.{name}`,
//! `adam.v.{name}`, and its step counter `adam.t` as a U64 tensor of shape `[1]`), and exactly one
//! metadata key, `"config"`, whose value is the JSON of [`CheckpointMeta`] (config, step, RNG
//! state, optimiser kind). Identical state gives identical bytes. Loading checks every name,
//! dtype and shape before writing anything, and names the tensor that differs; a truncated or
//! foreign file is an [`NnError::Checkpoint`], never a panic. It does not know about run
//! directories or file naming.

use std::collections::{BTreeSet, HashMap};
use std::path::Path;

use nalgebra::DMatrix;
use rand_chacha::ChaCha8Rng;
use safetensors::{Dtype, SafeTensors};
use serde::{Deserialize, Serialize};

use super::error::{NnError, Result};
use super::optim::OptimizerState;
use super::params::ParamStore;
use super::scalar::Scalar;

/// The one metadata key of a checkpoint.
pub const META_KEY: &str = "config";

/// The exact state of a `ChaCha8Rng`: seed, stream and word position.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    /// the 32-byte seed, lowercase hex
    pub seed: String,
    /// the stream id
    pub stream: u64,
    /// the word position, as a decimal string (it is a u128)
    pub word_pos: String,
}

impl RngState {
    /// Captures the state of `rng`.
    pub fn capture(rng: &ChaCha8Rng) -> Self {
        let seed = rng.get_seed().iter().map(|b| format!("{b:02x}")).collect();
        Self {
            seed,
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }

    /// Rebuilds a generator that continues exactly where the captured one was.
    pub fn restore(&self) -> Result<ChaCha8Rng> {
        use rand::SeedableRng;
        let bad = |message: String| NnError::InvalidArgument {
            what: "rng state".to_string(),
            message,
        };
        if self.seed.len() != 64 || !self.seed.is_ascii() {
            return Err(bad(format!(
                "seed must be 64 hex digits, got {:?}",
                self.seed
            )));
        }
        let mut seed = [0u8; 32];
        for (i, b) in seed.iter_mut().enumerate() {
            *b = u8::from_str_radix(&self.seed[2 * i..2 * i + 2], 16)
                .map_err(|e| bad(format!("seed: {e}")))?;
        }
        let word_pos: u128 = self
            .word_pos
            .parse()
            .map_err(|e| bad(format!("word_pos: {e}")))?;
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(word_pos);
        Ok(rng)
    }
}

/// The JSON held under the single metadata key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// the run's configuration, as the caller serialised it
    pub config: serde_json::Value,
    /// the training step the checkpoint was taken at
    pub step: u64,
    /// the RNG state, if the caller has one to resume
    pub rng: Option<RngState>,
    /// the optimiser kind whose state is stored (`"adam"`, `"rmsprop"`), if any
    pub optimizer: Option<String>,
}

fn dtype_shape(dtype: Dtype, shape: &[usize]) -> String {
    format!("{dtype:?} {shape:?}")
}

// row-major little-endian bytes of a column-major matrix
fn matrix_bytes<T: Scalar>(m: &DMatrix<T>) -> Vec<u8> {
    let mut out = Vec::with_capacity(m.len() * T::BYTES);
    for r in 0..m.nrows() {
        for c in 0..m.ncols() {
            m[(r, c)].write_le(&mut out);
        }
    }
    out
}

/// Serialises `store`, the optimiser's state and `meta` to safetensors bytes.
///
/// `meta.optimizer` is overwritten with the optimiser's kind (or `None`).
pub fn to_bytes<T: Scalar>(
    store: &ParamStore<T>,
    optim: Option<&dyn OptimizerState<T>>,
    meta: &CheckpointMeta,
) -> Result<Vec<u8>> {
    let mut meta = meta.clone();
    meta.optimizer = optim.map(|o| o.kind().to_string());
    // gather (name, dtype, shape, bytes), sorted by name for a fixed order
    let mut owned: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
    for id in store.ids() {
        let v = store.value(id);
        owned.push((
            format!("param.{}", store.name(id)),
            T::DTYPE,
            vec![v.nrows(), v.ncols()],
            matrix_bytes(v),
        ));
    }
    if let Some(o) = optim {
        for (name, m) in o.state_tensors(store) {
            owned.push((name, T::DTYPE, vec![m.nrows(), m.ncols()], matrix_bytes(m)));
        }
        owned.push((
            format!("{}.t", o.kind()),
            Dtype::U64,
            vec![1],
            o.step_count().to_le_bytes().to_vec(),
        ));
    }
    owned.sort_by(|a, b| a.0.cmp(&b.0));
    let mut views = Vec::with_capacity(owned.len());
    for (name, dtype, shape, bytes) in &owned {
        let view =
            safetensors::tensor::TensorView::new(*dtype, shape.clone(), bytes).map_err(|e| {
                NnError::TensorMismatch {
                    name: name.clone(),
                    expected: "a valid tensor view".to_string(),
                    got: e.to_string(),
                }
            })?;
        views.push((name.clone(), view));
    }
    let json = serde_json::to_string(&meta).map_err(|e| NnError::InvalidArgument {
        what: "checkpoint metadata".to_string(),
        message: e.to_string(),
    })?;
    let mut info = HashMap::new();
    info.insert(META_KEY.to_string(), json);
    safetensors::serialize(views, Some(info)).map_err(|e| NnError::InvalidArgument {
        what: "checkpoint serialisation".to_string(),
        message: e.to_string(),
    })
}

/// Writes a checkpoint to `path` (see [`to_bytes`]).
pub fn save<T: Scalar>(
    path: &Path,
    store: &ParamStore<T>,
    optim: Option<&dyn OptimizerState<T>>,
    meta: &CheckpointMeta,
) -> Result<()> {
    let bytes = to_bytes(store, optim, meta).map_err(|e| NnError::Checkpoint {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    std::fs::write(path, bytes).map_err(|e| NnError::Checkpoint {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Reads only the metadata of a checkpoint at `path`.
pub fn read_meta(path: &Path) -> Result<CheckpointMeta> {
    let bytes = std::fs::read(path).map_err(|e| NnError::Checkpoint {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    meta_from_bytes(&bytes, path)
}

fn meta_from_bytes(bytes: &[u8], path: &Path) -> Result<CheckpointMeta> {
    let err = |message: String| NnError::Checkpoint {
        path: path.to_path_buf(),
        message,
    };
    let (_, header) = SafeTensors::read_metadata(bytes)
        .map_err(|e| err(format!("not a safetensors file: {e}")))?;
    let info = header
        .metadata()
        .as_ref()
        .ok_or_else(|| err("no metadata: not a smal checkpoint".to_string()))?;
    if info.len() != 1 || !info.contains_key(META_KEY) {
        let mut keys: Vec<&String> = info.keys().collect();
        keys.sort();
        return Err(err(format!(
            "metadata keys {keys:?}, expected exactly [\"{META_KEY}\"]"
        )));
    }
    serde_json::from_str(&info[META_KEY]).map_err(|e| err(format!("metadata \"{META_KEY}\": {e}")))
}

/// Restores `store` (and the optimiser's state, if given) from checkpoint bytes; returns the metadata.
///
/// Every expected tensor must be present with the model's dtype and shape, and no other tensor
/// may be present; nothing is written unless all checks pass. `path` is used in errors only.
pub fn from_bytes<T: Scalar>(
    bytes: &[u8],
    path: &Path,
    store: &mut ParamStore<T>,
    mut optim: Option<&mut dyn OptimizerState<T>>,
) -> Result<CheckpointMeta> {
    let meta = meta_from_bytes(bytes, path)?;
    let st = SafeTensors::deserialize(bytes).map_err(|e| NnError::Checkpoint {
        path: path.to_path_buf(),
        message: format!("not a safetensors file: {e}"),
    })?;
    if let Some(o) = optim.as_deref() {
        if meta.optimizer.as_deref() != Some(o.kind()) {
            return Err(NnError::Checkpoint {
                path: path.to_path_buf(),
                message: format!(
                    "optimiser state is {:?}, model uses {:?}",
                    meta.optimizer,
                    o.kind()
                ),
            });
        }
    }
    // the expected tensors and their shapes
    let mut expected: Vec<(String, Dtype, Vec<usize>)> = store
        .ids()
        .map(|id| {
            let v = store.value(id);
            (
                format!("param.{}", store.name(id)),
                T::DTYPE,
                vec![v.nrows(), v.ncols()],
            )
        })
        .collect();
    if let Some(o) = optim.as_deref_mut() {
        for (name, m) in o.state_tensors_mut(store) {
            expected.push((name, T::DTYPE, vec![m.nrows(), m.ncols()]));
        }
        expected.push((format!("{}.t", o.kind()), Dtype::U64, vec![1]));
    }
    // check presence, dtype and shape of each, then that nothing else is there
    for (name, dtype, shape) in &expected {
        let view = st.tensor(name).map_err(|_| NnError::TensorMismatch {
            name: name.clone(),
            expected: dtype_shape(*dtype, shape),
            got: "absent".to_string(),
        })?;
        if view.dtype() != *dtype || view.shape() != shape.as_slice() {
            return Err(NnError::TensorMismatch {
                name: name.clone(),
                expected: dtype_shape(*dtype, shape),
                got: dtype_shape(view.dtype(), view.shape()),
            });
        }
    }
    let known: BTreeSet<&str> = expected.iter().map(|e| e.0.as_str()).collect();
    let mut names = st.names();
    names.sort();
    if let Some(extra) = names.iter().find(|n| !known.contains(*n)) {
        let view = st.tensor(extra).map_err(|e| NnError::Checkpoint {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        return Err(NnError::TensorMismatch {
            name: extra.to_string(),
            expected: "absent".to_string(),
            got: dtype_shape(view.dtype(), view.shape()),
        });
    }
    // all checks passed: copy
    let fill = |m: &mut DMatrix<T>, data: &[u8]| {
        let cols = m.ncols();
        for (k, chunk) in data.chunks_exact(T::BYTES).enumerate() {
            m[(k / cols, k % cols)] = T::read_le(chunk);
        }
    };
    let ids: Vec<_> = store.ids().collect();
    for id in ids {
        let name = format!("param.{}", store.name(id));
        let view = st.tensor(&name).map_err(|e| NnError::Checkpoint {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        fill(store.value_mut(id), view.data());
    }
    if let Some(o) = optim {
        let kind = o.kind();
        for (name, m) in o.state_tensors_mut(store) {
            let view = st.tensor(&name).map_err(|e| NnError::Checkpoint {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
            fill(m, view.data());
        }
        let view = st
            .tensor(&format!("{kind}.t"))
            .map_err(|e| NnError::Checkpoint {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
        let mut b = [0u8; 8];
        b.copy_from_slice(view.data());
        o.set_step_count(u64::from_le_bytes(b));
    }
    Ok(meta)
}

/// Restores `store` (and optimiser state) from the checkpoint at `path` (see [`from_bytes`]).
pub fn load<T: Scalar>(
    path: &Path,
    store: &mut ParamStore<T>,
    optim: Option<&mut dyn OptimizerState<T>>,
) -> Result<CheckpointMeta> {
    let bytes = std::fs::read(path).map_err(|e| NnError::Checkpoint {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    from_bytes(&bytes, path, store, optim)
}
