//! Categorical heat maps over a two-axis grid (PNG + SVG), e.g. a map of regimes of a sweep.
//!
//! Cell `(i, j)` (row `i` of the y axis, column `j` of the x axis) is filled with the colour of
//! its category and may carry a short text; a cell without a category (not computed, e.g. in a
//! shard of a sweep) is drawn hatched grey. Axis ticks are the given labels, one per row and
//! column (the axes are categorical: values need not be evenly spaced). The legend lists the
//! categories in their own column right of the grid.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::atomic::{render_atomic, with_suffix, write_atomic};
use crate::plot::{backend_err, ensure_fonts, PlotFiles, HEIGHT, WIDTH};
use crate::text_raster::TextRaster;
use crate::ReportError;

const FONT: &str = "sans-serif";

/// One category of a heat map: its legend label and fill colour (RGB).
#[derive(Debug, Clone, PartialEq)]
pub struct HeatCategory {
    /// Legend label.
    pub label: String,
    /// Fill colour.
    pub rgb: [u8; 3],
}

/// One cell: category index into the categories (`None`: not computed) and a text drawn in it.
#[derive(Debug, Clone, PartialEq)]
pub struct HeatCell {
    /// Index into the categories.
    pub category: Option<usize>,
    /// Text drawn in the cell (may be empty).
    pub text: String,
}

/// Everything a heat map shows.
#[derive(Debug, Clone, PartialEq)]
pub struct HeatMap {
    /// Title.
    pub title: String,
    /// X-axis description.
    pub x_label: String,
    /// Y-axis description.
    pub y_label: String,
    /// Column labels (x axis, left to right).
    pub x_ticks: Vec<String>,
    /// Row labels (y axis, bottom to top).
    pub y_ticks: Vec<String>,
    /// `y_ticks.len() * x_ticks.len()` cells, row-major: cell `(i, j)` at `i * nx + j`.
    pub cells: Vec<HeatCell>,
    /// The categories.
    pub categories: Vec<HeatCategory>,
}

impl HeatMap {
    fn validate(&self) -> Result<(), ReportError> {
        let (nx, ny) = (self.x_ticks.len(), self.y_ticks.len());
        if nx == 0 || ny == 0 {
            return Err(ReportError::Empty {
                what: format!("heat map {:?}", self.title),
                needs: "at least one row and one column",
            });
        }
        if self.cells.len() != nx * ny {
            return Err(ReportError::LengthMismatch {
                series: self.title.clone(),
                field: "cells",
                reference: "rows x columns",
                expected: nx * ny,
                got: self.cells.len(),
            });
        }
        if let Some(c) = self
            .cells
            .iter()
            .find(|c| c.category.is_some_and(|k| k >= self.categories.len()))
        {
            return Err(ReportError::LengthMismatch {
                series: self.title.clone(),
                field: "a cell's category index",
                reference: "categories (the index must be smaller)",
                expected: self.categories.len(),
                got: c.category.unwrap_or(0),
            });
        }
        Ok(())
    }

    /// Writes `STEM.png` and `STEM.svg`, each atomically.
    pub fn write(&self, stem: impl AsRef<Path>) -> Result<PlotFiles, ReportError> {
        self.validate()?;
        ensure_fonts()?;
        let stem = stem.as_ref();
        let png = with_suffix(stem, "png")?;
        let svg = with_suffix(stem, "svg")?;
        render_atomic(&png, |tmp| {
            let root =
                TextRaster::new(BitMapBackend::new(tmp, (WIDTH, HEIGHT))).into_drawing_area();
            self.draw(&root)
                .and_then(|()| root.present().map_err(backend_err))
                .map_err(|message| ReportError::Plot {
                    path: png.clone(),
                    message,
                })
        })?;
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, (WIDTH, HEIGHT)).into_drawing_area();
            self.draw(&root)
                .and_then(|()| root.present().map_err(backend_err))
                .map_err(|message| ReportError::Plot {
                    path: svg.clone(),
                    message,
                })?;
        }
        write_atomic(&svg, text.as_bytes())?;
        Ok(PlotFiles { png, svg })
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(backend_err)?;
        let area = root
            .titled(&self.title, (FONT, 24.0).into_font().color(&BLACK))
            .map_err(backend_err)?;
        let (grid_area, legend_area) = area.split_horizontally(WIDTH - 260);
        let (nx, ny) = (self.x_ticks.len(), self.y_ticks.len());
        let xt = self.x_ticks.clone();
        let yt = self.y_ticks.clone();
        let mut chart = ChartBuilder::on(&grid_area)
            .margin(10)
            .x_label_area_size(60)
            .y_label_area_size(90)
            // A segmented `a..b` has the `b - a + 1` segments `a..=b`.
            .build_cartesian_2d(
                (0..nx as i32 - 1).into_segmented(),
                (0..ny as i32 - 1).into_segmented(),
            )
            .map_err(backend_err)?;
        // Segment centres carry the labels (the axes are categorical).
        let label = |ticks: &[String], v: &SegmentValue<i32>| -> String {
            match v {
                SegmentValue::CenterOf(k) if *k >= 0 => {
                    ticks.get(*k as usize).cloned().unwrap_or_default()
                }
                _ => String::new(),
            }
        };
        let xfmt = |v: &SegmentValue<i32>| label(&xt, v);
        let yfmt = |v: &SegmentValue<i32>| label(&yt, v);
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .x_labels(nx)
            .y_labels(ny)
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .label_style((FONT, 14.0).into_font())
            .axis_desc_style((FONT, 18.0).into_font())
            .axis_style(BLACK)
            .draw()
            .map_err(backend_err)?;
        let grey = RGBColor(200, 200, 200);
        for i in 0..ny {
            for j in 0..nx {
                let c = &self.cells[i * nx + j];
                let (x0, y0) = (SegmentValue::Exact(j as i32), SegmentValue::Exact(i as i32));
                let (x1, y1) = (
                    SegmentValue::Exact(j as i32 + 1),
                    SegmentValue::Exact(i as i32 + 1),
                );
                let fill = match c.category {
                    Some(k) => {
                        let [r, g, b] = self.categories[k].rgb;
                        RGBColor(r, g, b)
                    }
                    None => grey,
                };
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0.clone(), y0.clone()), (x1.clone(), y1.clone())],
                        fill.filled(),
                    )))
                    .map_err(backend_err)?;
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0.clone(), y0.clone()), (x1.clone(), y1.clone())],
                        WHITE.stroke_width(1),
                    )))
                    .map_err(backend_err)?;
                if c.category.is_none() {
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![(x0.clone(), y0.clone()), (x1.clone(), y1.clone())],
                            WHITE.stroke_width(1),
                        )))
                        .map_err(backend_err)?;
                }
                if !c.text.is_empty() {
                    let style = (FONT, 13.0)
                        .into_font()
                        .color(&BLACK)
                        .pos(Pos::new(HPos::Center, VPos::Center));
                    chart
                        .draw_series(std::iter::once(Text::new(
                            c.text.clone(),
                            (
                                SegmentValue::CenterOf(j as i32),
                                SegmentValue::CenterOf(i as i32),
                            ),
                            style,
                        )))
                        .map_err(backend_err)?;
                }
            }
        }
        let font = (FONT, 16.0).into_font().color(&BLACK);
        let mut y = 40i32;
        let entries = self
            .categories
            .iter()
            .map(|c| (c.label.clone(), RGBColor(c.rgb[0], c.rgb[1], c.rgb[2])))
            .chain(
                self.cells
                    .iter()
                    .any(|c| c.category.is_none())
                    .then(|| ("not computed".to_string(), grey)),
            );
        for (text, color) in entries {
            legend_area
                .draw(&Rectangle::new([(10, y - 9), (32, y + 9)], color.filled()))
                .map_err(backend_err)?;
            legend_area
                .draw(&Text::new(
                    text,
                    (40, y),
                    font.clone().pos(Pos::new(HPos::Left, VPos::Center)),
                ))
                .map_err(backend_err)?;
            y += 30;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_png_and_svg_and_rejects_bad_shapes() {
        let dir = tempfile::tempdir().unwrap();
        let cats = vec![
            HeatCategory {
                label: "yes".into(),
                rgb: [0, 158, 115],
            },
            HeatCategory {
                label: "no".into(),
                rgb: [213, 94, 0],
            },
        ];
        let mut map = HeatMap {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            x_ticks: vec!["0.1".into(), "0.2".into(), "0.4".into()],
            y_ticks: vec!["a".into(), "b".into()],
            cells: (0..6)
                .map(|k| HeatCell {
                    category: (k != 4).then_some(k % 2),
                    text: format!("{k}"),
                })
                .collect(),
            categories: cats,
        };
        let files = map.write(dir.path().join("m")).unwrap();
        let img = image::open(&files.png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (WIDTH, HEIGHT));
        // Both category colours appear in the PNG.
        let has = |c: [u8; 3]| img.pixels().any(|p| p.0 == c);
        assert!(has([0, 158, 115]) && has([213, 94, 0]));
        let svg = std::fs::read_to_string(&files.svg).unwrap();
        assert!(svg.contains("<svg") && svg.contains("not computed"));
        map.cells.pop();
        assert!(map.write(dir.path().join("bad")).is_err());
        assert!(!dir.path().join("bad.png").exists());
    }
}
