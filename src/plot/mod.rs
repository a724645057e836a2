//! Figures from files: learning curves of run directories (`smal plot`), and the chart kinds
//! that report code fills with its own numbers (grouped bars, points with error bars, node-link
//! drawings of agents and their graph). It reads CSV and TOML files only, never imports
//! training code, and writes PNG and SVG through `plotters` with its pure-Rust backends.
//!
//! | module | what it does |
//! |---|---|
//! | [`style`] | the bundled font, the Okabe–Ito palette, [`PlotSpec`], tick labels, the legend |
//! | [`line`](mod@line) | [`line_plot`]: lines with shaded bands |
//! | [`bar`] | [`bar_plot`]: grouped bars with error bars |
//! | [`scatter`] | [`scatter_plot`]: points with error bars in x and y |
//! | [`graph`] | [`graph_plot`]: nodes in the unit square and weighted edges, panels side by side |
//! | [`table`] | numeric CSV files with a header (`episodes.csv`, `updates.csv`) |
//! | [`runs`] | finding run directories and grouping the runs that differ only by seed |
//! | `text` | text metrics and bitmap glyphs of the bundled font (a backend wrapper) |
//! | [`curves`] | a group's metric against env steps: resampled, smoothed, mean and band |
//!
//! Text is drawn with DejaVu Sans, embedded in the binary (`assets/fonts/`) and registered
//! with plotters at run time, so no system font library (fontconfig, FreeType) is needed; in
//! SVG files text stays text (`<text>` elements), in PNG files it is rasterised by `ab_glyph`.

pub mod bar;
pub mod curves;
pub mod graph;
pub mod line;
pub mod runs;
pub mod scatter;
pub mod style;
pub mod table;
mod text;

pub use bar::{bar_plot, BarSeries};
pub use curves::{learning_curves, Band, CurveOptions, Metric};
pub use graph::{graph_plot, Edge, GraphPanel, Node};
pub use line::{line_plot, Series};
pub use runs::{find_runs, group_by_seed, Run, RunGroup};
pub use scatter::{scatter_plot, ScatterPoint, ScatterSeries};
pub use style::{Format, PlotSpec};
pub use table::Table;

use std::path::PathBuf;

/// Errors of figures and of the files they are drawn from.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Reading or writing a file failed.
    #[error("{path}: {error}")]
    Io {
        /// the file or folder
        path: PathBuf,
        /// the error (in the message, not a `source`, so a cause chain shows it once)
        error: std::io::Error,
    },
    /// A CSV file is not a numeric table with a header.
    #[error("{path}: line {line}: {message}")]
    Csv {
        /// the file
        path: PathBuf,
        /// line number from 1 (the header is line 1)
        line: usize,
        /// what is wrong
        message: String,
    },
    /// A column asked for is in none of the files it was looked for in.
    #[error("no column {column:?} in {} (columns: {})", files(.paths), .available.join(", "))]
    MissingColumn {
        /// the column asked for
        column: String,
        /// the files looked in
        paths: Vec<PathBuf>,
        /// the columns those files have
        available: Vec<String>,
    },
    /// A column has no finite value to draw.
    #[error("{path}: column {column:?} has no finite values")]
    NoData {
        /// the file
        path: PathBuf,
        /// the column
        column: String,
    },
    /// A run directory's `config.toml` is unreadable or lacks `[run]` with `env`, `algo`, `seed`.
    #[error("{path}: {message}")]
    Config {
        /// the file
        path: PathBuf,
        /// what is wrong
        message: String,
    },
    /// No run directory (one with `episodes.csv` and `config.toml`) under the paths given.
    #[error("no run directory (a folder with episodes.csv and config.toml) in {}", files(.paths))]
    NoRuns {
        /// the paths searched
        paths: Vec<PathBuf>,
    },
    /// The data handed to a chart is inconsistent (lengths, indices).
    #[error("{message}")]
    Input {
        /// what is wrong
        message: String,
    },
    /// An output file name ends in neither `.png` nor `.svg`.
    #[error("{path}: the image format is chosen by the extension, .png or .svg")]
    Format {
        /// the file
        path: PathBuf,
    },
    /// The bundled font could not be registered (a corrupt build).
    #[error("the bundled font assets/fonts/DejaVuSans.ttf could not be loaded")]
    Font,
    /// Drawing failed.
    #[error("{path}: drawing failed: {message}")]
    Draw {
        /// the image file
        path: PathBuf,
        /// plotters' message
        message: String,
    },
}

fn files(paths: &[PathBuf]) -> String {
    let names: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    match names.len() {
        0 => "(no file)".into(),
        1 => names[0].clone(),
        _ => format!(
            "{} or {}",
            names[..names.len() - 1].join(", "),
            names[names.len() - 1]
        ),
    }
}

/// Result type of figures.
pub type Result<T> = std::result::Result<T, PlotError>;
