//! Figures as PNG and SVG, drawn with `plotters` and the bundled DejaVu Sans font.
//!
//! Every function takes plain data, checks it (equal lengths, finite values, positive values on a
//! log axis, ordered bands) and writes `STEM.png` (1000 x 600 pixels) and `STEM.svg`, each
//! atomically. The legend sits in its own column right of the plotting area, so it never covers
//! data. Text is rendered with DejaVu Sans embedded in the binary, so figures look the same on a
//! machine without system fonts (SVG text names the `sans-serif` family and is drawn by the
//! viewer).
//!
//! - [`band_plot`]: median lines with translucent quartile bands over time (Figure 3, bottom).
//! - [`scatter_plot`]: point clouds with line overlays, e.g. perception error against distance to
//!   the training data with the Lemma 3.1 bound `R0 + S d` (Figure 3, top).
//! - [`line_plot`]: lines with markers, e.g. an objective against `gamma` from a 1-D search.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::combinators::BindKeyPoints;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::series::LineSeries as PlottersLine;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{register_font, FontStyle};
use serde::{Deserialize, Serialize};

use crate::atomic::{render_atomic, with_suffix, write_atomic};
use crate::text_raster::{faces_available, TextRaster};
use crate::ReportError;

/// Width of every figure in pixels.
pub const WIDTH: u32 = 1000;
/// Height of every figure in pixels.
pub const HEIGHT: u32 = 600;

/// Colour-blind-safe palette (Okabe & Ito, 2008), in the order series receive colours.
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(120, 120, 120), // grey
    RGBColor(240, 228, 66),  // yellow (last: weak on white)
];

/// Colour of reference lines (certified bounds).
const REFERENCE: RGBColor = RGBColor(20, 20, 20);

const FONT: &str = "sans-serif";
const TITLE_SIZE: f64 = 26.0;
const AXIS_DESC_SIZE: f64 = 20.0;
const TICK_SIZE: f64 = 16.0;
const LEGEND_SIZE: f64 = 17.0;

/// Registers the bundled DejaVu Sans faces as the `sans-serif` family (once per process).
pub(crate) fn ensure_fonts() -> Result<(), ReportError> {
    static REGISTERED: OnceLock<Result<(), &'static str>> = OnceLock::new();
    let r = REGISTERED.get_or_init(|| {
        let faces: [(FontStyle, &'static [u8], &'static str); 4] = [
            (FontStyle::Normal, dejavu::sans::regular(), "DejaVu Sans"),
            (FontStyle::Bold, dejavu::sans::bold(), "DejaVu Sans Bold"),
            (
                FontStyle::Oblique,
                dejavu::sans::oblique(),
                "DejaVu Sans Oblique",
            ),
            (
                FontStyle::Italic,
                dejavu::sans::oblique(),
                "DejaVu Sans Oblique",
            ),
        ];
        for (style, bytes, name) in faces {
            register_font(FONT, style, bytes).map_err(|_| name)?;
        }
        Ok(())
    });
    r.map_err(|name| ReportError::Font { name })?;
    if faces_available() {
        Ok(())
    } else {
        Err(ReportError::Font {
            name: "DejaVu Sans",
        })
    }
}

/// Median and quartiles of many runs over a common `x` axis (one band of [`band_plot`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BandSeries {
    /// Legend label, e.g. `"robust L1"`.
    pub label: String,
    /// Abscissae (e.g. time steps).
    pub x: Vec<f64>,
    /// Median at each `x`.
    pub median: Vec<f64>,
    /// Lower edge of the band (e.g. lower quartile) at each `x`.
    pub lower: Vec<f64>,
    /// Upper edge of the band (e.g. upper quartile) at each `x`.
    pub upper: Vec<f64>,
}

impl BandSeries {
    /// Median and lower/upper quartiles across runs: `samples[r][k]` is run `r` at `x[k]`.
    ///
    /// Quantiles interpolate linearly between order statistics: for sorted values
    /// `s_0 <= ... <= s_{n-1}` the `q`-quantile is `s_j + (h - j)(s_{j+1} - s_j)` with
    /// `h = (n - 1) q`, `j = floor(h)` (numpy's default, Hyndman & Fan type 7).
    pub fn from_samples(
        label: impl Into<String>,
        x: Vec<f64>,
        samples: &[Vec<f64>],
    ) -> Result<Self, ReportError> {
        let label = label.into();
        if samples.is_empty() {
            return Err(ReportError::Empty {
                what: format!("samples of series {label:?}"),
                needs: "run",
            });
        }
        let mut median = Vec::with_capacity(x.len());
        let mut lower = Vec::with_capacity(x.len());
        let mut upper = Vec::with_capacity(x.len());
        let mut column = Vec::with_capacity(samples.len());
        for run in samples {
            if run.len() != x.len() {
                return Err(ReportError::LengthMismatch {
                    series: label,
                    field: "samples[r]",
                    reference: "x",
                    expected: x.len(),
                    got: run.len(),
                });
            }
        }
        for k in 0..x.len() {
            column.clear();
            for run in samples {
                let v = run[k];
                if !v.is_finite() {
                    return Err(ReportError::NonFinite {
                        series: label,
                        field: "samples[r]",
                        index: k,
                        value: v,
                    });
                }
                column.push(v);
            }
            column.sort_by(f64::total_cmp);
            lower.push(quantile_sorted(&column, 0.25));
            median.push(quantile_sorted(&column, 0.5));
            upper.push(quantile_sorted(&column, 0.75));
        }
        Ok(Self {
            label,
            x,
            median,
            lower,
            upper,
        })
    }
}

/// Type-7 quantile of a non-empty sorted slice, `q` in `[0, 1]`.
fn quantile_sorted(s: &[f64], q: f64) -> f64 {
    let h = (s.len() - 1) as f64 * q;
    let j = h.floor() as usize;
    if j + 1 >= s.len() {
        return s[s.len() - 1];
    }
    s[j] + (h - j as f64) * (s[j + 1] - s[j])
}

/// A cloud of points (one colour, one legend entry) for [`scatter_plot`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScatterSeries {
    /// Legend label.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates.
    pub y: Vec<f64>,
}

/// How a [`LineSeries`] is stroked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum LineStyle {
    /// A continuous line.
    #[default]
    Solid,
    /// A dashed line (for bounds and other reference curves).
    Dashed,
}

/// A polyline through `(x[i], y[i])` in the given order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LineSeries {
    /// Legend label.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates.
    pub y: Vec<f64>,
    /// Stroke.
    pub style: LineStyle,
    /// Whether to mark every point with a dot.
    pub markers: bool,
}

impl LineSeries {
    /// A solid line without markers.
    pub fn new(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Self {
            label: label.into(),
            x,
            y,
            style: LineStyle::Solid,
            markers: false,
        }
    }

    /// The same line, dashed.
    pub fn dashed(mut self) -> Self {
        self.style = LineStyle::Dashed;
        self
    }

    /// The same line, with a marker at every point.
    pub fn with_markers(mut self) -> Self {
        self.markers = true;
        self
    }
}

/// The two files a plotting function wrote.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlotFiles {
    /// `STEM.png`.
    pub png: PathBuf,
    /// `STEM.svg`.
    pub svg: PathBuf,
}

impl PlotFiles {
    /// Both paths, PNG first (e.g. for the manifest).
    pub fn paths(&self) -> [PathBuf; 2] {
        [self.png.clone(), self.svg.clone()]
    }
}

/// Median lines with translucent quartile bands (Figure 3, bottom).
///
/// Writes `STEM.png` and `STEM.svg`. Each series gets its own colour, a solid median line and a
/// band filled between `lower` and `upper`. `hline = Some((value, label))` adds a dashed
/// horizontal reference line (e.g. a certified bound) with its own legend entry. With `log_y` the
/// y axis is logarithmic and every drawn value must be positive.
pub fn band_plot(
    path_stem: impl AsRef<Path>,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[BandSeries],
    hline: Option<(f64, String)>,
    log_y: bool,
) -> Result<PlotFiles, ReportError> {
    if series.is_empty() {
        return Err(ReportError::Empty {
            what: format!("band plot {title:?}"),
            needs: "series",
        });
    }
    let mut fig = Figure::new(title, x_label, y_label, log_y);
    for (i, s) in series.iter().enumerate() {
        let n = s.x.len();
        check_len(&s.label, "median", s.median.len(), n)?;
        check_len(&s.label, "lower", s.lower.len(), n)?;
        check_len(&s.label, "upper", s.upper.len(), n)?;
        check_values(&s.label, "x", &s.x, false)?;
        check_values(&s.label, "median", &s.median, log_y)?;
        check_values(&s.label, "lower", &s.lower, log_y)?;
        check_values(&s.label, "upper", &s.upper, log_y)?;
        for k in 0..n {
            let (l, m, u) = (s.lower[k], s.median[k], s.upper[k]);
            if !(l <= m && m <= u) {
                return Err(ReportError::BandOrder {
                    series: s.label.clone(),
                    index: k,
                    lower: l,
                    median: m,
                    upper: u,
                });
            }
        }
        let color = PALETTE[i % PALETTE.len()];
        fig.bands.push(Band {
            x: &s.x,
            lower: &s.lower,
            upper: &s.upper,
            color,
        });
        fig.lines.push(Line {
            x: &s.x,
            y: &s.median,
            color,
            dashed: false,
            markers: false,
        });
        fig.legend.push(LegendEntry {
            label: s.label.clone(),
            color,
            glyph: Glyph::Band,
        });
    }
    if let Some((v, label)) = &hline {
        check_values(label, "hline", std::slice::from_ref(v), log_y)?;
        fig.hline = Some(*v);
        fig.legend.push(LegendEntry {
            label: label.clone(),
            color: REFERENCE,
            glyph: Glyph::Line { dashed: true },
        });
    }
    fig.legend_note = Some("lines: median\nbands: quartiles".into());
    fig.write(path_stem.as_ref())
}

/// Point clouds with line overlays (Figure 3, top).
///
/// Writes `STEM.png` and `STEM.svg`. Points are drawn small and translucent so that dense regions
/// read darker; `lines` (e.g. the Lemma 3.1 bound `R0 + S d`, dashed, and binned maxima with
/// markers) are drawn on top. Both axes are linear.
pub fn scatter_plot(
    path_stem: impl AsRef<Path>,
    title: &str,
    x_label: &str,
    y_label: &str,
    scatter: &[ScatterSeries],
    lines: &[LineSeries],
) -> Result<PlotFiles, ReportError> {
    if scatter.is_empty() && lines.is_empty() {
        return Err(ReportError::Empty {
            what: format!("scatter plot {title:?}"),
            needs: "series",
        });
    }
    let mut fig = Figure::new(title, x_label, y_label, false);
    for (i, s) in scatter.iter().enumerate() {
        check_len(&s.label, "y", s.y.len(), s.x.len())?;
        check_values(&s.label, "x", &s.x, false)?;
        check_values(&s.label, "y", &s.y, false)?;
        let color = PALETTE[i % PALETTE.len()];
        fig.points.push(Points {
            x: &s.x,
            y: &s.y,
            color,
        });
        fig.legend.push(LegendEntry {
            label: s.label.clone(),
            color,
            glyph: Glyph::Point,
        });
    }
    fig.add_lines(lines, scatter.len())?;
    fig.write(path_stem.as_ref())
}

/// Lines, optionally with markers (e.g. objective against `gamma` from a 1-D search).
///
/// Writes `STEM.png` and `STEM.svg`; with `log_y` the y axis is logarithmic.
pub fn line_plot(
    path_stem: impl AsRef<Path>,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[LineSeries],
    log_y: bool,
) -> Result<PlotFiles, ReportError> {
    if series.is_empty() {
        return Err(ReportError::Empty {
            what: format!("line plot {title:?}"),
            needs: "series",
        });
    }
    let mut fig = Figure::new(title, x_label, y_label, log_y);
    fig.add_lines(series, 0)?;
    fig.write(path_stem.as_ref())
}

fn check_len(
    series: &str,
    field: &'static str,
    got: usize,
    expected: usize,
) -> Result<(), ReportError> {
    if got != expected {
        return Err(ReportError::LengthMismatch {
            series: series.to_string(),
            field,
            reference: "x",
            expected,
            got,
        });
    }
    Ok(())
}

fn check_values(
    series: &str,
    field: &'static str,
    v: &[f64],
    positive: bool,
) -> Result<(), ReportError> {
    if v.is_empty() {
        return Err(ReportError::Empty {
            what: format!("{field} of series {series:?}"),
            needs: "value",
        });
    }
    for (index, &value) in v.iter().enumerate() {
        if !value.is_finite() {
            return Err(ReportError::NonFinite {
                series: series.to_string(),
                field,
                index,
                value,
            });
        }
        if positive && value <= 0.0 {
            return Err(ReportError::NonPositiveOnLogAxis {
                series: series.to_string(),
                field,
                index,
                value,
            });
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Internal figure description, drawn identically on both backends.

struct Band<'a> {
    x: &'a [f64],
    lower: &'a [f64],
    upper: &'a [f64],
    color: RGBColor,
}

struct Line<'a> {
    x: &'a [f64],
    y: &'a [f64],
    color: RGBColor,
    dashed: bool,
    markers: bool,
}

struct Points<'a> {
    x: &'a [f64],
    y: &'a [f64],
    color: RGBColor,
}

#[derive(Clone, Copy)]
enum Glyph {
    Band,
    Line { dashed: bool },
    LineMarkers { dashed: bool },
    Point,
}

struct LegendEntry {
    label: String,
    color: RGBColor,
    glyph: Glyph,
}

struct Figure<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    log_y: bool,
    bands: Vec<Band<'a>>,
    points: Vec<Points<'a>>,
    lines: Vec<Line<'a>>,
    hline: Option<f64>,
    legend: Vec<LegendEntry>,
    legend_note: Option<String>,
}

type DrawResult = Result<(), String>;

pub(crate) fn backend_err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

impl<'a> Figure<'a> {
    fn new(title: &'a str, x_label: &'a str, y_label: &'a str, log_y: bool) -> Self {
        Self {
            title,
            x_label,
            y_label,
            log_y,
            bands: Vec::new(),
            points: Vec::new(),
            lines: Vec::new(),
            hline: None,
            legend: Vec::new(),
            legend_note: None,
        }
    }

    /// Validates and adds line series, colouring them from palette slot `first_color` on.
    fn add_lines(
        &mut self,
        lines: &'a [LineSeries],
        first_color: usize,
    ) -> Result<(), ReportError> {
        for (i, s) in lines.iter().enumerate() {
            check_len(&s.label, "y", s.y.len(), s.x.len())?;
            check_values(&s.label, "x", &s.x, false)?;
            check_values(&s.label, "y", &s.y, self.log_y)?;
            let color = PALETTE[(first_color + i) % PALETTE.len()];
            let dashed = s.style == LineStyle::Dashed;
            self.lines.push(Line {
                x: &s.x,
                y: &s.y,
                color,
                dashed,
                markers: s.markers,
            });
            self.legend.push(LegendEntry {
                label: s.label.clone(),
                color,
                glyph: if s.markers {
                    Glyph::LineMarkers { dashed }
                } else {
                    Glyph::Line { dashed }
                },
            });
        }
        Ok(())
    }

    /// Writes `STEM.png` and `STEM.svg`, each through a temporary file.
    fn write(&self, stem: &Path) -> Result<PlotFiles, ReportError> {
        ensure_fonts()?;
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

    /// Data ranges `(x, y)` over everything drawn, padded by 4% (in log space for a log axis).
    fn ranges(&self) -> (Range<f64>, Range<f64>) {
        let mut xs: Vec<f64> = Vec::new();
        let mut ys: Vec<f64> = Vec::new();
        for b in &self.bands {
            xs.extend_from_slice(b.x);
            ys.extend_from_slice(b.lower);
            ys.extend_from_slice(b.upper);
        }
        for p in &self.points {
            xs.extend_from_slice(p.x);
            ys.extend_from_slice(p.y);
        }
        for l in &self.lines {
            xs.extend_from_slice(l.x);
            ys.extend_from_slice(l.y);
        }
        ys.extend(self.hline);
        let (x0, x1) = min_max(&xs);
        let (y0, y1) = min_max(&ys);
        let x = pad_linear(x0, x1, 0.02, false);
        let y = if self.log_y {
            let (l0, l1) = (y0.log10(), y1.log10());
            let r = pad_linear(l0, l1, 0.04, false);
            10f64.powf(r.start)..10f64.powf(r.end)
        } else {
            pad_linear(y0, y1, 0.04, true)
        };
        (x, y)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        root.fill(&WHITE).map_err(backend_err)?;
        let area = root
            .titled(self.title, (FONT, TITLE_SIZE).into_font().color(&BLACK))
            .map_err(backend_err)?;
        let legend_w = self.legend_width(root)?;
        let (plot_area, legend_area) = area.split_horizontally(WIDTH - legend_w);
        let (x, y) = self.ranges();
        if self.log_y {
            let ticks = log_ticks(y.start, y.end);
            self.draw_chart(&plot_area, x.clone(), y.log_scale().with_key_points(ticks))?;
        } else {
            self.draw_chart(&plot_area, x.clone(), y)?;
        }
        self.draw_legend(&legend_area)
    }

    /// Width of the legend column: the longest label plus the glyph, within [150, 400] pixels.
    fn legend_width<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<u32, String> {
        let font = TextStyle::from((FONT, LEGEND_SIZE).into_font());
        let mut w = 0u32;
        let note_lines = self.legend_note.iter().flat_map(|n| n.lines());
        for text in self
            .legend
            .iter()
            .map(|e| e.label.as_str())
            .chain(note_lines)
        {
            let (tw, _) = root.estimate_text_size(text, &font).map_err(backend_err)?;
            w = w.max(tw);
        }
        Ok((w + LEGEND_GLYPH_W + 40).clamp(150, 400))
    }

    fn draw_chart<DB, Y>(&self, area: &DrawingArea<DB, Shift>, x: Range<f64>, y: Y) -> DrawResult
    where
        DB: DrawingBackend,
        Y: AsRangedCoord<Value = f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let mut chart = ChartBuilder::on(area)
            .margin_top(10)
            .margin_left(10)
            .margin_bottom(10)
            .margin_right(15)
            .x_label_area_size(60)
            .y_label_area_size(85)
            .build_cartesian_2d(x.clone(), y)
            .map_err(backend_err)?;
        let grid = RGBColor(225, 225, 225);
        chart
            .configure_mesh()
            .x_desc(self.x_label)
            .y_desc(self.y_label)
            .x_labels(8)
            .y_labels(7)
            .x_label_formatter(&|v| tick_label(*v))
            .y_label_formatter(&|v| tick_label(*v))
            .label_style((FONT, TICK_SIZE).into_font())
            .axis_desc_style((FONT, AXIS_DESC_SIZE).into_font())
            .bold_line_style(grid)
            .light_line_style(TRANSPARENT)
            .axis_style(BLACK)
            .draw()
            .map_err(backend_err)?;

        for b in &self.bands {
            let outline: Vec<(f64, f64)> =
                b.x.iter()
                    .zip(b.upper)
                    .map(|(&x, &u)| (x, u))
                    .chain(b.x.iter().zip(b.lower).rev().map(|(&x, &l)| (x, l)))
                    .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    outline,
                    b.color.mix(0.18).filled(),
                )))
                .map_err(backend_err)?;
        }
        for p in &self.points {
            let style = p.color.mix(0.45).filled();
            chart
                .draw_series(
                    p.x.iter()
                        .zip(p.y)
                        .map(|(&x, &y)| Circle::new((x, y), 2, style)),
                )
                .map_err(backend_err)?;
        }
        if let Some(v) = self.hline {
            let style = REFERENCE.stroke_width(2);
            chart
                .draw_series(DashedLineSeries::new(
                    [(x.start, v), (x.end, v)],
                    10,
                    6,
                    style,
                ))
                .map_err(backend_err)?;
        }
        for l in &self.lines {
            let pts: Vec<(f64, f64)> = l.x.iter().copied().zip(l.y.iter().copied()).collect();
            let style = l.color.stroke_width(if l.dashed { 2 } else { 3 });
            if l.dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts.clone(), 10, 6, style))
                    .map_err(backend_err)?;
            } else {
                chart
                    .draw_series(PlottersLine::new(pts.clone(), style))
                    .map_err(backend_err)?;
            }
            if l.markers {
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 4, l.color.filled())))
                    .map_err(backend_err)?;
            }
        }
        Ok(())
    }

    fn draw_legend<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult {
        let font = (FONT, LEGEND_SIZE).into_font().color(&BLACK);
        let note_font = (FONT, LEGEND_SIZE - 2.0)
            .into_font()
            .color(&RGBColor(80, 80, 80));
        let x0 = 8;
        let row_h = 30;
        let mut y = 22;
        for e in &self.legend {
            let cy = y + row_h / 2;
            draw_glyph(area, e, x0, cy)?;
            area.draw(&Text::new(
                e.label.clone(),
                (x0 + LEGEND_GLYPH_W as i32 + 10, cy),
                font.clone().pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(backend_err)?;
            y += row_h;
        }
        if let Some(note) = &self.legend_note {
            y += 12;
            for line in note.lines() {
                area.draw(&Text::new(
                    line.to_string(),
                    (x0, y + row_h / 2),
                    note_font.clone().pos(Pos::new(HPos::Left, VPos::Center)),
                ))
                .map_err(backend_err)?;
                y += row_h - 6;
            }
        }
        Ok(())
    }
}

const LEGEND_GLYPH_W: u32 = 34;

fn draw_glyph<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    e: &LegendEntry,
    x0: i32,
    cy: i32,
) -> DrawResult {
    let w = LEGEND_GLYPH_W as i32;
    let line = |dashed: bool| -> DrawResult {
        let style = e.color.stroke_width(if dashed { 2 } else { 3 });
        if dashed {
            // Two dashes and a gap, matching the 10/6 pattern of the plot.
            for (a, b) in [(0, 10), (16, w.min(26)), (w.min(32), w)] {
                if a < b {
                    area.draw(&PathElement::new([(x0 + a, cy), (x0 + b, cy)], style))
                        .map_err(backend_err)?;
                }
            }
        } else {
            area.draw(&PathElement::new([(x0, cy), (x0 + w, cy)], style))
                .map_err(backend_err)?;
        }
        Ok(())
    };
    match e.glyph {
        Glyph::Band => {
            area.draw(&Rectangle::new(
                [(x0, cy - 9), (x0 + w, cy + 9)],
                e.color.mix(0.18).filled(),
            ))
            .map_err(backend_err)?;
            line(false)?;
        }
        Glyph::Line { dashed } => line(dashed)?,
        Glyph::LineMarkers { dashed } => {
            line(dashed)?;
            area.draw(&Circle::new((x0 + w / 2, cy), 4, e.color.filled()))
                .map_err(backend_err)?;
        }
        Glyph::Point => {
            for dx in [6, 17, 28] {
                area.draw(&Circle::new((x0 + dx, cy), 3, e.color.mix(0.7).filled()))
                    .map_err(backend_err)?;
            }
        }
    }
    Ok(())
}

/// Tick positions for a log axis over `[lo, hi]` (`0 < lo < hi`).
///
/// Candidates, densest first, are mantissa sets `{1..9}`, `{1, 2, 3, 5}`, `{1, 2, 5}`, `{1}` times
/// powers of ten; the first with at most 10 ticks, at least 2, and no two ticks closer than
/// about 30 pixels on the ~460-pixel-high plotting area wins. Very wide ranges get every k-th
/// power of ten; ranges too narrow for any set get evenly spaced "nice" values.
pub(crate) fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    const MAX_TICKS: usize = 10;
    const PLOT_HEIGHT_PX: f64 = 460.0;
    const MIN_GAP_PX: f64 = 30.0;
    let d0 = lo.log10().floor() as i32;
    let d1 = hi.log10().ceil() as i32;
    let px_per_decade = PLOT_HEIGHT_PX / (hi / lo).log10().max(1e-12);
    let in_range = |m: &[f64], decade_step: i32| -> Vec<f64> {
        let mut out = Vec::new();
        let mut d = d0;
        while d <= d1 {
            for &mi in m {
                let v = mi * 10f64.powi(d);
                if v >= lo && v <= hi {
                    out.push(v);
                }
            }
            d += decade_step;
        }
        out
    };
    let sets: [&[f64]; 4] = [
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
        &[1.0, 2.0, 3.0, 5.0],
        &[1.0, 2.0, 5.0],
        &[1.0],
    ];
    for m in sets {
        let t = in_range(m, 1);
        let min_gap = t
            .windows(2)
            .map(|w| (w[1] / w[0]).log10() * px_per_decade)
            .fold(f64::INFINITY, f64::min);
        if t.len() >= 2 && t.len() <= MAX_TICKS && min_gap >= MIN_GAP_PX {
            return t;
        }
    }
    let powers = in_range(&[1.0], 1);
    if powers.len() > MAX_TICKS {
        let decades = (d1 - d0).max(1) as usize;
        let step = decades.div_ceil(MAX_TICKS - 1).max(1) as i32;
        return in_range(&[1.0], step);
    }
    linear_ticks(lo, hi, 5)
}

/// About `n` evenly spaced ticks at multiples of 1, 2 or 5 times a power of ten within `[lo, hi]`.
fn linear_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let raw = (hi - lo) / n.max(1) as f64;
    if raw <= 0.0 || !raw.is_finite() {
        return vec![lo];
    }
    let p = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

fn min_max(v: &[f64]) -> (f64, f64) {
    v.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        })
}

/// `[lo, hi]` widened by `frac` of its span on each side; a zero span becomes `v -/+ max(|v|, 1)/10`.
/// With `snap_zero`, a non-negative range whose low end is within 10% of its span of zero starts
/// at zero (errors and norms read best from a zero baseline).
fn pad_linear(lo: f64, hi: f64, frac: f64, snap_zero: bool) -> Range<f64> {
    if hi <= lo {
        let d = lo.abs().max(1.0) / 10.0;
        return lo - d..hi + d;
    }
    let span = hi - lo;
    let start = if snap_zero && lo >= 0.0 && lo <= 0.1 * span {
        0.0
    } else {
        lo - frac * span
    };
    start..hi + frac * span
}

/// Tick label: `0`, up to 6 decimals with trailing zeros trimmed in `[1e-3, 1e5)`, else `2.5e-4`.
fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a < 1e-12 {
        return "0".into();
    }
    if (1e-3..1e5).contains(&a) {
        let s = format!("{v:.6}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.into()
        }
    } else {
        let s = format!("{v:.3e}");
        match s.split_once('e') {
            Some((m, e)) => {
                let m = if m.contains('.') {
                    m.trim_end_matches('0').trim_end_matches('.')
                } else {
                    m
                };
                format!("{m}e{e}")
            }
            None => s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(0.30000000000000004), "0.3");
        assert_eq!(tick_label(0.0), "0");
        assert_eq!(tick_label(-1e-17), "0");
        assert_eq!(tick_label(25.0), "25");
        assert_eq!(tick_label(0.00025), "2.5e-4");
        assert_eq!(tick_label(1e6), "1e6");
        assert_eq!(tick_label(-0.5), "-0.5");
    }

    #[test]
    fn padding_snaps_to_zero_and_handles_flat_data() {
        let r = pad_linear(0.05, 1.0, 0.04, true);
        assert_eq!(r.start, 0.0);
        let r = pad_linear(2.0, 2.0, 0.04, true);
        assert!(r.start < 2.0 && r.end > 2.0);
    }

    #[test]
    fn log_ticks_are_readable() {
        // 0.05 .. 0.6: mantissas 1..9 give 11 ticks (> 10), so {1, 2, 3, 5}: 0.05 0.1 0.2 0.3 0.5
        // (closest pair 0.2, 0.3: 0.176 decades = 75 px at 427 px per decade).
        let t = log_ticks(0.05, 0.6);
        let want = [0.05, 0.1, 0.2, 0.3, 0.5];
        assert_eq!(t.len(), want.len(), "{t:?}");
        // Products of a mantissa and a power of ten: relative error of a few ulps.
        assert!(t.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-14 * b));
        // 0.2 .. 0.8 spans 0.6 decades (767 px per decade): mantissas 1..9 are 7 ticks whose
        // closest pair (0.7, 0.8) is 0.058 decades = 44 px apart, so all are kept.
        assert_eq!(log_ticks(0.2, 0.8).len(), 7);
        // Two decades (230 px each): {1, 2, 3, 5} has its closest pair (2, 3) at 40 px, giving
        // 0.1 0.2 0.3 0.5 1 2 3 5 10 (9 ticks).
        assert_eq!(log_ticks(0.1, 10.0).len(), 9);
        // Twenty decades: thinned powers of ten, at most 8.
        let t = log_ticks(1e-10, 1e10);
        assert!(t.len() >= 2 && t.len() <= 8, "{t:?}");
        // Too narrow for any mantissa set: linear nice ticks.
        let t = log_ticks(0.11, 0.19);
        assert!(t.len() >= 2, "{t:?}");
        assert!(t.iter().all(|&v| (0.11..=0.19).contains(&v)));
    }

    #[test]
    fn quantiles_match_hand_values() {
        // For 1..=5 sorted: h = 4q, so q = 0.25 -> s_1 = 2, 0.5 -> 3, 0.75 -> 4 (exact).
        let s = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile_sorted(&s, 0.25), 2.0);
        assert_eq!(quantile_sorted(&s, 0.5), 3.0);
        // For 1..=4: h = 3 * 0.25 = 0.75 -> 1 + 0.75 = 1.75 (numpy.percentile([1,2,3,4], 25)).
        let s = [1.0, 2.0, 3.0, 4.0];
        assert!((quantile_sorted(&s, 0.25) - 1.75).abs() < 1e-15);
        assert!((quantile_sorted(&s, 0.5) - 2.5).abs() < 1e-15);
        assert!((quantile_sorted(&s, 0.75) - 3.25).abs() < 1e-15);
        assert_eq!(quantile_sorted(&[7.0], 0.75), 7.0);
    }
}
