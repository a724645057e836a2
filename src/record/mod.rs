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
    /// A directory cannot be made or written in (tried by making a file there).
    #[error("cannot write in the directory {path}: {error}")]
    Unwritable {
        /// the directory
        path: PathBuf,
        /// the error of the try (shown in the message, so not a `source` that a chain would
        /// show again)
        error: std::io::Error,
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

/// Writes `bytes` to `path` atomically: a temporary file beside it (`.{name}.tmp`), flushed
/// and synced, then renamed over `path`. On failure (a full disk, say) the temporary file is
/// removed and `path` is left as it was; the error names `path`.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    atomic_write_with(path, |f| f.write_all(bytes))
}

/// The temporary file [`atomic_write`] writes `path` through.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    parent_dir(path).join(format!(".{name}.tmp"))
}

fn parent_dir(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// [`atomic_write`] with the content written by `write` (the seam where tests inject a write
/// error).
fn atomic_write_with(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> Result<()> {
    let tmp = temp_path(path);
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        write(&mut f)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    written.map_err(|source| {
        // a cut temporary file is no use to anyone: take it away (it may not exist)
        let _ = std::fs::remove_file(&tmp);
        RecordError::Io {
            path: path.to_path_buf(),
            source,
        }
    })
}

/// Removes the temporary files a killed [`atomic_write`] left in `dir` (`.*.tmp`); returns
/// how many.
pub fn remove_temp_files(dir: &Path) -> Result<usize> {
    let mut n = 0;
    for e in std::fs::read_dir(dir).map_err(io_err(dir))? {
        let e = e.map_err(io_err(dir))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.ends_with(".tmp") && e.path().is_file() {
            std::fs::remove_file(e.path()).map_err(io_err(&e.path()))?;
            n += 1;
        }
    }
    Ok(n)
}

/// Makes `dir` (and its parents) if needed and checks that a file can be made in it, by
/// making and removing one (`.smal-write-probe-<pid>`): permission bits do not tell (root
/// writes through them, a read-only mount refuses everyone). The error names `dir`.
pub fn ensure_writable_dir(dir: &Path) -> Result<()> {
    let refuse = |error: std::io::Error| RecordError::Unwritable {
        path: dir.to_path_buf(),
        error,
    };
    std::fs::create_dir_all(dir).map_err(refuse)?;
    let probe = dir.join(format!("{PROBE_PREFIX}{}", std::process::id()));
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .and_then(|mut f| f.write_all(b"probe"))
        .map_err(refuse)?;
    std::fs::remove_file(&probe).map_err(refuse)
}

/// The name [`ensure_writable_dir`]'s probe files start with.
const PROBE_PREFIX: &str = ".smal-write-probe-";

/// The file a run directory always holds (written first by a fresh run).
pub const CONFIG_FILE: &str = "config.toml";

/// Whether `dir` holds a run (its `config.toml`).
pub fn is_run_dir(dir: &Path) -> bool {
    dir.join(CONFIG_FILE).is_file()
}

/// The entries of `dir` that neither a run nor a sweep puts there before the run's
/// `config.toml` (the lock, a sweep's `train.toml` and `train.log`, temporary and probe
/// files), nor are in `also`: what makes a directory that is not a run directory someone
/// else's. Sorted names.
pub fn foreign_entries(dir: &Path, also: &[&Path]) -> Result<Vec<String>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io_err(dir))? {
        let e = e.map_err(io_err(dir))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let ours = matches!(
            name.as_str(),
            run_state::LOCK_FILE | "train.toml" | "train.log"
        ) || (name.starts_with('.') && name.ends_with(".tmp"))
            || name.starts_with(PROBE_PREFIX)
            || also.iter().any(|p| same_file(p, &e.path()));
        if !ours {
            out.push(name);
        }
    }
    out.sort();
    Ok(out)
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// Removes the run in `dir`: the files a run writes (`config.toml`, `episodes.csv`,
/// `updates.csv`, `done`, every `ckpt_<step>.safetensors`, temporary files); anything else
/// (a sweep's `train.toml` and `train.log`, the lock) stays. `config.toml` goes last, so that
/// a removal cut short leaves a run directory, which `--force` can remove again. Returns the
/// names removed, sorted. The caller holds the run's lock.
pub fn remove_run(dir: &Path) -> Result<Vec<String>> {
    let mut removed = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io_err(dir))? {
        let e = e.map_err(io_err(dir))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let run_file = matches!(
            name.as_str(),
            "episodes.csv" | "updates.csv" | run_state::DONE_FILE
        ) || (name.starts_with("ckpt_") && name.ends_with(".safetensors"))
            || (name.starts_with('.') && name.ends_with(".tmp"));
        if run_file && e.path().is_file() {
            std::fs::remove_file(e.path()).map_err(io_err(&e.path()))?;
            removed.push(name);
        }
    }
    let config = dir.join(CONFIG_FILE);
    if config.is_file() {
        std::fs::remove_file(&config).map_err(io_err(&config))?;
        removed.push(CONFIG_FILE.to_string());
    }
    removed.sort();
    Ok(removed)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_atomic_write_leaves_the_old_file_and_no_temporary_file() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("ckpt_200.safetensors");
        atomic_write(&path, b"good").unwrap();
        // the disk fills after half the bytes: the write fails as the kernel's ENOSPC does
        let e = atomic_write_with(&path, |f| {
            f.write_all(b"ha")?;
            Err(std::io::Error::from_raw_os_error(28))
        })
        .unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("ckpt_200.safetensors") && text.contains("No space left on device"),
            "{text}"
        );
        assert!(matches!(&e, RecordError::Io { source, .. }
            if source.kind() == std::io::ErrorKind::StorageFull));
        assert_eq!(std::fs::read(&path).unwrap(), b"good");
        assert!(!temp_path(&path).exists());
        let names: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(
            names,
            vec![std::ffi::OsString::from("ckpt_200.safetensors")]
        );
        // a temporary file left by a kill is removed
        std::fs::write(temp_path(&path), b"cut").unwrap();
        assert_eq!(remove_temp_files(tmp.path()).unwrap(), 1);
        assert!(!temp_path(&path).exists() && path.exists());
    }

    #[test]
    fn an_unwritable_directory_is_refused_naming_it() {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::write(tmp.path().join("file.txt"), "x").unwrap();
        let bad = tmp.path().join("file.txt/runs");
        let e = ensure_writable_dir(&bad).unwrap_err().to_string();
        assert!(
            e.contains("file.txt/runs") && e.contains("cannot write"),
            "{e}"
        );
        let good = tmp.path().join("a/b");
        ensure_writable_dir(&good).unwrap();
        assert_eq!(
            std::fs::read_dir(&good).unwrap().count(),
            0,
            "the probe stays"
        );
    }
}
