//! A learning curve drawn in text, from a run directory's `episodes.csv`, so a user sees at the
//! end of `smal train` (or with `smal curve RUN`) whether the team return went up. It reads
//! files only and knows nothing about training.

use super::{RecordError, Result};
use std::path::Path;

/// Reads one numeric column of a CSV file with a header.
pub fn read_column(path: &Path, column: &str) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(path).map_err(|source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("");
    let idx = header
        .split(',')
        .position(|c| c.trim() == column)
        .ok_or_else(|| RecordError::Format {
            path: path.to_path_buf(),
            message: format!("no column {column:?} in the header"),
        })?;
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let v = line
            .split(',')
            .nth(idx)
            .and_then(|f| f.trim().parse::<f64>().ok())
            .ok_or_else(|| RecordError::Format {
                path: path.to_path_buf(),
                message: format!("line {}: column {column:?} is not a number", i + 2),
            })?;
        out.push(v);
    }
    Ok(out)
}

/// Draws `values` (one per episode) as a text chart of `width` × `height` characters: each
/// column is the mean of a run of consecutive episodes, with the y range on the left.
pub fn ascii(values: &[f64], width: usize, height: usize, label: &str) -> String {
    if values.is_empty() || width == 0 || height < 2 {
        return format!("{label}: no episodes yet\n");
    }
    let cols = width.min(values.len());
    let means: Vec<f64> = (0..cols)
        .map(|c| {
            let (a, b) = (
                c * values.len() / cols,
                ((c + 1) * values.len() / cols).max(c * values.len() / cols + 1),
            );
            values[a..b].iter().sum::<f64>() / (b - a) as f64
        })
        .collect();
    let lo = means.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = means.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let span = if hi > lo { hi - lo } else { 1.0 };
    let mut out = format!(
        "{label} ({} episodes, {} per column)\n",
        values.len(),
        values.len().div_ceil(cols)
    );
    for row in (0..height).rev() {
        let y = lo + span * row as f64 / (height - 1) as f64;
        let edge = if row == height - 1 || row == 0 {
            format!("{y:>10.2} |")
        } else {
            format!("{:>10} |", "")
        };
        out.push_str(&edge);
        for &m in &means {
            let level = ((m - lo) / span * (height - 1) as f64).round() as usize;
            out.push(if level == row {
                '*'
            } else if level > row {
                '.'
            } else {
                ' '
            });
        }
        out.push('\n');
    }
    out.push_str(&format!("{:>10} +{}\n", "", "-".repeat(cols)));
    out
}
