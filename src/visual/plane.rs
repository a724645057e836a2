//! Waterworld frames drawn in 2-D with plotters: the arena, the discs by kind, the pursuers'
//! ids, and the graph as lines whose width follows the edge weight.

use super::frame::Frame;
use super::{Result, VisualError};
use crate::algos::core::TraceStep;
use plotters::prelude::*;

/// Colour of a disc kind (the same as the recording's `/scene`).
fn colour(kind: &str) -> RGBColor {
    match kind {
        "pursuer" => RGBColor(51, 115, 230),
        "food" => RGBColor(51, 191, 77),
        "poison" => RGBColor(217, 51, 51),
        _ => RGBColor(115, 115, 115),
    }
}

/// Draws `frame` of an arena `[0, size]²` (and the graph it acts with, if any) into `rgb`,
/// shape (height, width, 3), rows top-down.
pub fn draw(
    frame: &Frame,
    size: f64,
    graph: Option<&TraceStep>,
    width: usize,
    height: usize,
    rgb: &mut Vec<u8>,
) -> Result<()> {
    let draw_err = |e: String| VisualError::Video {
        path: "(frame)".into(),
        message: format!("drawing a Waterworld frame: {e}"),
    };
    rgb.clear();
    rgb.resize(3 * width * height, 0);
    let _ = crate::plot::style::register_font();
    let root = BitMapBackend::with_buffer(rgb.as_mut_slice(), (width as u32, height as u32))
        .into_drawing_area();
    root.fill(&RGBColor(217, 235, 255))
        .map_err(|e| draw_err(e.to_string()))?;
    // the square fills the shorter side, centred
    let side = width.min(height) as f64;
    let (ox, oy) = (0.5 * (width as f64 - side), 0.5 * (height as f64 - side));
    let px = |p: [f64; 2]| -> (i32, i32) {
        (
            (ox + p[0] / size * side).round() as i32,
            (oy + (1.0 - p[1] / size) * side).round() as i32,
        )
    };
    let scale = side / size;
    root.draw(&Rectangle::new(
        [px([0.0, size]), px([size, 0.0])],
        ShapeStyle::from(&BLACK).stroke_width(1),
    ))
    .map_err(|e| draw_err(e.to_string()))?;
    let discs = |kinds: &[&str]| -> Result<()> {
        for kind in kinds {
            for d in frame.discs.iter().filter(|d| d.kind == *kind) {
                let r = (d.radius * scale).round().max(2.0) as i32;
                root.draw(&Circle::new(px(d.centre), r, colour(kind).filled()))
                    .map_err(|e| draw_err(e.to_string()))?;
            }
        }
        Ok(())
    };
    discs(&["obstacle", "food", "poison"])?;
    if let Some(g) = graph {
        let n = g.agents.len();
        let centre = |id: crate::envs::AgentId| {
            frame
                .discs
                .iter()
                .find(|d| d.kind == "pursuer" && d.index == id as usize)
                .map(|d| d.centre)
        };
        for i in 0..n {
            for j in 0..n {
                let w = g.weights.get(i * n + j).copied().unwrap_or(0.0);
                if i == j || w.is_nan() || w < 0.01 {
                    continue;
                }
                let (Some(a), Some(b)) = (centre(g.agents[i]), centre(g.agents[j])) else {
                    continue;
                };
                // edge j → i: the half of the line at the receiver i
                let mid = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
                let width_px = (1.0 + 5.0 * w.min(1.0)).round() as u32;
                root.draw(&PathElement::new(
                    vec![px(mid), px(a)],
                    RGBColor(242, 140, 25).stroke_width(width_px),
                ))
                .map_err(|e| draw_err(e.to_string()))?;
            }
        }
    }
    // the pursuers over their edges
    discs(&["pursuer"])?;
    if crate::plot::style::register_font().is_ok() {
        let style = (crate::plot::style::FONT, (side / 30.0).max(9.0))
            .into_font()
            .color(&BLACK);
        for d in frame.discs.iter().filter(|d| d.kind == "pursuer") {
            let (x, y) = px(d.centre);
            root.draw(&Text::new(d.index.to_string(), (x + 4, y - 12), &style))
                .map_err(|e| draw_err(e.to_string()))?;
        }
    }
    root.present().map_err(|e| draw_err(e.to_string()))?;
    Ok(())
}
