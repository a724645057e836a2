//! A numeric CSV file with a header row, read whole into columns: `episodes.csv`, `updates.csv`,
//! or any file of the same shape. Columns are found by name, so new columns (`task/<name>`, a
//! new metric) need no code here.

use super::{PlotError, Result};
use std::path::{Path, PathBuf};

/// A CSV file's columns by name.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// the file it was read from
    pub path: PathBuf,
    /// the header, in file order
    pub columns: Vec<String>,
    /// `data[c][r]`: column `c`, row `r`; an empty field is NaN
    data: Vec<Vec<f64>>,
    /// the first line (from 1) where column `c` held something that is not a number
    bad: Vec<Option<usize>>,
}

impl Table {
    /// Reads `path`. Every row must have as many fields as the header, except an unfinished
    /// last line (no newline at its end and too few or too many fields: a run still writing),
    /// which is left out.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|error| PlotError::Io {
            path: path.to_path_buf(),
            error,
        })?;
        Self::parse(path, &text)
    }

    /// Parses the text of a file named `path` (for error messages).
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let mut lines = text.split_inclusive('\n').enumerate();
        let header = match lines.next() {
            Some((_, h)) if !h.trim().is_empty() => h.trim_end_matches(['\n', '\r']),
            _ => {
                return Err(PlotError::Csv {
                    path: path.to_path_buf(),
                    line: 1,
                    message: "no header row".into(),
                })
            }
        };
        let columns: Vec<String> = header.split(',').map(|c| c.trim().to_string()).collect();
        let mut data = vec![Vec::new(); columns.len()];
        let mut bad = vec![None; columns.len()];
        for (i, raw) in lines {
            let finished = raw.ends_with('\n');
            let line = raw.trim_end_matches(['\n', '\r']);
            if line.trim().is_empty() {
                continue;
            }
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != columns.len() {
                if !finished {
                    break;
                }
                return Err(PlotError::Csv {
                    path: path.to_path_buf(),
                    line: i + 1,
                    message: format!("{} fields, the header has {}", fields.len(), columns.len()),
                });
            }
            for (c, f) in fields.iter().enumerate() {
                let f = f.trim();
                let v = if f.is_empty() {
                    f64::NAN
                } else {
                    f.parse::<f64>().unwrap_or_else(|_| {
                        bad[c].get_or_insert(i + 1);
                        f64::NAN
                    })
                };
                data[c].push(v);
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            columns,
            data,
            bad,
        })
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.data.first().map_or(0, Vec::len)
    }

    /// Whether the header has `name`.
    pub fn has(&self, name: &str) -> bool {
        self.columns.iter().any(|c| c == name)
    }

    /// The values of column `name`, shape (rows,); an error names the file and the column if
    /// the header lacks it or a field of it is not a number.
    pub fn column(&self, name: &str) -> Result<&[f64]> {
        let c = self.columns.iter().position(|c| c == name).ok_or_else(|| {
            PlotError::MissingColumn {
                column: name.into(),
                paths: vec![self.path.clone()],
                available: self.columns.clone(),
            }
        })?;
        if let Some(line) = self.bad[c] {
            return Err(PlotError::Csv {
                path: self.path.clone(),
                line,
                message: format!("column {name:?} is not a number"),
            });
        }
        Ok(&self.data[c])
    }
}
