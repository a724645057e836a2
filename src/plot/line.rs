//! Line plots: one line per [`Series`], each with an optional shaded band (a learning curve's
//! spread over seeds), a legend beside the chart, and a dashed reference line if asked for.

use super::style::{self, DrawError, Figure, PlotSpec, Swatch, XY};
use super::{PlotError, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One line: points `(x[i], y[i])` joined in order, with an optional band drawn behind it.
/// Non-finite points are gaps.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// the legend text
    pub label: String,
    /// x values, shape (n,), in the unit of the spec's x label
    pub x: Vec<f64>,
    /// y values, shape (n,), in the unit of the spec's y label
    pub y: Vec<f64>,
    /// the band's lower and upper edges at each x, each of shape (n,) (none: no band)
    pub band: Option<(Vec<f64>, Vec<f64>)>,
}

impl Series {
    /// A series without a band.
    pub fn new(label: &str, x: Vec<f64>, y: Vec<f64>) -> Self {
        Self {
            label: label.into(),
            x,
            y,
            band: None,
        }
    }

    fn check(&self) -> Result<()> {
        let n = self.x.len();
        let bad = |what: &str, len: usize| PlotError::Input {
            message: format!(
                "series {:?}: {what} has {len} values, x has {n}",
                self.label
            ),
        };
        if self.y.len() != n {
            return Err(bad("y", self.y.len()));
        }
        if let Some((lo, hi)) = &self.band {
            if lo.len() != n {
                return Err(bad("the band's lower edge", lo.len()));
            }
            if hi.len() != n {
                return Err(bad("the band's upper edge", hi.len()));
            }
        }
        Ok(())
    }
}

/// Draws `series` as lines (colour `k` of the Okabe–Ito palette for series `k`, bands in the
/// same colour at 20 % opacity) into `path`, a `.png` or `.svg` file; the legend stands right
/// of the chart, and `band_label`, if given, adds a grey legend entry saying what the bands
/// are (e.g. "shaded: min–max over seeds"). Returns `path`.
pub fn line_plot(
    series: &[Series],
    spec: &PlotSpec,
    band_label: Option<&str>,
    path: &Path,
) -> Result<PathBuf> {
    if series.is_empty() {
        return Err(PlotError::Input {
            message: format!("{}: no series to draw", path.display()),
        });
    }
    for s in series {
        s.check()?;
    }
    let fig = LineFigure {
        series,
        spec,
        band_label,
    };
    style::render(&fig, spec.width, spec.height, path)
}

struct LineFigure<'a> {
    series: &'a [Series],
    spec: &'a PlotSpec,
    band_label: Option<&'a str>,
}

/// The finite `lo..hi` of some values (`None` if there are none).
pub(crate) fn finite_range<'a>(values: impl Iterator<Item = &'a f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, &v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Runs of consecutive indices where every value of `cols` at that index is finite.
pub(crate) fn finite_runs(n: usize, ok: impl Fn(usize) -> bool) -> Vec<std::ops::Range<usize>> {
    let mut runs = Vec::new();
    let mut start = None;
    for i in 0..=n {
        let good = i < n && ok(i);
        match (good, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                runs.push(s..i);
                start = None;
            }
            _ => {}
        }
    }
    runs
}

impl Figure for LineFigure<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let body = style::frame(root, self.spec)?;

        // legend column on the right
        let mut entries: Vec<(Swatch, String)> = self
            .series
            .iter()
            .enumerate()
            .map(|(k, s)| (Swatch::Line(style::colour(k)), s.label.clone()))
            .collect();
        let any_band = self.series.iter().any(|s| s.band.is_some());
        if let (Some(label), true) = (self.band_label, any_band) {
            entries.push((
                Swatch::Fill(RGBColor(0x80, 0x80, 0x80), 0.35),
                label.to_string(),
            ));
        }
        let (chart_area, legend_area, legend) = style::split_legend(&body, entries)?;

        // data ranges
        let xr = finite_range(self.series.iter().flat_map(|s| s.x.iter()));
        let yr = finite_range(self.series.iter().flat_map(|s| {
            let band = s
                .band
                .iter()
                .flat_map(|(lo, hi)| lo.iter().chain(hi.iter()));
            s.y.iter().chain(band).chain(self.spec.reference_y.iter())
        }));
        let (x0, x1) = match xr {
            Some((lo, hi)) if hi > lo => (lo, hi),
            Some((lo, hi)) => style::padded(lo, hi, 0.0),
            None => (0.0, 1.0),
        };
        let (y0, y1) = yr
            .map(|(lo, hi)| style::padded(lo, hi, 0.05))
            .unwrap_or((0.0, 1.0));

        let ya = style::y_label_area(&chart_area, y0, y1)?;
        let mut chart = ChartBuilder::on(&chart_area)
            .margin_top(10)
            .margin_right(24)
            .margin_left(6)
            .x_label_area_size(style::X_LABEL_AREA)
            .y_label_area_size(ya)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        let (xf, yf) = (style::tick_formatter(x0, x1), style::tick_formatter(y0, y1));
        style::mesh_style(&mut chart, self.spec, &xf, &yf).draw()?;
        draw_reference(&mut chart, self.spec, x0, x1)?;

        // bands first, so that every line stays on top of every band
        for (k, s) in self.series.iter().enumerate() {
            let Some((lo, hi)) = &s.band else { continue };
            let c = style::colour(k);
            for r in finite_runs(s.x.len(), |i| {
                s.x[i].is_finite() && lo[i].is_finite() && hi[i].is_finite()
            }) {
                let mut poly: Vec<(f64, f64)> = r.clone().map(|i| (s.x[i], hi[i])).collect();
                poly.extend(r.rev().map(|i| (s.x[i], lo[i])));
                chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.2).filled())))?;
            }
        }
        for (k, s) in self.series.iter().enumerate() {
            let c = style::colour(k);
            for r in finite_runs(s.x.len(), |i| s.x[i].is_finite() && s.y[i].is_finite()) {
                if r.len() == 1 {
                    let i = r.start;
                    chart.draw_series(std::iter::once(Circle::new(
                        (s.x[i], s.y[i]),
                        4,
                        c.filled(),
                    )))?;
                } else {
                    chart.draw_series(LineSeries::new(
                        r.map(|i| (s.x[i], s.y[i])),
                        c.stroke_width(2),
                    ))?;
                }
            }
        }
        style::draw_legend(&legend_area, &legend)?;
        Ok(())
    }
}

/// The spec's dashed grey reference line across `x0..x1`, if it has one.
pub(crate) fn draw_reference<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, XY>,
    spec: &PlotSpec,
    x0: f64,
    x1: f64,
) -> std::result::Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    if let Some(y) = spec.reference_y.filter(|y| y.is_finite()) {
        chart.draw_series(DashedLineSeries::new(
            [(x0, y), (x1, y)],
            8,
            6,
            RGBColor(0x55, 0x55, 0x55).stroke_width(1),
        ))?;
    }
    Ok(())
}
