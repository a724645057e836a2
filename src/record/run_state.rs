//! The state of a run directory as other processes see it: the `done` marker a finished run
//! leaves, and the lock (`.lock`) a process holds while it trains in the directory.
//!
//! `smal train` writes `done` when a run reaches its budget (fresh or resumed), and a resume
//! removes it first; `smal train --run-dir` and `--resume` hold the lock until they exit, so
//! two processes never train into one directory. The lock is an advisory `flock` on `.lock`:
//! the kernel drops it when its process ends, however it ends (a killed run leaves no stale
//! lock). It knows nothing about what is trained.

use std::fs::{File, OpenOptions, TryLockError};
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{io_err, RecordError, Result};

/// File name of the marker of a finished run.
pub const DONE_FILE: &str = "done";

/// File name of the lock a training process holds.
pub const LOCK_FILE: &str = ".lock";

/// What the `done` marker holds (JSON): the counters at the end of the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Done {
    /// env steps taken (the budget, or fewer after an early stop such as SMAL's ε)
    pub step: u64,
    /// episodes started
    pub episodes: u64,
    /// updates done
    pub updates: u64,
}

/// Writes the `done` marker of `dir` (atomically).
pub fn write_done(dir: &Path, done: &Done) -> Result<()> {
    let path = dir.join(DONE_FILE);
    let text = serde_json::to_string(done).map_err(|e| RecordError::Format {
        path: path.clone(),
        message: e.to_string(),
    })?;
    super::atomic_write(&path, format!("{text}\n").as_bytes())
}

/// The `done` marker of `dir`, if the run there is finished.
pub fn read_done(dir: &Path) -> Result<Option<Done>> {
    let path = dir.join(DONE_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| RecordError::Format {
                path,
                message: format!("not a done marker: {e}"),
            }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(RecordError::Io { path, source }),
    }
}

/// Removes the `done` marker of `dir` (a run that trains again is not done).
pub fn clear_done(dir: &Path) -> Result<()> {
    let path = dir.join(DONE_FILE);
    match std::fs::remove_file(&path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(source) => Err(RecordError::Io { path, source }),
    }
}

/// The exclusive lock on a run directory, held while the value lives.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
}

impl RunLock {
    /// Takes the lock of `dir` (which must exist), or `None` if another process holds it.
    pub fn try_acquire(dir: &Path) -> Result<Option<RunLock>> {
        let path = dir.join(LOCK_FILE);
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(io_err(&path))?;
        match file.try_lock() {
            Ok(()) => Ok(Some(RunLock { _file: file })),
            Err(TryLockError::WouldBlock) => Ok(None),
            Err(TryLockError::Error(source)) => Err(RecordError::Io { path, source }),
        }
    }

    /// Takes the lock of `dir`, trying for up to `patience` (another process's
    /// [`is_locked`] probe holds it for an instant), or `None` if it stays held.
    pub fn acquire(dir: &Path, patience: std::time::Duration) -> Result<Option<RunLock>> {
        let clock = std::time::Instant::now();
        loop {
            if let Some(lock) = Self::try_acquire(dir)? {
                return Ok(Some(lock));
            }
            if clock.elapsed() >= patience {
                return Ok(None);
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
}

/// Whether a process holds the lock of `dir`: false without a lock file, and where the lock
/// cannot be probed (a file this process cannot open, a filesystem without locks). The probe
/// is a shared lock held for an instant, so it needs only read access; a process taking the
/// lock at that moment waits for it ([`RunLock::acquire`]).
pub fn is_locked(dir: &Path) -> bool {
    let Ok(file) = File::open(dir.join(LOCK_FILE)) else {
        return false;
    };
    matches!(file.try_lock_shared(), Err(TryLockError::WouldBlock))
}
