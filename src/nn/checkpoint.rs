//! Checkpoints in safetensors: parameters, optimiser state and one JSON metadata entry.
//!
//! A file holds `param.{name}` for every tensor of a [`ParamStore`] (shape [rows, cols],
//! row-major as safetensors requires), the optimiser's state tensors (`adam.m.{name}`,
//! `adam.v.{name}`, and its step counter `adam.t` as a U64 tensor of shape `[1]`), and exactly one
//! metadata key, `"config"`, whose value is the JSON of [`CheckpointMeta`] (config, step, RNG
//! state, optimiser kind) with one more member in front, `"crc32"`: the CRC-32 of the rest of
//! that JSON and of every tensor ([`checksum`]), 8 lowercase hex digits. Identical state gives
//! identical bytes (one key: safetensors writes the metadata map in hash order).
//!
//! Loading checks the file's integrity first (the header parses, the tensors' offsets cover the
//! file exactly, the CRC-32 matches: a truncated file or a flipped byte anywhere is caught),
//! then every name, dtype and shape before writing anything, and names the tensor that differs;
//! a truncated, damaged or foreign file is an [`NnError::Checkpoint`], never a panic. Files
//! written before the checksum (only `"config"`) still load, without that check. [`verify`]
//! does the integrity checks alone. It does not know about run directories or file naming.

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

/// How the metadata JSON of a checkpoint with a checksum starts: `{"crc32":"` then the 8 hex
/// digits and `",` (files written before the checksum start with `{"config":`).
const CRC_PREFIX: &str = "{\"crc32\":\"";

/// The metadata JSON `json` (an object with at least one member) with the checksum `crc` as
/// its first member.
fn with_crc(json: &str, crc: u32) -> String {
    format!("{CRC_PREFIX}{crc:08x}\",{}", &json[1..])
}

/// Splits the stored metadata JSON into the JSON the checksum covers and the checksum (`None`
/// for a file written before it). A prefix that is neither form (a changed byte in it) is an
/// error.
fn split_crc(stored: &str) -> std::result::Result<(String, Option<u32>), String> {
    if let Some(rest) = stored.strip_prefix(CRC_PREFIX) {
        let hex = rest
            .get(..8)
            .filter(|h| h.bytes().all(|b| b.is_ascii_hexdigit()));
        let body = rest.get(8..).and_then(|r| r.strip_prefix("\","));
        return match (hex.and_then(|h| u32::from_str_radix(h, 16).ok()), body) {
            (Some(crc), Some(body)) => Ok((format!("{{{body}"), Some(crc))),
            _ => Err(format!(
                "damaged: its \"crc32\" member is not 8 hex digits: {stored:.40}…"
            )),
        };
    }
    if stored.starts_with("{\"config\":") {
        return Ok((stored.to_string(), None));
    }
    Err(format!(
        "damaged or not a smal checkpoint: its metadata starts {:?}, not {CRC_PREFIX:?} or {:?}",
        stored.get(..20).unwrap_or(stored),
        "{\"config\":"
    ))
}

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

/// The CRC-32 (IEEE) of a checkpoint's content: the `"config"` JSON's bytes, then for each
/// tensor in name order its name, dtype, shape and data (lengths as u64 little-endian, so that
/// no two contents give the same byte stream). Independent of where safetensors lays the
/// tensors out in the file.
pub fn checksum<'a>(
    meta_json: &str,
    tensors: impl IntoIterator<Item = (&'a str, Dtype, &'a [usize], &'a [u8])>,
) -> u32 {
    let mut h = crc32fast::Hasher::new();
    let mut field = |bytes: &[u8]| {
        h.update(&(bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    field(meta_json.as_bytes());
    for (name, dtype, shape, data) in tensors {
        field(name.as_bytes());
        field(format!("{dtype:?}").as_bytes());
        let dims: Vec<u8> = shape
            .iter()
            .flat_map(|&d| (d as u64).to_le_bytes())
            .collect();
        field(&dims);
        field(data);
    }
    h.finalize()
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
    let crc = checksum(
        &json,
        owned
            .iter()
            .map(|(n, d, s, b)| (n.as_str(), *d, s.as_slice(), b.as_slice())),
    );
    let mut info = HashMap::new();
    info.insert(META_KEY.to_string(), with_crc(&json, crc));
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

/// Reads only the metadata of a checkpoint at `path` (the header must parse and the tensors'
/// offsets cover the file; the checksum is not computed: see [`verify`]).
pub fn read_meta(path: &Path) -> Result<CheckpointMeta> {
    let bytes = read_file(path)?;
    Ok(header(&bytes, path)?.0)
}

fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| NnError::Checkpoint {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// The metadata, its JSON text and the stored checksum (None in files written before it).
fn header(bytes: &[u8], path: &Path) -> Result<(CheckpointMeta, String, Option<u32>)> {
    let err = |message: String| NnError::Checkpoint {
        path: path.to_path_buf(),
        message,
    };
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| {
        err(format!(
            "not a safetensors file, or truncated ({} bytes): {e}",
            bytes.len()
        ))
    })?;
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
    let stored = &info[META_KEY];
    let (json, crc) = split_crc(stored).map_err(err)?;
    let meta =
        serde_json::from_str(stored).map_err(|e| err(format!("metadata \"{META_KEY}\": {e}")))?;
    Ok((meta, json, crc))
}

/// Checks a checkpoint's bytes as [`verify`] does; returns the metadata and the tensors.
fn checked<'b>(bytes: &'b [u8], path: &Path) -> Result<(CheckpointMeta, SafeTensors<'b>)> {
    let (meta, json, crc) = header(bytes, path)?;
    let st = SafeTensors::deserialize(bytes).map_err(|e| NnError::Checkpoint {
        path: path.to_path_buf(),
        message: format!("not a safetensors file: {e}"),
    })?;
    if let Some(stored) = crc {
        let mut tensors = st.tensors();
        tensors.sort_by(|a, b| a.0.cmp(&b.0));
        let got = checksum(
            &json,
            tensors
                .iter()
                .map(|(n, v)| (n.as_str(), v.dtype(), v.shape(), v.data())),
        );
        if got != stored {
            return Err(NnError::Checkpoint {
                path: path.to_path_buf(),
                message: format!(
                    "damaged: its content's CRC-32 is {got:08x}, the file says {stored:08x} (a \
                     changed byte)"
                ),
            });
        }
    }
    Ok((meta, st))
}

/// Checks the integrity of the checkpoint at `path` without loading it: the header parses,
/// the tensors' offsets cover the file exactly (a truncated or extended file fails) and, in
/// files that have one, the CRC-32 matches. Returns the metadata.
pub fn verify(path: &Path) -> Result<CheckpointMeta> {
    let bytes = read_file(path)?;
    Ok(checked(&bytes, path)?.0)
}

/// Restores `store` (and the optimiser's state, if given) from checkpoint bytes; returns the metadata.
///
/// The bytes must pass [`verify`]'s checks; every expected tensor must be present with the
/// model's dtype and shape, and no other tensor may be present; nothing is written unless all
/// checks pass. `path` is used in errors only.
pub fn from_bytes<T: Scalar>(
    bytes: &[u8],
    path: &Path,
    store: &mut ParamStore<T>,
    mut optim: Option<&mut dyn OptimizerState<T>>,
) -> Result<CheckpointMeta> {
    let (meta, st) = checked(bytes, path)?;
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
    let bytes = read_file(path)?;
    from_bytes(&bytes, path, store, optim)
}
