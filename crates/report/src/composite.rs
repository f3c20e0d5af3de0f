//! The paper's Figure 3 as one composite figure: one column per panel, the error profile on top
//! (perception error against distance to the nearest training point, with the binned maximum
//! and the Lemma 3.1 bound `R0 + S d` on `[0, r]`), the tracking error below (median over
//! rollouts against time, with quartile error bars at evenly spaced times), four controllers per
//! panel told apart by colour *and* line style, one shared legend under the panels.
//!
//! Plain data in ([`ProfilePanel`], [`TrackingPanel`]), `STEM.png` and `STEM.svg` out, each
//! written atomically; text in the bundled DejaVu Sans (see [`crate::plot`]).

use std::ops::Range;
use std::path::Path;

use plotters::coord::combinators::BindKeyPoints;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde::{Deserialize, Serialize};

use crate::atomic::{render_atomic, with_suffix, write_atomic};
use crate::plot::{backend_err, ensure_fonts, log_ticks, PlotFiles};
use crate::text_raster::TextRaster;
use crate::ReportError;

/// Width of the composite per panel column (pixels).
pub const COLUMN_WIDTH: u32 = 620;
/// Height of the composite (pixels).
pub const COMPOSITE_HEIGHT: u32 = 1000;

const FONT: &str = "sans-serif";

/// Colours of the four controllers (Okabe & Ito): blue, vermillion, bluish green, reddish purple.
const SERIES_COLORS: [RGBColor; 4] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
];
/// Dash patterns `(dash, gap)` of the four controllers (`None`: solid).
const SERIES_DASHES: [Option<(u32, u32)>; 4] = [None, Some((14, 6)), Some((4, 5)), Some((22, 5))];

/// The top plot of one panel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProfilePanel {
    /// Panel title, e.g. `"(a) linear map, synthetic images"`.
    pub title: String,
    /// x-axis description.
    pub x_label: String,
    /// y-axis description.
    pub y_label: String,
    /// Test points: distance to the nearest training point.
    pub distance: Vec<f64>,
    /// Test points: perception error.
    pub error: Vec<f64>,
    /// Binned maximum: bin centres.
    pub bin_x: Vec<f64>,
    /// Binned maximum: values.
    pub bin_max: Vec<f64>,
    /// The bound `R0 + S d` on `[0, r]` as `(R0, S, r)` in the axes' units.
    pub bound: Option<(f64, f64, f64)>,
}

/// One controller's tracking error over time (median and quartiles over rollouts).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackingSeries {
    /// Legend label.
    pub label: String,
    /// Times.
    pub x: Vec<f64>,
    /// Median.
    pub median: Vec<f64>,
    /// Lower quartile.
    pub lower: Vec<f64>,
    /// Upper quartile.
    pub upper: Vec<f64>,
}

/// The bottom plot of one panel: up to four controllers, in legend order; a controller without
/// rollouts is `None` (its legend entry stays, the panel says it is missing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackingPanel {
    /// Panel title.
    pub title: String,
    /// x-axis description.
    pub x_label: String,
    /// y-axis description.
    pub y_label: String,
    /// The controllers (`None`: not run, e.g. an infeasible design).
    pub series: Vec<Option<TrackingSeries>>,
    /// A note printed in the plot's corner (e.g. which design is missing and why).
    pub note: Option<String>,
}

fn check(series: &str, field: &'static str, v: &[f64], n: usize) -> Result<(), ReportError> {
    if v.len() != n {
        return Err(ReportError::LengthMismatch {
            series: series.to_string(),
            field,
            reference: "x",
            expected: n,
            got: v.len(),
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
    }
    Ok(())
}

/// Writes `STEM.png` and `STEM.svg`: `columns.len()` panels side by side (profile on top,
/// tracking below) and a legend row with `labels` (one per controller slot). Values are checked
/// (equal lengths, finite); the tracking axis is logarithmic when every drawn value is positive.
pub fn figure3_plot(
    path_stem: impl AsRef<Path>,
    title: &str,
    labels: &[String],
    columns: &[(ProfilePanel, TrackingPanel)],
) -> Result<PlotFiles, ReportError> {
    if columns.is_empty() {
        return Err(ReportError::Empty {
            what: format!("composite {title:?}"),
            needs: "panel",
        });
    }
    if labels.len() > SERIES_COLORS.len() {
        return Err(ReportError::LengthMismatch {
            series: "composite legend".into(),
            field: "labels",
            reference: "controller styles",
            expected: SERIES_COLORS.len(),
            got: labels.len(),
        });
    }
    for (p, t) in columns {
        check(&p.title, "error", &p.error, p.distance.len())?;
        check(&p.title, "distance", &p.distance, p.distance.len())?;
        check(&p.title, "bin_max", &p.bin_max, p.bin_x.len())?;
        check(&p.title, "bin_x", &p.bin_x, p.bin_x.len())?;
        if t.series.len() > SERIES_COLORS.len() {
            return Err(ReportError::LengthMismatch {
                series: t.title.clone(),
                field: "series",
                reference: "controller styles",
                expected: SERIES_COLORS.len(),
                got: t.series.len(),
            });
        }
        for s in t.series.iter().flatten() {
            let n = s.x.len();
            check(&s.label, "x", &s.x, n)?;
            check(&s.label, "median", &s.median, n)?;
            check(&s.label, "lower", &s.lower, n)?;
            check(&s.label, "upper", &s.upper, n)?;
        }
    }
    ensure_fonts()?;
    let stem = path_stem.as_ref();
    let size = (COLUMN_WIDTH * columns.len() as u32, COMPOSITE_HEIGHT);
    let png = with_suffix(stem, "png")?;
    let svg = with_suffix(stem, "svg")?;
    render_atomic(&png, |tmp| {
        let root = TextRaster::new(BitMapBackend::new(tmp, size)).into_drawing_area();
        draw(&root, title, labels, columns)
            .and_then(|()| root.present().map_err(backend_err))
            .map_err(|message| ReportError::Plot {
                path: png.clone(),
                message,
            })
    })?;
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        draw(&root, title, labels, columns)
            .and_then(|()| root.present().map_err(backend_err))
            .map_err(|message| ReportError::Plot {
                path: svg.clone(),
                message,
            })?;
    }
    write_atomic(&svg, text.as_bytes())?;
    Ok(PlotFiles { png, svg })
}

type DrawResult = Result<(), String>;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    labels: &[String],
    columns: &[(ProfilePanel, TrackingPanel)],
) -> DrawResult {
    root.fill(&WHITE).map_err(backend_err)?;
    let area = root
        .titled(title, (FONT, 28.0).into_font().color(&BLACK))
        .map_err(backend_err)?;
    let (_, h) = area.dim_in_pixel();
    let (w, _) = area.dim_in_pixel();
    let slots = labels.len() as u32 + 1;
    let per_row = ((w.saturating_sub(40)) / 300).clamp(1, slots);
    let legend_h = 30 * slots.div_ceil(per_row) + 20;
    let (panels, legend) = area.split_vertically(h.saturating_sub(legend_h));
    let cols = panels.split_evenly((2, columns.len()));
    for (j, (p, t)) in columns.iter().enumerate() {
        draw_profile(&cols[j], p)?;
        draw_tracking_panel(&cols[columns.len() + j], t)?;
    }
    draw_legend(&legend, labels)
}

fn min_max(v: impl IntoIterator<Item = f64>) -> (f64, f64) {
    v.into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        })
}

fn padded(lo: f64, hi: f64, zero: bool) -> Range<f64> {
    if !(lo.is_finite() && hi.is_finite()) {
        return 0.0..1.0;
    }
    if hi <= lo {
        let d = lo.abs().max(1.0) / 10.0;
        return lo - d..hi + d;
    }
    let span = hi - lo;
    let start = if zero && lo >= 0.0 && lo <= 0.1 * span {
        0.0
    } else {
        lo - 0.04 * span
    };
    start..hi + 0.04 * span
}

fn tick(v: f64) -> String {
    let a = v.abs();
    if a < 1e-12 {
        "0".into()
    } else if (1e-3..1e5).contains(&a) {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        let s = format!("{v:.1e}");
        s.replace(".0e", "e")
    }
}

fn mesh<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    x_label: &str,
    y_label: &str,
) -> DrawResult
where
    DB: DrawingBackend + 'a,
    X: plotters::coord::ranged1d::Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style((FONT, 14.0).into_font())
        .axis_desc_style((FONT, 15.0).into_font())
        .bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(TRANSPARENT)
        .axis_style(BLACK)
        .draw()
        .map_err(backend_err)
}

fn draw_profile<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &ProfilePanel) -> DrawResult {
    let mut xs: Vec<f64> = p.distance.clone();
    let mut ys: Vec<f64> = p.error.clone();
    xs.extend(&p.bin_x);
    ys.extend(&p.bin_max);
    if let Some((r0, s, r)) = p.bound {
        xs.extend([0.0, r]);
        ys.extend([r0, r0 + s * r]);
    }
    let (x0, x1) = min_max(xs);
    let (y0, y1) = min_max(ys);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, (FONT, 19.0).into_font())
        .margin(8)
        .margin_right(18)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(padded(x0, x1, true), padded(y0, y1, true))
        .map_err(backend_err)?;
    mesh(&mut chart, &p.x_label, &p.y_label)?;
    let dots = RGBColor(86, 180, 233).mix(0.45).filled();
    chart
        .draw_series(
            p.distance
                .iter()
                .zip(&p.error)
                .map(|(&x, &y)| Circle::new((x, y), 2, dots)),
        )
        .map_err(backend_err)?;
    let bins: Vec<(f64, f64)> = p
        .bin_x
        .iter()
        .copied()
        .zip(p.bin_max.iter().copied())
        .collect();
    let binc = RGBColor(230, 159, 0);
    chart
        .draw_series(LineSeries::new(bins.clone(), binc.stroke_width(2)))
        .map_err(backend_err)?;
    chart
        .draw_series(bins.iter().map(|&q| Circle::new(q, 3, binc.filled())))
        .map_err(backend_err)?;
    if let Some((r0, s, r)) = p.bound {
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, r0), (r, r0 + s * r)],
                10,
                6,
                BLACK.stroke_width(2),
            ))
            .map_err(backend_err)?;
    }
    // A small key of the profile's own marks, top left.
    let font = (FONT, 13.0).into_font().color(&BLACK);
    let (ox, oy) = (84, 46);
    let bound_label = match p.bound {
        Some((r0, s, r)) => format!(
            "R0 + S d, d <= r (R0 = {}, S = {}, r = {})",
            tick(r0),
            tick(s),
            tick(r)
        ),
        None => "no bound".to_string(),
    };
    let entries: [(&str, RGBColor, u8); 3] = [
        ("test points", RGBColor(86, 180, 233), 0),
        ("binned max", binc, 1),
        (bound_label.as_str(), BLACK, 2),
    ];
    for (i, (label, c, kind)) in entries.iter().enumerate() {
        let cy = oy + 18 * i as i32;
        match kind {
            0 => area
                .draw(&Circle::new((ox + 10, cy), 3, c.filled()))
                .map_err(backend_err)?,
            1 => area
                .draw(&PathElement::new(
                    [(ox, cy), (ox + 20, cy)],
                    c.stroke_width(2),
                ))
                .map_err(backend_err)?,
            _ => {
                for (a, b) in [(0, 7), (12, 20)] {
                    area.draw(&PathElement::new(
                        [(ox + a, cy), (ox + b, cy)],
                        c.stroke_width(2),
                    ))
                    .map_err(backend_err)?;
                }
            }
        }
        area.draw(&Text::new(
            label.to_string(),
            (ox + 26, cy),
            font.clone().pos(Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(backend_err)?;
    }
    Ok(())
}

fn draw_tracking_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    t: &TrackingPanel,
) -> DrawResult {
    let vals: Vec<f64> = t
        .series
        .iter()
        .flatten()
        .flat_map(|s| s.lower.iter().chain(&s.median).chain(&s.upper).copied())
        .collect();
    let (x0, x1) = min_max(t.series.iter().flatten().flat_map(|s| s.x.iter().copied()));
    let (y0, y1) = min_max(vals.iter().copied());
    let x = padded(x0, x1, true);
    let log = !vals.is_empty() && y0 > 0.0;
    if log {
        let (l0, l1) = (y0.log10(), y1.log10());
        let r = padded(l0, l1, false);
        let (lo, hi) = (10f64.powf(r.start), 10f64.powf(r.end));
        let y = (lo..hi).log_scale().with_key_points(log_ticks(lo, hi));
        draw_tracking(area, t, x, y)
    } else {
        draw_tracking(area, t, x, padded(y0, y1, true))
    }
}

fn draw_tracking<DB, Y>(
    area: &DrawingArea<DB, Shift>,
    t: &TrackingPanel,
    x: Range<f64>,
    y: Y,
) -> DrawResult
where
    DB: DrawingBackend,
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(area)
        .caption(&t.title, (FONT, 19.0).into_font())
        .margin(8)
        .margin_right(18)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(x.clone(), y)
        .map_err(backend_err)?;
    mesh(&mut chart, &t.x_label, &t.y_label)?;
    let span = x.end - x.start;
    for (i, s) in t.series.iter().enumerate() {
        let Some(s) = s else { continue };
        let c = SERIES_COLORS[i];
        let pts: Vec<(f64, f64)> = s.x.iter().copied().zip(s.median.iter().copied()).collect();
        let style = c.stroke_width(3);
        match SERIES_DASHES[i] {
            None => chart
                .draw_series(LineSeries::new(pts, style))
                .map_err(backend_err)?,
            Some((d, g)) => chart
                .draw_series(DashedLineSeries::new(pts, d, g, style))
                .map_err(backend_err)?,
        };
        // Quartile bars at 10 evenly spaced times, shifted per controller so they do not overlap.
        let n = s.x.len();
        if n == 0 {
            continue;
        }
        let shift = (i as f64 - 1.5) * 0.012 * span;
        for b in 0..10usize {
            let k = ((2 * b + 1) * n) / 20;
            let k = k.min(n - 1);
            let xb = s.x[k] + shift;
            let bar = c.stroke_width(2);
            let cap = 0.006 * span;
            chart
                .draw_series([
                    PathElement::new([(xb, s.lower[k]), (xb, s.upper[k])], bar),
                    PathElement::new([(xb - cap, s.lower[k]), (xb + cap, s.lower[k])], bar),
                    PathElement::new([(xb - cap, s.upper[k]), (xb + cap, s.upper[k])], bar),
                ])
                .map_err(backend_err)?;
        }
    }
    if let Some(note) = &t.note {
        let font = (FONT, 13.0).into_font().color(&RGBColor(60, 60, 60));
        for (i, line) in note.lines().enumerate() {
            area.draw(&Text::new(
                line.to_string(),
                (84, 46 + 17 * i as i32),
                font.clone().pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(backend_err)?;
        }
    }
    Ok(())
}

fn draw_legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, labels: &[String]) -> DrawResult {
    let (w, h) = area.dim_in_pixel();
    let font = (FONT, 17.0).into_font().color(&BLACK);
    // Entries on a grid of slots at least 300 pixels wide; the note takes the last slot.
    let slots = (labels.len() + 1) as i32;
    let per_row = ((w as i32 - 40) / 300).clamp(1, slots);
    let rows = (slots + per_row - 1) / per_row;
    let slot = (w as i32 - 40) / per_row;
    let row_h = (h as i32 / rows.max(1)).max(18);
    let place = |i: i32| (20 + slot * (i % per_row), row_h * (i / per_row) + row_h / 2);
    for (i, label) in labels.iter().enumerate() {
        let (x0, cy) = place(i as i32);
        let c = SERIES_COLORS[i];
        let style = c.stroke_width(3);
        match SERIES_DASHES[i] {
            None => area
                .draw(&PathElement::new([(x0, cy), (x0 + 48, cy)], style))
                .map_err(backend_err)?,
            Some((d, g)) => {
                let mut a = 0i32;
                while a < 48 {
                    let b = (a + d as i32).min(48);
                    area.draw(&PathElement::new([(x0 + a, cy), (x0 + b, cy)], style))
                        .map_err(backend_err)?;
                    a = b + g as i32;
                }
            }
        }
        area.draw(&PathElement::new(
            [(x0 + 24, cy - 8), (x0 + 24, cy + 8)],
            c.stroke_width(2),
        ))
        .map_err(backend_err)?;
        area.draw(&Text::new(
            label.clone(),
            (x0 + 58, cy),
            font.clone().pos(Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(backend_err)?;
    }
    let (x0, cy) = place(labels.len() as i32);
    area.draw(&Text::new(
        "lines: median over rollouts; bars: quartiles".to_string(),
        (x0, cy),
        (FONT, 15.0)
            .into_font()
            .color(&RGBColor(80, 80, 80))
            .pos(Pos::new(HPos::Left, VPos::Center)),
    ))
    .map_err(backend_err)?;
    Ok(())
}
