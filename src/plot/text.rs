//! Text metrics and bitmap text of the bundled font: a drawing-backend wrapper that measures
//! every string with the font's own advances, kerning, ascent and descent, and (on bitmaps)
//! rasterises each glyph at its side bearing with anti-aliasing.
//!
//! plotters' own `ab_glyph` text code drops each glyph's left side bearing (a centred `·`
//! lands at the left of its cell, letter spacing wobbles), puts the baseline half a font size
//! below the top of the text box (capitals rise above it), and measures text at another size
//! than the `font-size` its SVG backend writes (`s / 1.24` px for a size `s`). Here a size `s`
//! is an em of `s / 1.24` px in both formats, so one layout fits PNG and SVG; SVG text itself
//! stays a `<text>` element.

use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
};

/// The bundled font, parsed once.
fn font() -> &'static FontRef<'static> {
    static FONT: std::sync::OnceLock<FontRef<'static>> = std::sync::OnceLock::new();
    FONT.get_or_init(|| {
        FontRef::try_from_slice(super::style::DEJAVU_SANS)
            .expect("the bundled font parses (checked by style::register_font)")
    })
}

/// Whether the bundled font parses.
pub(crate) fn font_ok() -> bool {
    FontRef::try_from_slice(super::style::DEJAVU_SANS).is_ok()
}

/// plotters' SVG backend writes a font size `s` as `font-size="s / 1.24"`.
const SVG_EM: f64 = 1.24;

/// The ab_glyph scale of plotters' font size `size`: an em of `size / 1.24` px, the SVG
/// `font-size` (ab_glyph scales the ascent-to-descent height, not the em).
fn scale(size: f64) -> PxScale {
    let f = font();
    let upem = f.units_per_em().unwrap_or(2048.0);
    let height = f.height_unscaled();
    PxScale::from((size / SVG_EM) as f32 * height / upem)
}

/// Width and height in px of `text` at `size` px (height: ascent to descent).
pub(crate) fn measure(text: &str, size: f64) -> (f32, f32) {
    let sf = font().as_scaled(scale(size));
    let mut w = 0.0;
    let mut prev = None;
    for c in text.chars() {
        let id = sf.glyph_id(c);
        if let Some(p) = prev {
            w += sf.kern(p, id);
        }
        w += sf.h_advance(id);
        prev = Some(id);
    }
    (w, sf.ascent() - sf.descent())
}

/// A backend that measures text with [`measure`] and, if `raster`, draws it glyph by glyph;
/// everything else goes to `inner` unchanged.
pub(crate) struct Glyphs<B> {
    /// the wrapped backend
    pub inner: B,
    /// draw text as pixels here (bitmaps), or hand it to `inner` (SVG keeps `<text>`)
    pub raster: bool,
}

impl<B: DrawingBackend> DrawingBackend for Glyphs<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }
    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.present()
    }
    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_pixel(point, color)
    }
    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_line(from, to, style)
    }
    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }
    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_path(path, style)
    }
    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_circle(center, radius, style, fill)
    }
    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.fill_polygon(vert, style)
    }
    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.blit_bitmap(pos, size, src)
    }

    fn estimate_text_size<TStyle: BackendTextStyle>(
        &self,
        text: &str,
        style: &TStyle,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        let (w, h) = measure(text, style.size());
        Ok((w.ceil() as u32, h.ceil() as u32))
    }

    fn draw_text<TStyle: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &TStyle,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        if !self.raster {
            return self.inner.draw_text(text, style, pos);
        }
        let color = style.color();
        if color.alpha == 0.0 || text.is_empty() {
            return Ok(());
        }
        let sc = scale(style.size());
        let sf = font().as_scaled(sc);
        let (w, h) = measure(text, style.size());
        // the text box's top left relative to the anchor, before rotation
        let dx = match style.anchor().h_pos {
            HPos::Left => 0.0,
            HPos::Right => -w,
            HPos::Center => -w / 2.0,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0.0,
            VPos::Center => -h / 2.0,
            VPos::Bottom => -h,
        };
        let trans = style.transform();
        let (width, height) = self.get_size();
        let mut caret = 0.0;
        let mut prev = None;
        let mut pixels = Vec::new();
        for c in text.chars() {
            let id = sf.glyph_id(c);
            if let Some(p) = prev {
                caret += sf.kern(p, id);
            }
            prev = Some(id);
            let glyph = id.with_scale_and_position(sc, point(dx + caret, dy + sf.ascent()));
            caret += sf.h_advance(id);
            let Some(outline) = font().outline_glyph(glyph) else {
                continue;
            };
            let b = outline.px_bounds();
            outline.draw(|gx, gy, coverage| {
                if coverage > 0.0 {
                    let x = (b.min.x + gx as f32).floor() as i32;
                    let y = (b.min.y + gy as f32).floor() as i32;
                    pixels.push((x, y, coverage));
                }
            });
        }
        for (x, y, coverage) in pixels {
            let (x, y) = trans.transform(x, y);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if x >= 0 && y >= 0 && x < width as i32 && y < height as i32 {
                let c = BackendColor {
                    alpha: color.alpha * coverage.min(1.0) as f64,
                    rgb: color.rgb,
                };
                self.inner.draw_pixel((x, y), c)?;
            }
        }
        Ok(())
    }
}
