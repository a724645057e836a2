//! Metrics as CSV files with a header row, appended one row at a time and flushed, so a run
//! that stops leaves complete rows; on resume a file is cut back to the rows at or before the
//! checkpoint's step.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::{io_err, RecordError, Result};

/// An append-only CSV file.
pub struct CsvWriter {
    path: PathBuf,
    file: std::fs::File,
    columns: usize,
}

impl CsvWriter {
    /// Creates (or truncates) `path` and writes the header.
    pub fn create(path: &Path, header: &[String]) -> Result<Self> {
        let mut file = std::fs::File::create(path).map_err(io_err(path))?;
        writeln!(file, "{}", header.join(",")).map_err(io_err(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            columns: header.len(),
        })
    }

    /// Reopens `path` for appending after keeping only the rows whose column `step_col` is at
    /// most `max_step` (the header must equal `header`).
    pub fn resume(path: &Path, header: &[String], step_col: &str, max_step: u64) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(io_err(path))?;
        let mut lines = text.lines();
        let head = lines.next().unwrap_or("");
        if head != header.join(",") {
            return Err(RecordError::Format {
                path: path.to_path_buf(),
                message: format!(
                    "header {head:?} differs from this build's {:?} (a run written by another \
                     version of smal cannot be resumed: start a fresh run)",
                    header.join(",")
                ),
            });
        }
        let col = header
            .iter()
            .position(|h| h == step_col)
            .ok_or_else(|| RecordError::Format {
                path: path.to_path_buf(),
                message: format!("no {step_col:?} column"),
            })?;
        let mut kept = format!("{head}\n");
        // a last line without its newline was cut by a kill in the middle of a write: drop it
        let complete = if text.ends_with('\n') {
            text.len()
        } else {
            text.rfind('\n').map_or(0, |i| i + 1)
        };
        let lines = text[..complete].lines().skip(1);
        for line in lines {
            let step: u64 = line
                .split(',')
                .nth(col)
                .and_then(|s| s.parse().ok())
                .unwrap_or(u64::MAX);
            if step <= max_step && line.split(',').count() == header.len() {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        super::atomic_write(path, kept.as_bytes())?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(io_err(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            columns: header.len(),
        })
    }

    /// Appends one row (as many values as header columns) and flushes.
    pub fn row(&mut self, values: &[String]) -> Result<()> {
        if values.len() != self.columns {
            return Err(RecordError::Format {
                path: self.path.clone(),
                message: format!(
                    "row of {} values, header has {}",
                    values.len(),
                    self.columns
                ),
            });
        }
        // one write per row, so that a kill leaves whole rows or one cut last line
        let line = values.join(",") + "\n";
        self.file
            .write_all(line.as_bytes())
            .map_err(io_err(&self.path))?;
        self.file.flush().map_err(io_err(&self.path))
    }
}

/// Formats a float so that it reads back to the same bits (Rust's shortest round-trip form).
pub fn fmt_f64(x: f64) -> String {
    format!("{x:?}")
}
