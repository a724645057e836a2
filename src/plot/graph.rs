//! Node-link drawings: agents as labelled nodes at positions in the unit square, edges as
//! lines whose width is proportional to their weight, several panels side by side (one
//! Waterworld episode at several moments: agent positions, and beside them the inferred graph).

use super::style::{self, DrawError, Figure, PlotSpec};
use super::{PlotError, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

/// A node: a labelled dot.
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    /// its text: up to 3 characters are written inside the dot, longer ones beside it
    pub label: String,
    /// position in the unit square, x to the right, 0 to 1
    pub x: f64,
    /// position in the unit square, y upwards, 0 to 1
    pub y: f64,
    /// palette colour index (the agent, or its role)
    pub group: usize,
}

/// An edge between two nodes of the same panel, drawn as a straight line.
#[derive(Clone, Debug, PartialEq)]
pub struct Edge {
    /// index of one end in the panel's nodes
    pub from: usize,
    /// index of the other end
    pub to: usize,
    /// weight, ≥ 0; the line width is proportional to it (the largest weight over all panels
    /// gets 8 px), and a weight of 0 draws nothing
    pub weight: f64,
}

/// One panel: a title over a unit square with nodes and edges.
#[derive(Clone, Debug, PartialEq)]
pub struct GraphPanel {
    /// the text over the square (`t = 100 steps`, `graph at t = 100`)
    pub title: String,
    /// the nodes, shape (n,)
    pub nodes: Vec<Node>,
    /// the edges between them
    pub edges: Vec<Edge>,
}

/// Positions of `n` nodes evenly spaced on a circle in the unit square, node 0 at the top,
/// counter-clockwise: a layout for a graph panel whose nodes have no position of their own.
pub fn circle_layout(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|k| {
            let a =
                std::f64::consts::FRAC_PI_2 + std::f64::consts::TAU * k as f64 / n.max(1) as f64;
            (0.5 + 0.4 * a.cos(), 0.5 + 0.4 * a.sin())
        })
        .collect()
}

/// Widest edge in px.
const MAX_EDGE_PX: f64 = 8.0;
/// Node dot radius in px.
const NODE_PX: i32 = 13;

/// An image height in px for `panels` panels, `columns` per row, in an image `width` px wide:
/// square panels under a title, over a one-line note.
pub fn suggested_height(width: u32, panels: usize, columns: usize) -> u32 {
    let columns = columns.clamp(1, panels.max(1));
    let rows = panels.max(1).div_ceil(columns) as u32;
    let cell = width / columns as u32;
    rows * (cell + style::AXIS_SIZE + 4) + style::TITLE_SIZE + style::TICK_SIZE + 40
}

/// Draws `panels` into `path` (`.png` or `.svg`), `columns` panels per row (rows as needed),
/// under the spec's title and over its note (the spec's axis labels are not used); each panel
/// is the largest square its cell holds, so [`suggested_height`] leaves no empty band. Returns
/// `path`.
pub fn graph_plot(
    panels: &[GraphPanel],
    columns: usize,
    spec: &PlotSpec,
    path: &Path,
) -> Result<PathBuf> {
    if panels.is_empty() || columns == 0 {
        return Err(PlotError::Input {
            message: format!(
                "{}: a graph plot needs panels and columns ≥ 1",
                path.display()
            ),
        });
    }
    for p in panels {
        for n in &p.nodes {
            if !(n.x.is_finite() && n.y.is_finite()) {
                return Err(PlotError::Input {
                    message: format!(
                        "panel {:?}: node {:?} has a non-finite position",
                        p.title, n.label
                    ),
                });
            }
        }
        for e in &p.edges {
            if e.from >= p.nodes.len() || e.to >= p.nodes.len() {
                return Err(PlotError::Input {
                    message: format!(
                        "panel {:?}: edge {} - {} but {} nodes",
                        p.title,
                        e.from,
                        e.to,
                        p.nodes.len()
                    ),
                });
            }
            if !(e.weight.is_finite() && e.weight >= 0.0) {
                return Err(PlotError::Input {
                    message: format!(
                        "panel {:?}: edge {} - {} has weight {}, expected finite and ≥ 0",
                        p.title, e.from, e.to, e.weight
                    ),
                });
            }
        }
    }
    let fig = GraphFigure {
        panels,
        columns: columns.min(panels.len()),
        spec,
    };
    style::render(&fig, spec.width, spec.height, path)
}

struct GraphFigure<'a> {
    panels: &'a [GraphPanel],
    columns: usize,
    spec: &'a PlotSpec,
}

/// Black or white, whichever reads better on `c` (by relative luminance).
fn ink_on(c: RGBColor) -> RGBColor {
    let l = 0.2126 * c.0 as f64 + 0.7152 * c.1 as f64 + 0.0722 * c.2 as f64;
    if l > 140.0 {
        BLACK
    } else {
        WHITE
    }
}

impl Figure for GraphFigure<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let body = style::frame(root, self.spec)?;
        let rows = self.panels.len().div_ceil(self.columns);
        let cells = body.split_evenly((rows, self.columns));
        let w_max = self
            .panels
            .iter()
            .flat_map(|p| p.edges.iter().map(|e| e.weight))
            .fold(0.0f64, f64::max);
        let title_style = style::text(style::AXIS_SIZE).pos(Pos::new(HPos::Center, VPos::Top));
        for (panel, cell) in self.panels.iter().zip(&cells) {
            let (cw, ch) = cell.dim_in_pixel();
            let title = style::fit(cell, &panel.title, &title_style, cw.saturating_sub(8))?;
            cell.draw_text(&title, &title_style, (cw as i32 / 2, 4))?;
            // the largest square under the title, centred
            let top = style::AXIS_SIZE as i32 + 12;
            let side = (cw as i32 - 16).min(ch as i32 - top - 8).max(20);
            let left = (cw as i32 - side) / 2;
            let square = cell.clone().shrink((left, top), (side, side));
            let pad = (NODE_PX as f64 + 2.0) / side as f64;
            let mut chart =
                ChartBuilder::on(&square).build_cartesian_2d(-pad..1.0 + pad, -pad..1.0 + pad)?;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(-pad, -pad), (1.0 + pad, 1.0 + pad)],
                RGBColor(0xBB, 0xBB, 0xBB).stroke_width(1),
            )))?;
            for e in &panel.edges {
                if e.weight <= 0.0 || w_max <= 0.0 {
                    continue;
                }
                let (a, b) = (&panel.nodes[e.from], &panel.nodes[e.to]);
                let f = e.weight / w_max;
                let width = (MAX_EDGE_PX * f).round().max(1.0) as u32;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(a.x, a.y), (b.x, b.y)],
                    RGBColor(0x33, 0x33, 0x33)
                        .mix(0.35 + 0.5 * f)
                        .stroke_width(width),
                )))?;
            }
            let inside = style::text(style::TICK_SIZE).pos(Pos::new(HPos::Center, VPos::Center));
            let beside = style::text(style::TICK_SIZE).pos(Pos::new(HPos::Left, VPos::Center));
            for n in &panel.nodes {
                let c = style::colour(n.group);
                chart.draw_series(std::iter::once(Circle::new(
                    (n.x, n.y),
                    NODE_PX,
                    c.filled(),
                )))?;
                chart.draw_series(std::iter::once(Circle::new(
                    (n.x, n.y),
                    NODE_PX,
                    BLACK.stroke_width(1),
                )))?;
                let (px, py) = chart.backend_coord(&(n.x, n.y));
                if n.label.chars().count() <= 3 {
                    root.draw_text(&n.label, &inside.color(&ink_on(c)), (px, py))?;
                } else {
                    root.draw_text(&n.label, &beside, (px + NODE_PX + 3, py))?;
                }
            }
        }
        Ok(())
    }
}
