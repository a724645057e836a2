//! Grouped bar charts with error bars: one group of bars per category (an env), one bar per
//! [`BarSeries`] (a method) in each group, e.g. each method's return divided by SMAL's, with a
//! dashed reference line at 1.

use super::style::{self, DrawError, Figure, PlotSpec, Swatch};
use super::{PlotError, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

/// One bar per category, all in one colour and one legend entry.
#[derive(Clone, Debug, PartialEq)]
pub struct BarSeries {
    /// the legend text (a method)
    pub label: String,
    /// bar heights, shape (categories,), in the unit of the spec's y label; NaN: no bar there
    pub values: Vec<f64>,
    /// error bar ends `(low, high)` in y units, shape (categories,) (none: no error bars; a
    /// non-finite end: none at that bar)
    pub intervals: Option<Vec<(f64, f64)>>,
}

/// Draws grouped bars into `path` (`.png` or `.svg`): category `i` is a group of bars,
/// labelled under the x axis with `categories[i]`, and series `k` is bar `k` of every group in
/// palette colour `k`, from 0 to its value, with its error bar in black. Returns `path`.
pub fn bar_plot(
    categories: &[String],
    series: &[BarSeries],
    spec: &PlotSpec,
    path: &Path,
) -> Result<PathBuf> {
    if categories.is_empty() || series.is_empty() {
        return Err(PlotError::Input {
            message: format!("{}: a bar plot needs categories and series", path.display()),
        });
    }
    for s in series {
        let n = categories.len();
        if s.values.len() != n {
            return Err(PlotError::Input {
                message: format!(
                    "bar series {:?}: {} values for {n} categories",
                    s.label,
                    s.values.len()
                ),
            });
        }
        if let Some(iv) = &s.intervals {
            if iv.len() != n {
                return Err(PlotError::Input {
                    message: format!(
                        "bar series {:?}: {} intervals for {n} categories",
                        s.label,
                        iv.len()
                    ),
                });
            }
        }
    }
    let fig = BarFigure {
        categories,
        series,
        spec,
    };
    style::render(&fig, spec.width, spec.height, path)
}

struct BarFigure<'a> {
    categories: &'a [String],
    series: &'a [BarSeries],
    spec: &'a PlotSpec,
}

/// Fraction of a category's width that its bars fill.
const GROUP_FILL: f64 = 0.8;

impl Figure for BarFigure<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let body = style::frame(root, self.spec)?;
        let entries: Vec<(Swatch, String)> = self
            .series
            .iter()
            .enumerate()
            .map(|(k, s)| (Swatch::Fill(style::colour(k), 1.0), s.label.clone()))
            .collect();
        let (chart_area, legend_area, legend) = style::split_legend(&body, entries)?;

        // y from 0 (or below, for negative bars) to the highest bar or error bar end
        let ends = self.series.iter().flat_map(|s| {
            let iv = s.intervals.iter().flatten().flat_map(|&(a, b)| [a, b]);
            s.values.iter().copied().chain(iv).collect::<Vec<_>>()
        });
        let (mut lo, mut hi) = (0.0f64, 0.0f64);
        for v in ends.chain(self.spec.reference_y).filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let (y0, y1) = style::padded(lo, hi, 0.06);
        let y0 = if lo >= 0.0 { 0.0 } else { y0 };
        let n = self.categories.len() as f64;

        let ya = style::y_label_area(&chart_area, y0, y1)?;
        let mut chart = ChartBuilder::on(&chart_area)
            .margin_top(10)
            .margin_right(24)
            .margin_left(6)
            .x_label_area_size(style::X_LABEL_AREA + 6)
            .y_label_area_size(ya)
            .build_cartesian_2d(0.0..n, y0..y1)?;
        let yf = style::tick_formatter(y0, y1);
        let none = |_: &f64| String::new();
        style::mesh_style(&mut chart, self.spec, &none, &yf)
            .disable_x_mesh()
            .x_labels(0)
            .draw()?;

        let k_n = self.series.len() as f64;
        let bw = GROUP_FILL / k_n;
        for (k, s) in self.series.iter().enumerate() {
            let c = style::colour(k);
            for (i, &v) in s.values.iter().enumerate() {
                if !v.is_finite() {
                    continue;
                }
                let left = i as f64 + (1.0 - GROUP_FILL) / 2.0 + bw * k as f64;
                let (a, b) = (left + bw * 0.08, left + bw * 0.92);
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(a, 0.0), (b, v)],
                    c.filled(),
                )))?;
                if let Some((e0, e1)) = s.intervals.as_ref().map(|iv| iv[i]) {
                    if e0.is_finite() && e1.is_finite() {
                        let m = (a + b) / 2.0;
                        let cap = (b - a) * 0.25;
                        let st = BLACK.stroke_width(2);
                        chart.draw_series([
                            PathElement::new(vec![(m, e0), (m, e1)], st),
                            PathElement::new(vec![(m - cap, e0), (m + cap, e0)], st),
                            PathElement::new(vec![(m - cap, e1), (m + cap, e1)], st),
                        ])?;
                    }
                }
            }
        }
        super::line::draw_reference(&mut chart, self.spec, 0.0, n)?;

        // category names under the axis, centred on their groups
        let label_style = style::text(style::TICK_SIZE).pos(Pos::new(HPos::Center, VPos::Top));
        let (px0, _) = chart.backend_coord(&(0.0, y0));
        let (px1, py) = chart.backend_coord(&(1.0, y0));
        let slot = (px1 - px0).max(10) as u32;
        for (i, name) in self.categories.iter().enumerate() {
            let (x, _) = chart.backend_coord(&(i as f64 + 0.5, y0));
            let name = style::fit(root, name, &label_style, slot.saturating_sub(6))?;
            root.draw_text(&name, &label_style, (x, py + 8))?;
        }
        style::draw_legend(&legend_area, &legend)?;
        Ok(())
    }
}
