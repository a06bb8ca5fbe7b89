//! The report's charts, drawn with plotters: line charts (one or a grid of panels), a heat map,
//! a stability map (scatter with bound curves) and cloth meshes coloured by a per-particle
//! value. Every chart is written twice, as PNG ([`BitMapBackend`], encoded by `image`) and as
//! SVG ([`SVGBackend`]), both atomically. Logarithmic axes are drawn as log10 of the value
//! with `1eN` tick labels.

use crate::error::{Error, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Something that can be drawn on any plotters backend.
pub trait Chart {
    /// Draws the chart on `area`.
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> std::result::Result<(), String>;
}

fn perr<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Writes `DIR/STEM.png` and `DIR/STEM.svg` of `chart` at `size` pixels.
pub fn save<C: Chart>(chart: &C, dir: &Path, stem: &str, size: (u32, u32)) -> Result<()> {
    crate::export::font::register();
    let plot_err = |path: &Path, msg: String| Error::io(path, std::io::Error::other(format!("plotting failed: {msg}")));
    let png = dir.join(format!("{stem}.png"));
    let mut buf = vec![255u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(&png, perr(e)))?;
        chart.draw(&root).map_err(|m| plot_err(&png, m))?;
        root.present().map_err(|e| plot_err(&png, perr(e)))?;
    }
    let mut encoded = Vec::new();
    {
        use image::ImageEncoder;
        image::codecs::png::PngEncoder::new(&mut encoded)
            .write_image(&buf, size.0, size.1, image::ExtendedColorType::Rgb8)
            .map_err(|e| plot_err(&png, e.to_string()))?;
    }
    crate::io::write_bytes_atomic(&png, &encoded)?;
    let svg_path = dir.join(format!("{stem}.svg"));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(&svg_path, perr(e)))?;
        chart.draw(&root).map_err(|m| plot_err(&svg_path, m))?;
        root.present().map_err(|e| plot_err(&svg_path, perr(e)))?;
    }
    crate::io::write_bytes_atomic(&svg_path, svg.as_bytes())
}

/// A qualitative palette (Tableau 10).
#[must_use]
pub fn palette(i: usize) -> RGBColor {
    const P: [(u8, u8, u8); 8] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
    ];
    let (r, g, b) = P[i % P.len()];
    RGBColor(r, g, b)
}

/// Viridis-like colour of `t ∈ [0, 1]` (clamped).
#[must_use]
pub fn viridis(t: f64) -> RGBColor {
    const A: [(f64, f64, f64); 5] =
        [(68.0, 1.0, 84.0), (59.0, 82.0, 139.0), (33.0, 145.0, 140.0), (94.0, 201.0, 98.0), (253.0, 231.0, 37.0)];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (A.len() - 1) as f64;
    let i = (x.floor() as usize).min(A.len() - 2);
    let f = x - i as f64;
    let mix = |a: f64, b: f64| (a + (b - a) * f).round() as u8;
    RGBColor(mix(A[i].0, A[i + 1].0), mix(A[i].1, A[i + 1].1), mix(A[i].2, A[i + 1].2))
}

/// One curve of a line chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// Points `(x, y)` in data units (log10 already applied where the axis is log).
    pub points: Vec<(f64, f64)>,
    /// Palette index.
    pub color: usize,
    /// Draw markers at the points too.
    pub markers: bool,
}

/// A line chart.
#[derive(Debug, Clone)]
pub struct LineChart {
    /// Caption.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// Curves.
    pub series: Vec<Series>,
    /// X tick labels as `1eN` (the points hold log10 x).
    pub log_x: bool,
    /// Y tick labels as `1eN` (the points hold log10 y).
    pub log_y: bool,
}

fn range_of(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 * (1.0 + hi.abs()) {
        let pad = 0.05 * (1.0 + hi.abs());
        return (lo - pad, hi + pad);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

fn tick(log: bool, v: f64) -> String {
    if log {
        format!("1e{v:.1}").replace(".0", "")
    } else if v != 0.0 && (v.abs() < 1e-2 || v.abs() >= 1e5) {
        format!("{v:.1e}")
    } else {
        format!("{v:.3}").trim_end_matches('0').trim_end_matches('.').to_owned()
    }
}

impl Chart for LineChart {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let (x0, x1) = range_of(self.series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
        let (y0, y1) = range_of(self.series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
        let mut chart = ChartBuilder::on(area)
            .caption(&self.title, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(62)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(perr)?;
        let (lx, ly) = (self.log_x, self.log_y);
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .x_labels(6)
            .y_labels(6)
            .x_label_formatter(&|v| tick(lx, *v))
            .y_label_formatter(&|v| tick(ly, *v))
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(perr)?;
        for s in &self.series {
            let color = palette(s.color);
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), color.stroke_width(2)))
                .map_err(perr)?
                .label(s.name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
            if s.markers {
                chart.draw_series(s.points.iter().map(|&p| Circle::new(p, 3, color.filled()))).map_err(perr)?;
            }
        }
        if self.series.len() > 1 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(perr)?;
        }
        Ok(())
    }
}

/// Several charts in a grid of `cols` columns.
#[derive(Debug, Clone)]
pub struct Panels<C> {
    /// The panels, row-major.
    pub charts: Vec<C>,
    /// Columns.
    pub cols: usize,
}

impl<C: Chart> Chart for Panels<C> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let cols = self.cols.max(1);
        let rows = self.charts.len().div_ceil(cols).max(1);
        let cells = area.split_evenly((rows, cols));
        for (chart, cell) in self.charts.iter().zip(cells.iter()) {
            chart.draw(cell)?;
        }
        Ok(())
    }
}

/// A heat map of `values[iy][ix]` over the grid `xs × ys`, with a marked point.
#[derive(Debug, Clone)]
pub struct HeatMap {
    /// Caption.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// Cell centres along x (increasing).
    pub xs: Vec<f64>,
    /// Cell centres along y (increasing).
    pub ys: Vec<f64>,
    /// `values[iy][ix]`; colour by value from min (dark) to max (bright).
    pub values: Vec<Vec<f64>>,
    /// A point to mark (the optimum).
    pub mark: Option<(f64, f64)>,
    /// What the colour shows.
    pub value_label: String,
}

fn edges(c: &[f64]) -> Vec<f64> {
    let n = c.len();
    if n == 1 {
        return vec![c[0] - 0.5, c[0] + 0.5];
    }
    let mut e = Vec::with_capacity(n + 1);
    e.push(c[0] - 0.5 * (c[1] - c[0]));
    for i in 0..n - 1 {
        e.push(0.5 * (c[i] + c[i + 1]));
    }
    e.push(c[n - 1] + 0.5 * (c[n - 1] - c[n - 2]));
    e
}

impl Chart for HeatMap {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let (ex, ey) = (edges(&self.xs), edges(&self.ys));
        let (lo, hi) = range_of(self.values.iter().flatten().copied());
        let (main, bar) = area.split_horizontally(area.dim_in_pixel().0.saturating_sub(90));
        let mut chart = ChartBuilder::on(&main)
            .caption(&self.title, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(62)
            .build_cartesian_2d(ex[0]..ex[ex.len() - 1], ey[0]..ey[ey.len() - 1])
            .map_err(perr)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .x_label_formatter(&|v| tick(false, *v))
            .y_label_formatter(&|v| tick(false, *v))
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(perr)?;
        let t = |v: f64| (v - lo) / (hi - lo);
        let mut rects = Vec::new();
        for (iy, row) in self.values.iter().enumerate() {
            for (ix, &v) in row.iter().enumerate() {
                rects.push(Rectangle::new([(ex[ix], ey[iy]), (ex[ix + 1], ey[iy + 1])], viridis(t(v)).filled()));
            }
        }
        chart.draw_series(rects).map_err(perr)?;
        if let Some(m) = self.mark {
            chart.draw_series(std::iter::once(Cross::new(m, 8, RED.stroke_width(3)))).map_err(perr)?;
        }
        colour_bar(&bar, lo, hi, &self.value_label)
    }
}

fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    lo: f64,
    hi: f64,
    label: &str,
) -> std::result::Result<(), String> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(30)
        .margin_bottom(40)
        .margin_right(8)
        .y_label_area_size(50)
        .caption(label, ("sans-serif", 11))
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(perr)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(5)
        .y_label_formatter(&|v| tick(false, *v))
        .label_style(("sans-serif", 11))
        .draw()
        .map_err(perr)?;
    let n = 64;
    chart
        .draw_series((0..n).map(|i| {
            let a = lo + (hi - lo) * i as f64 / n as f64;
            let b = lo + (hi - lo) * (i + 1) as f64 / n as f64;
            Rectangle::new([(0.0, a), (1.0, b)], viridis((i as f64 + 0.5) / n as f64).filled())
        }))
        .map_err(perr)?;
    Ok(())
}

/// A scatter of classified points (stable: filled green circle; diverged: red cross) with
/// reference curves.
#[derive(Debug, Clone)]
pub struct ClassMap {
    /// Caption.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// `(x, y, stable)`, log10 applied where the axis is log.
    pub points: Vec<(f64, f64, bool)>,
    /// Reference curves (bounds).
    pub curves: Vec<Series>,
    /// X range.
    pub x_range: (f64, f64),
    /// Y range.
    pub y_range: (f64, f64),
    /// X ticks as `1eN`.
    pub log_x: bool,
    /// Y ticks as `1eN`.
    pub log_y: bool,
}

impl Chart for ClassMap {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let mut chart = ChartBuilder::on(area)
            .caption(&self.title, ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(self.x_range.0..self.x_range.1, self.y_range.0..self.y_range.1)
            .map_err(perr)?;
        let (lx, ly) = (self.log_x, self.log_y);
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .x_labels(6)
            .y_labels(6)
            .x_label_formatter(&|v| tick(lx, *v))
            .y_label_formatter(&|v| tick(ly, *v))
            .label_style(("sans-serif", 11))
            .draw()
            .map_err(perr)?;
        for s in &self.curves {
            let color = palette(s.color);
            let (x0, x1, y0, y1) = (self.x_range.0, self.x_range.1, self.y_range.0, self.y_range.1);
            let pts: Vec<_> =
                s.points.iter().copied().filter(|p| p.0 >= x0 && p.0 <= x1 && p.1 >= y0 && p.1 <= y1).collect();
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(perr)?
                .label(s.name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
        }
        let green = RGBColor(44, 160, 44);
        chart
            .draw_series(self.points.iter().filter(|p| p.2).map(|&(x, y, _)| Circle::new((x, y), 5, green.filled())))
            .map_err(perr)?;
        chart
            .draw_series(
                self.points.iter().filter(|p| !p.2).map(|&(x, y, _)| Cross::new((x, y), 5, RED.stroke_width(2))),
            )
            .map_err(perr)?;
        if !self.curves.is_empty() {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 11))
                .position(SeriesLabelPosition::LowerLeft)
                .draw()
                .map_err(perr)?;
        }
        Ok(())
    }
}

/// A cloth mesh projected on the x–y plane: springs as segments, particles as dots, optionally
/// coloured by a per-particle value with a colour bar.
#[derive(Debug, Clone)]
pub struct MeshChart {
    /// Caption.
    pub title: String,
    /// Springs `((x, y), (x, y))`, m.
    pub segments: Vec<((f64, f64), (f64, f64))>,
    /// Particles `(x, y)`, m.
    pub points: Vec<(f64, f64)>,
    /// Per-particle values (colour), or none for plain dots.
    pub values: Option<Vec<f64>>,
    /// Colour-bar label.
    pub value_label: String,
    /// Common bounds `(x0, x1, y0, y1)` so panels compare.
    pub bounds: (f64, f64, f64, f64),
    /// Colour scale maximum (values from 0).
    pub value_max: f64,
}

impl Chart for MeshChart {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let (main, bar) = if self.values.is_some() {
            let (a, b) = area.split_horizontally(area.dim_in_pixel().0.saturating_sub(90));
            (a, Some(b))
        } else {
            (area.clone(), None)
        };
        let (x0, x1, y0, y1) = self.bounds;
        let mut chart = ChartBuilder::on(&main)
            .caption(&self.title, ("sans-serif", 14))
            .margin(6)
            .x_label_area_size(28)
            .y_label_area_size(40)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(perr)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(5)
            .y_labels(5)
            .x_label_formatter(&|v| tick(false, *v))
            .y_label_formatter(&|v| tick(false, *v))
            .label_style(("sans-serif", 10))
            .draw()
            .map_err(perr)?;
        let grey = RGBColor(150, 150, 150);
        chart
            .draw_series(self.segments.iter().map(|&(a, b)| PathElement::new(vec![a, b], grey.stroke_width(1))))
            .map_err(perr)?;
        let r = if self.points.len() > 100 { 3 } else { 4 };
        match &self.values {
            Some(v) => {
                let vmax = if self.value_max > 0.0 { self.value_max } else { 1.0 };
                chart
                    .draw_series(
                        self.points.iter().zip(v).map(|(&p, &val)| Circle::new(p, r, viridis(val / vmax).filled())),
                    )
                    .map_err(perr)?;
            }
            None => {
                chart.draw_series(self.points.iter().map(|&p| Circle::new(p, r, palette(0).filled()))).map_err(perr)?;
            }
        }
        if let Some(bar) = bar {
            colour_bar(&bar, 0.0, self.value_max.max(f64::MIN_POSITIVE), &self.value_label)?;
        }
        Ok(())
    }
}
