//! What every figure shares: the bundled font, the colour-blind-safe palette, the text sizes,
//! the [`PlotSpec`] a caller fills in, tick labels, the legend beside or under a chart, and
//! the dispatch from a file name to the PNG or SVG backend.

use super::text::Glyphs;
use super::{PlotError, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// DejaVu Sans 2.37 (`assets/fonts/DejaVuSans.ttf`, licence beside it), embedded so that text
/// renders without any system font library.
pub(crate) static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The font family every figure asks for, registered with plotters under this name; SVG files
/// carry it as their `font-family`, so a viewer with DejaVu Sans draws what the PNG shows and
/// any other falls back to its sans-serif.
pub const FONT: &str = "DejaVu Sans, sans-serif";

// Text sizes are plotters' font sizes: a size `s` is an em of `s / 1.24` px, the
// `font-size` plotters writes into SVG files, and about `0.94 s` px from ascent to descent.

/// Title font size.
pub const TITLE_SIZE: u32 = 30;
/// Axis description font size.
pub const AXIS_SIZE: u32 = 22;
/// Tick label font size.
pub const TICK_SIZE: u32 = 19;
/// Legend text font size.
pub const LEGEND_SIZE: u32 = 19;

/// The Okabe–Ito palette (Okabe and Ito 2008, "Color Universal Design"), ordered for lines on
/// white: blue, orange, bluish green, vermillion, reddish purple, sky blue, yellow, black.
/// Series `k` gets `PALETTE[k % 8]`.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0x00, 0x72, 0xB2),
    RGBColor(0xE6, 0x9F, 0x00),
    RGBColor(0x00, 0x9E, 0x73),
    RGBColor(0xD5, 0x5E, 0x00),
    RGBColor(0xCC, 0x79, 0xA7),
    RGBColor(0x56, 0xB4, 0xE9),
    RGBColor(0xF0, 0xE4, 0x42),
    RGBColor(0x00, 0x00, 0x00),
];

/// The palette colour of series `k`.
pub fn colour(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// Registers the bundled font with plotters (once per process; later calls do nothing).
pub fn register_font() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        super::text::font_ok()
            && plotters::style::register_font(FONT, FontStyle::Normal, DEJAVU_SANS).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

/// An image format, chosen by the output file's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// a bitmap (`.png`)
    Png,
    /// a vector image (`.svg`), text kept as text
    Svg,
}

impl Format {
    /// The file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Svg => "svg",
        }
    }

    /// The format of a file name's extension (`png` or `svg`, any case).
    pub fn of_path(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        ext.parse().map_err(|_| PlotError::Format {
            path: path.to_path_buf(),
        })
    }
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "png" => Ok(Format::Png),
            "svg" => Ok(Format::Svg),
            other => Err(format!(
                "unknown image format {other:?}: expected png or svg"
            )),
        }
    }
}

/// What a figure says around its data: the title, the axis descriptions (with units), an
/// optional note under the chart and the image size. The same spec drives [`super::line_plot`],
/// [`super::bar_plot`], [`super::scatter_plot`] and [`super::graph_plot`] (the last uses only the
/// title, the note and the size).
#[derive(Clone, Debug, PartialEq)]
pub struct PlotSpec {
    /// the title above the chart
    pub title: String,
    /// the x axis description, with its unit, e.g. "env steps"
    pub x_label: String,
    /// the y axis description, with its unit, e.g. "team return (reward per episode)"
    pub y_label: String,
    /// a line of small text under the chart (a caption: what the band or the error bars are)
    pub note: Option<String>,
    /// a dashed horizontal reference line at this y (e.g. 1 for ratios to a baseline)
    pub reference_y: Option<f64>,
    /// image width in px (default 960)
    pub width: u32,
    /// image height in px (default 560)
    pub height: u32,
}

impl PlotSpec {
    /// A spec with these texts, no note or reference line, 960 × 560 px.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            note: None,
            reference_y: None,
            width: 960,
            height: 560,
        }
    }
}

/// The boxed error of the drawing code (plotters' errors carry the backend type).
pub(crate) type DrawError = Box<dyn std::error::Error>;

/// A figure that draws itself on any plotters backend.
pub(crate) trait Figure {
    /// Draws the whole figure on `root` (already filled white).
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<(), DrawError>
    where
        DB::ErrorType: 'static;
}

/// Draws `figure` into `path` (PNG or SVG, by extension) at `width` × `height` px, creating the
/// parent folder; returns `path`.
pub(crate) fn render(
    figure: &impl Figure,
    width: u32,
    height: u32,
    path: &Path,
) -> Result<PathBuf> {
    register_font()?;
    let format = Format::of_path(path)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|error| PlotError::Io {
            path: dir.to_path_buf(),
            error,
        })?;
    }
    let drawn = match format {
        Format::Png => {
            let root = Glyphs {
                inner: BitMapBackend::new(path, (width, height)),
                raster: true,
            }
            .into_drawing_area();
            draw_on(figure, &root)
        }
        Format::Svg => {
            let root = Glyphs {
                inner: SVGBackend::new(path, (width, height)),
                raster: false,
            }
            .into_drawing_area();
            draw_on(figure, &root)
        }
    };
    drawn.map_err(|e| PlotError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(path.to_path_buf())
}

fn draw_on<DB: DrawingBackend>(
    figure: &impl Figure,
    root: &DrawingArea<DB, Shift>,
) -> std::result::Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    figure.draw(root)?;
    root.present()?;
    Ok(())
}

/// A black text style of the bundled font at plotters size `size`.
pub(crate) fn text(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().color(&BLACK)
}

/// Draws the title centred at the top of `root` and the note (if any) at its bottom left;
/// returns the area between them.
pub(crate) fn frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    spec: &PlotSpec,
) -> std::result::Result<DrawingArea<DB, Shift>, DrawError>
where
    DB::ErrorType: 'static,
{
    let (w, h) = root.dim_in_pixel();
    let mut top = 8;
    if !spec.title.is_empty() {
        let style = text(TITLE_SIZE).pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Top,
        ));
        let title = fit(root, &spec.title, &style, w.saturating_sub(20))?;
        root.draw_text(&title, &style, (w as i32 / 2, 10))?;
        top = 10 + TITLE_SIZE as i32 + 10;
    }
    let mut bottom = 4;
    if let Some(note) = spec.note.as_deref().filter(|n| !n.is_empty()) {
        let style = text(TICK_SIZE).color(&RGBColor(0x44, 0x44, 0x44));
        let lines = wrap(root, note, &style, w.saturating_sub(24), NOTE_LINES)?;
        let line_h = TICK_SIZE as i32 + 2;
        let first = h as i32 - 8 - line_h * lines.len() as i32;
        for (k, line) in lines.iter().enumerate() {
            root.draw_text(line, &style, (12, first + line_h * k as i32))?;
        }
        bottom = line_h * lines.len() as i32 + 12;
    }
    Ok(root.margin(top, bottom, 0, 0))
}

/// A note wraps onto at most this many lines.
const NOTE_LINES: usize = 3;

/// `s` broken at spaces into lines at most `max_px` wide in `style`, at most `max_lines` of
/// them (the last cut with "…" if the text goes on).
pub(crate) fn wrap<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &str,
    style: &TextStyle,
    max_px: u32,
    max_lines: usize,
) -> std::result::Result<Vec<String>, DrawError>
where
    DB::ErrorType: 'static,
{
    let mut lines: Vec<String> = Vec::new();
    let mut line = String::new();
    for word in s.split_whitespace() {
        let candidate = if line.is_empty() {
            word.to_string()
        } else {
            format!("{line} {word}")
        };
        if line.is_empty() || area.estimate_text_size(&candidate, style)?.0 <= max_px {
            line = candidate;
        } else {
            lines.push(std::mem::replace(&mut line, word.to_string()));
        }
    }
    if !line.is_empty() {
        lines.push(line);
    }
    if lines.len() > max_lines {
        let rest = lines[max_lines - 1..].join(" ");
        lines.truncate(max_lines - 1);
        lines.push(rest);
    }
    for l in &mut lines {
        *l = fit(area, l, style, max_px)?;
    }
    Ok(lines)
}

/// `s`, cut with "…" so that it is at most `max_px` wide in `style`.
pub(crate) fn fit<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &str,
    style: &TextStyle,
    max_px: u32,
) -> std::result::Result<String, DrawError>
where
    DB::ErrorType: 'static,
{
    if area.estimate_text_size(s, style)?.0 <= max_px {
        return Ok(s.to_string());
    }
    let chars: Vec<char> = s.chars().collect();
    for n in (1..chars.len()).rev() {
        let cut: String = chars[..n].iter().collect::<String>() + "…";
        if area.estimate_text_size(&cut, style)?.0 <= max_px {
            return Ok(cut);
        }
    }
    Ok("…".into())
}

/// How a legend entry shows its series.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Swatch {
    /// a line in this colour
    Line(RGBColor),
    /// a filled box in this colour at this opacity
    Fill(RGBColor, f64),
    /// a point with error bars in this colour
    Point(RGBColor),
}

const LEGEND_SWATCH: u32 = 28;
const LEGEND_PAD: u32 = 8;
/// A legend column wider than this share of the image moves under the chart.
const LEGEND_RIGHT_MAX: f64 = 0.3;

/// Where the legend goes and how its entries are laid out.
pub(crate) struct Legend {
    entries: Vec<(Swatch, String)>,
    /// rows of entry indices: one entry per row in a column on the right, several per row
    /// under the chart
    rows: Vec<Vec<usize>>,
    /// entry widths in px (swatch, gap and text)
    widths: Vec<u32>,
}

fn legend_row_px() -> i32 {
    LEGEND_SIZE as i32 + 10
}

/// The chart's area, the legend's area, and the legend laid out.
pub(crate) type LegendSplit<DB> = (DrawingArea<DB, Shift>, DrawingArea<DB, Shift>, Legend);

/// Splits `body` into the chart's area and the legend's: a column on the right when the
/// labels are short (at most 30 % of the width), else rows under the chart (labels cut with
/// "…" only if one alone is wider than the image).
pub(crate) fn split_legend<DB: DrawingBackend>(
    body: &DrawingArea<DB, Shift>,
    entries: Vec<(Swatch, String)>,
) -> std::result::Result<LegendSplit<DB>, DrawError>
where
    DB::ErrorType: 'static,
{
    let (w, h) = body.dim_in_pixel();
    let mut widths = Vec::with_capacity(entries.len());
    for (_, label) in &entries {
        let tw = body.estimate_text_size(label, &text(LEGEND_SIZE))?.0;
        widths.push(tw + LEGEND_SWATCH + 2 * LEGEND_PAD);
    }
    let column = widths.iter().copied().max().unwrap_or(0) + 2 * LEGEND_PAD;
    if column as f64 <= LEGEND_RIGHT_MAX * w as f64 {
        let rows = (0..entries.len()).map(|k| vec![k]).collect();
        let (chart, legend) = body.split_horizontally(w - column - 12);
        return Ok((
            chart,
            legend,
            Legend {
                entries,
                rows,
                widths,
            },
        ));
    }
    // rows under the chart, filled left to right
    let avail = w.saturating_sub(4 * LEGEND_PAD);
    let mut rows: Vec<Vec<usize>> = Vec::new();
    let mut used = 0;
    for (k, &ew) in widths.iter().enumerate() {
        match rows.last_mut() {
            Some(row) if used + ew + LEGEND_PAD <= avail => {
                row.push(k);
                used += ew + LEGEND_PAD;
            }
            _ => {
                rows.push(vec![k]);
                used = ew;
            }
        }
    }
    let height = legend_row_px() as u32 * rows.len() as u32 + 14;
    let (chart, legend) = body.split_vertically(h.saturating_sub(height));
    Ok((
        chart,
        legend,
        Legend {
            entries,
            rows,
            widths,
        },
    ))
}

/// Draws `legend` into its area (from [`split_legend`]) inside a thin grey box.
pub(crate) fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    legend: &Legend,
) -> std::result::Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    if legend.entries.is_empty() {
        return Ok(());
    }
    let (w, _) = area.dim_in_pixel();
    let row = legend_row_px();
    let style = text(LEGEND_SIZE).pos(plotters::style::text_anchor::Pos::new(
        plotters::style::text_anchor::HPos::Left,
        plotters::style::text_anchor::VPos::Center,
    ));
    let column = legend.rows.iter().all(|r| r.len() == 1);
    let top = if column { 10 } else { 4 };
    let width = legend
        .rows
        .iter()
        .map(|r| {
            r.iter()
                .map(|&k| legend.widths[k] + LEGEND_PAD)
                .sum::<u32>()
        })
        .max()
        .unwrap_or(0)
        .min(w.saturating_sub(8)) as i32;
    let x_box = if column { 2 } else { 12 };
    let height = row * legend.rows.len() as i32 + 8;
    area.draw(&Rectangle::new(
        [(x_box, top), (x_box + width, top + height)],
        ShapeStyle::from(&RGBColor(0xBB, 0xBB, 0xBB)).stroke_width(1),
    ))?;
    for (r, entries) in legend.rows.iter().enumerate() {
        let y = top + 4 + row * r as i32 + row / 2;
        let mut x = x_box + LEGEND_PAD as i32;
        for &k in entries {
            let (swatch, label) = &legend.entries[k];
            let (x0, x1) = (x, x + LEGEND_SWATCH as i32);
            match *swatch {
                Swatch::Line(c) => {
                    area.draw(&PathElement::new(vec![(x0, y), (x1, y)], c.stroke_width(3)))?;
                }
                Swatch::Fill(c, a) => {
                    area.draw(&Rectangle::new(
                        [(x0, y - row / 3), (x1, y + row / 3)],
                        c.mix(a).filled(),
                    ))?;
                }
                Swatch::Point(c) => {
                    let m = (x0 + x1) / 2;
                    area.draw(&PathElement::new(
                        vec![(m, y - 7), (m, y + 7)],
                        c.stroke_width(2),
                    ))?;
                    area.draw(&Circle::new((m, y), 5, c.filled()))?;
                }
            }
            let text_x = x1 + LEGEND_PAD as i32;
            let max_text = (x_box + width - text_x - LEGEND_PAD as i32).max(10) as u32;
            let label = fit(area, label, &style, max_text)?;
            area.draw_text(&label, &style, (text_x, y))?;
            x += (legend.widths[k] + LEGEND_PAD) as i32;
        }
    }
    Ok(())
}

/// A tick-label formatter for an axis that spans `lo..hi`: enough decimals to tell ticks apart,
/// and thousands as `k`, millions as `M` once the values reach 10 000 (`1.5M` env steps).
pub fn tick_formatter(lo: f64, hi: f64) -> impl Fn(&f64) -> String {
    let span = (hi - lo).abs().max(f64::MIN_POSITIVE);
    let big = lo.abs().max(hi.abs()) >= 1e4;
    // a tick spacing is about span / 10
    let (scale, suffix) = if !big {
        (1.0, "")
    } else if lo.abs().max(hi.abs()) >= 1e6 {
        (1e6, "M")
    } else {
        (1e3, "k")
    };
    let decimals = (-(span / scale / 10.0).log10()).ceil().clamp(0.0, 6.0) as usize;
    move |v: &f64| {
        if *v == 0.0 {
            return "0".into();
        }
        let v = *v / scale;
        let mut s = format!("{v:.decimals$}");
        if s.contains('.') {
            s = s.trim_end_matches('0').trim_end_matches('.').to_string();
        }
        if s == "-0" {
            s = "0".into();
        }
        // a typographic minus sign
        format!("{}{suffix}", s.replace('-', "\u{2212}"))
    }
}

/// The x label area height in px: tick labels and the axis description under them.
pub(crate) const X_LABEL_AREA: u32 = AXIS_SIZE + TICK_SIZE + 22;

/// The y label area width in px that the tick labels of `lo..hi` and a rotated axis
/// description need.
pub(crate) fn y_label_area<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    lo: f64,
    hi: f64,
) -> std::result::Result<u32, DrawError>
where
    DB::ErrorType: 'static,
{
    let f = tick_formatter(lo, hi);
    let mut w = 0;
    for k in 0..=20 {
        let v = lo + (hi - lo) * k as f64 / 20.0;
        w = w.max(area.estimate_text_size(&f(&v), &text(TICK_SIZE))?.0);
    }
    Ok(w + AXIS_SIZE + 28)
}

/// `lo..hi` widened by `frac` of its span on each side (a flat range becomes ±1 around it,
/// or ±|v|/10).
pub(crate) fn padded(lo: f64, hi: f64, frac: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi > lo {
        let pad = (hi - lo) * frac;
        (lo - pad, hi + pad)
    } else {
        let pad = if lo == 0.0 { 1.0 } else { lo.abs() / 10.0 };
        (lo - pad, hi + pad)
    }
}

/// The chart type of every figure but the graph: f64 on both axes.
pub(crate) type XY = Cartesian2d<RangedCoordf64, RangedCoordf64>;

/// Light grey grid, black axes, tick labels and axis descriptions of the house style.
pub(crate) fn mesh_style<'a, 'b, DB: DrawingBackend>(
    chart: &'b mut ChartContext<'a, DB, XY>,
    spec: &PlotSpec,
    x_fmt: &'b dyn Fn(&f64) -> String,
    y_fmt: &'b dyn Fn(&f64) -> String,
) -> plotters::chart::MeshStyle<'a, 'b, RangedCoordf64, RangedCoordf64, DB> {
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(spec.x_label.clone())
        .y_desc(spec.y_label.clone())
        .x_label_formatter(x_fmt)
        .y_label_formatter(y_fmt)
        .label_style(text(TICK_SIZE))
        .axis_desc_style(text(AXIS_SIZE))
        .bold_line_style(RGBColor(0xDD, 0xDD, 0xDD))
        .light_line_style(TRANSPARENT)
        .axis_style(BLACK.stroke_width(1))
        .x_labels(8)
        .y_labels(7);
    mesh
}
