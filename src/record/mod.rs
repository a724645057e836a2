//! Run directories and the files in them: `runs/{env}__{algo}__{seed}__{unix_time}/` with
//! `config.toml`, metrics CSV files ([`metrics`]) and checkpoints, every file written
//! atomically (a temporary file in the same directory, then a rename), and the state other
//! processes read ([`run_state`]: the `done` marker, the training lock). It knows nothing about
//! what is trained.

pub mod curve;
pub mod metrics;
pub mod run_state;

use std::io::Write;
use std::path::{Path, PathBuf};

/// Errors of run files.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// the file
        path: PathBuf,
        /// the error
        source: std::io::Error,
    },
    /// A file's content is not what was expected.
    #[error("{path}: {message}")]
    Format {
        /// the file
        path: PathBuf,
        /// what is wrong
        message: String,
    },
}

/// Result type of run files.
pub type Result<T> = std::result::Result<T, RecordError>;

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RecordError + '_ {
    move |source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The run directory name `{env}__{algo}__{seed}__{unix_time}`; path separators and dots in the
/// env name (a model path) become `_`.
pub fn run_name(env: &str, algo: &str, seed: u64, unix_time: u64) -> String {
    let env: String = env
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{env}__{algo}__{seed}__{unix_time}")
}

/// Writes `bytes` to `path` atomically: a temporary file beside it, flushed and synced, then
/// renamed over `path`.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp"));
    {
        let mut f = std::fs::File::create(&tmp).map_err(io_err(&tmp))?;
        f.write_all(bytes).map_err(io_err(&tmp))?;
        f.sync_all().map_err(io_err(&tmp))?;
    }
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

/// Checkpoint files `ckpt_<step>.safetensors` in a run directory, sorted by step.
pub fn checkpoints(dir: &Path) -> Result<Vec<(u64, PathBuf)>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io_err(dir))? {
        let e = e.map_err(io_err(dir))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(step) = name
            .strip_prefix("ckpt_")
            .and_then(|s| s.strip_suffix(".safetensors"))
            .and_then(|s| s.parse::<u64>().ok())
        {
            out.push((step, e.path()));
        }
    }
    out.sort();
    Ok(out)
}

/// The checkpoint file name of a step.
pub fn checkpoint_name(step: u64) -> String {
    format!("ckpt_{step}.safetensors")
}

/// Creates a new run directory `parent/name`, or `parent/name-1`, `-2`, … if that one exists,
/// and returns it: two runs started in the same second never share a directory.
pub fn claim_run_dir(parent: &Path, name: &str) -> Result<PathBuf> {
    std::fs::create_dir_all(parent).map_err(|source| RecordError::Io {
        path: parent.to_path_buf(),
        source,
    })?;
    for k in 0..10_000 {
        let dir = if k == 0 {
            parent.join(name)
        } else {
            parent.join(format!("{name}-{k}"))
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(source) => return Err(RecordError::Io { path: dir, source }),
        }
    }
    Err(RecordError::Format {
        path: parent.join(name),
        message: "too many run directories with this name".into(),
    })
}
