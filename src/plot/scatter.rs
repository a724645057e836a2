//! Scatter plots with error bars in x and y: one marker colour per [`ScatterSeries`], each
//! point optionally labelled (e.g. edges against return, one point per sparsity weight λ, one
//! series per env).

use super::style::{self, DrawError, Figure, PlotSpec, Swatch};
use super::{PlotError, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

/// One point with optional error bars and a label drawn beside it.
#[derive(Clone, Debug, PartialEq)]
pub struct ScatterPoint {
    /// x, in the unit of the spec's x label
    pub x: f64,
    /// y, in the unit of the spec's y label
    pub y: f64,
    /// horizontal error bar ends `(low, high)` in x units
    pub x_interval: Option<(f64, f64)>,
    /// vertical error bar ends `(low, high)` in y units
    pub y_interval: Option<(f64, f64)>,
    /// text beside the point (`λ=0.01`)
    pub label: Option<String>,
}

impl ScatterPoint {
    /// A point without error bars or label.
    pub fn new(x: f64, y: f64) -> Self {
        Self {
            x,
            y,
            x_interval: None,
            y_interval: None,
            label: None,
        }
    }
}

/// Points in one colour with one legend entry.
#[derive(Clone, Debug, PartialEq)]
pub struct ScatterSeries {
    /// the legend text
    pub label: String,
    /// the points, shape (n,)
    pub points: Vec<ScatterPoint>,
    /// join the points in order with a thin line (a sweep over one setting)
    pub connect: bool,
}

/// Draws `series` as points with error bars into `path` (`.png` or `.svg`), series `k` in
/// palette colour `k`, each point's label to its upper right. Returns `path`.
pub fn scatter_plot(series: &[ScatterSeries], spec: &PlotSpec, path: &Path) -> Result<PathBuf> {
    if series.iter().all(|s| s.points.is_empty()) {
        return Err(PlotError::Input {
            message: format!("{}: no points to draw", path.display()),
        });
    }
    let fig = ScatterFigure { series, spec };
    style::render(&fig, spec.width, spec.height, path)
}

struct ScatterFigure<'a> {
    series: &'a [ScatterSeries],
    spec: &'a PlotSpec,
}

fn ends(v: f64, iv: Option<(f64, f64)>) -> [f64; 3] {
    let (a, b) = iv.unwrap_or((v, v));
    [v, a, b]
}

impl Figure for ScatterFigure<'_> {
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
            .map(|(k, s)| (Swatch::Point(style::colour(k)), s.label.clone()))
            .collect();
        let (chart_area, legend_area, legend) = style::split_legend(&body, entries)?;

        let points = || self.series.iter().flat_map(|s| s.points.iter());
        let xs: Vec<f64> = points().flat_map(|p| ends(p.x, p.x_interval)).collect();
        let ys: Vec<f64> = points()
            .flat_map(|p| ends(p.y, p.y_interval))
            .chain(self.spec.reference_y)
            .collect();
        let (x0, x1) = super::line::finite_range(xs.iter())
            .map(|(a, b)| style::padded(a, b, 0.08))
            .unwrap_or((0.0, 1.0));
        let (y0, y1) = super::line::finite_range(ys.iter())
            .map(|(a, b)| style::padded(a, b, 0.08))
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
        super::line::draw_reference(&mut chart, self.spec, x0, x1)?;

        let label_style = style::text(style::TICK_SIZE).pos(Pos::new(HPos::Left, VPos::Top));
        // label boxes already drawn, in pixels (x0, y0, x1, y1), so later labels move aside
        let mut placed: Vec<(i32, i32, i32, i32)> = Vec::new();
        for (k, s) in self.series.iter().enumerate() {
            let c = style::colour(k);
            let finite: Vec<&ScatterPoint> = s
                .points
                .iter()
                .filter(|p| p.x.is_finite() && p.y.is_finite())
                .collect();
            if s.connect && finite.len() > 1 {
                chart.draw_series(LineSeries::new(
                    finite.iter().map(|p| (p.x, p.y)),
                    c.mix(0.6).stroke_width(1),
                ))?;
            }
            for p in &finite {
                let st = c.stroke_width(2);
                if let Some((a, b)) = p.y_interval.filter(|(a, b)| a.is_finite() && b.is_finite()) {
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(p.x, a), (p.x, b)],
                        st,
                    )))?;
                }
                if let Some((a, b)) = p.x_interval.filter(|(a, b)| a.is_finite() && b.is_finite()) {
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(a, p.y), (b, p.y)],
                        st,
                    )))?;
                }
                chart.draw_series(std::iter::once(Circle::new((p.x, p.y), 5, c.filled())))?;
                if let Some(label) = &p.label {
                    let (px, py) = chart.backend_coord(&(p.x, p.y));
                    let (w, h) = root
                        .estimate_text_size(label, &label_style)
                        .map(|(w, h)| (w as i32, h as i32))
                        .unwrap_or((7 * label.chars().count() as i32, 14));
                    let at = label_spot((px, py), (w, h), &placed);
                    placed.push((at.0, at.1, at.0 + w, at.1 + h));
                    root.draw_text(label, &label_style, at)?;
                }
            }
        }
        style::draw_legend(&legend_area, &legend)?;
        Ok(())
    }
}

/// Where a point label of size `(w, h)` pixels goes beside the marker at `p`: the first of
/// eight spots around it (right above, right below, left above, left below, then twice as far
/// up and down) whose box overlaps none of `placed`, else the first spot. Returns the box's
/// top-left corner.
fn label_spot(p: (i32, i32), (w, h): (i32, i32), placed: &[(i32, i32, i32, i32)]) -> (i32, i32) {
    let (x, y) = p;
    let spots = [
        (x + 7, y - h - 2),
        (x + 7, y + 2),
        (x - 7 - w, y - h - 2),
        (x - 7 - w, y + 2),
        (x + 7, y - 2 * h - 4),
        (x + 7, y + h + 4),
        (x - 7 - w, y - 2 * h - 4),
        (x - 7 - w, y + h + 4),
    ];
    let free = |&(sx, sy): &(i32, i32)| {
        placed
            .iter()
            .all(|&(a, b, c, d)| sx + w <= a || sx >= c || sy + h <= b || sy >= d)
    };
    spots.iter().copied().find(free).unwrap_or(spots[0])
}

#[cfg(test)]
mod tests {
    use super::label_spot;

    #[test]
    fn labels_move_aside_from_placed_ones() {
        let first = label_spot((100, 100), (40, 12), &[]);
        assert_eq!(first, (107, 86));
        let taken = [(first.0, first.1, first.0 + 40, first.1 + 12)];
        let second = label_spot((102, 101), (40, 12), &taken);
        assert_eq!(second, (109, 103), "below the first, not on it");
    }
}
