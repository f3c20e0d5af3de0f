//! Correct glyph placement for the bitmap backend.
//!
//! plotters 0.3.7's `ab_glyph` text path drops each glyph's left side bearing and rounds its
//! vertical offset per glyph, so bitmap text shows uneven letter spacing and letters a pixel too
//! high. [`TextRaster`] wraps a backend and rasterises text itself with `ab_glyph`: pen advance
//! plus kerning, every outline placed at its own pixel bounds on a common baseline, coverage
//! blended into the image. All other drawing goes to the wrapped backend unchanged.
//!
//! Sizes follow plotters' convention (the SVG backend writes `font-size = size / 1.24`): a style
//! of size `s` has an em of `s / 1.24` pixels, so PNG and SVG text have the same size.

use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind,
    FontStyle,
};

/// The bundled faces: regular, bold, oblique.
struct Faces {
    regular: FontRef<'static>,
    bold: FontRef<'static>,
    oblique: FontRef<'static>,
}

fn faces() -> Option<&'static Faces> {
    static FACES: OnceLock<Option<Faces>> = OnceLock::new();
    FACES
        .get_or_init(|| {
            Some(Faces {
                regular: FontRef::try_from_slice(dejavu::sans::regular()).ok()?,
                bold: FontRef::try_from_slice(dejavu::sans::bold()).ok()?,
                oblique: FontRef::try_from_slice(dejavu::sans::oblique()).ok()?,
            })
        })
        .as_ref()
}

/// Checks that the bundled faces parse (called before drawing).
pub(crate) fn faces_available() -> bool {
    faces().is_some()
}

fn face(style: FontStyle) -> Option<&'static FontRef<'static>> {
    let f = faces()?;
    Some(match style {
        FontStyle::Bold => &f.bold,
        FontStyle::Oblique | FontStyle::Italic => &f.oblique,
        FontStyle::Normal => &f.regular,
    })
}

/// `ab_glyph` scale for a plotters size `s` (em = `s / 1.24` pixels).
fn px_scale(font: &FontRef<'static>, size: f64) -> PxScale {
    let em = (size / 1.24) as f32;
    let upem = font.units_per_em().unwrap_or(2048.0);
    PxScale::from(em * font.height_unscaled() / upem)
}

/// Layout of one line of text: glyphs at pen positions on baseline `y = 0`, its advance width,
/// ascent (above the baseline, positive) and descent (below, negative).
struct Layout {
    glyphs: Vec<ab_glyph::Glyph>,
    width: f32,
    ascent: f32,
    descent: f32,
}

fn layout(font: &'static FontRef<'static>, size: f64, text: &str) -> Layout {
    let scale = px_scale(font, size);
    let sf = font.as_scaled(scale);
    let mut pen = 0.0f32;
    let mut prev = None;
    let mut glyphs = Vec::with_capacity(text.len());
    for c in text.chars() {
        let id = sf.glyph_id(c);
        if let Some(p) = prev {
            pen += sf.kern(p, id);
        }
        glyphs.push(id.with_scale_and_position(scale, ab_glyph::point(pen, 0.0)));
        pen += sf.h_advance(id);
        prev = Some(id);
    }
    Layout {
        glyphs,
        width: pen,
        ascent: sf.ascent(),
        descent: sf.descent(),
    }
}

/// A backend whose text is rasterised by [`TextRaster::draw_text`]; everything else is delegated.
pub(crate) struct TextRaster<B: DrawingBackend> {
    inner: B,
}

impl<B: DrawingBackend> TextRaster<B> {
    pub(crate) fn new(inner: B) -> Self {
        Self { inner }
    }
}

impl<B: DrawingBackend> DrawingBackend for TextRaster<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }
    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.inner.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.inner.present()
    }
    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.inner.draw_pixel(point, color)
    }
    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.inner.draw_line(from, to, style)
    }
    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }
    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.inner.draw_path(path, style)
    }
    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.inner.draw_circle(center, radius, style, fill)
    }
    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.inner.fill_polygon(vert, style)
    }
    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.inner.blit_bitmap(pos, size, src)
    }

    fn estimate_text_size<S: BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
    ) -> Result<(u32, u32), DrawingErrorKind<B::ErrorType>> {
        match face(style.style()) {
            Some(font) => {
                let l = layout(font, style.size(), text);
                Ok((l.width.ceil() as u32, (l.ascent - l.descent).ceil() as u32))
            }
            None => self.inner.estimate_text_size(text, style),
        }
    }

    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let Some(font) = face(style.style()) else {
            return self.inner.draw_text(text, style, pos);
        };
        let l = layout(font, style.size(), text);
        let sf = font.as_scaled(px_scale(font, style.size()));
        // Offsets of the baseline origin from the anchor, in the text's own frame (y down).
        let dx = match style.anchor().h_pos {
            HPos::Left => 0.0,
            HPos::Center => -l.width / 2.0,
            HPos::Right => -l.width,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => l.ascent,
            VPos::Center => (l.ascent + l.descent) / 2.0,
            VPos::Bottom => l.descent,
        };
        let trans = style.transform();
        let (w, h) = self.inner.get_size();
        let mut result = Ok(());
        for g in l.glyphs {
            let mut g = g;
            g.position = ab_glyph::point(g.position.x + dx, g.position.y + dy);
            let Some(outline) = sf.outline_glyph(g) else {
                continue; // blank glyphs (spaces) have no outline
            };
            let b = outline.px_bounds();
            let (bx, by) = (b.min.x as i32, b.min.y as i32);
            outline.draw(|gx, gy, coverage| {
                if result.is_err() || coverage <= 0.0 {
                    return;
                }
                let (x, y) = trans.transform(bx + gx as i32, by + gy as i32);
                let (x, y) = (pos.0 + x, pos.1 + y);
                if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
                    let c = BackendColor {
                        alpha: color.alpha * f64::from(coverage.min(1.0)),
                        rgb: color.rgb,
                    };
                    result = self.inner.draw_pixel((x, y), c);
                }
            });
            if result.is_err() {
                break;
            }
        }
        result
    }
}
