//! PNG figures without system fonts (plotters' bitmap backend with an embedded DejaVu
//! font): x-y charts (the sweep's W_max(N) with its fit, Fig 7; time series per run,
//! Fig 5; `esker plot`) and channel cross-sections with grains as discs (Fig 6,
//! `esker render`).
//!
//! Every chart's legend sits in a strip below the plot, so it never covers data; axis
//! labels carry the unit (`esker_analysis::units::axis_label`).

use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::element::{Drawable, PointCollection};
use plotters::prelude::*;
use plotters::style::text_anchor::{self, HPos, VPos};
use plotters::style::FontStyle;
use plotters_backend::{BackendColor, DrawingErrorKind};

static FONT: &[u8] = include_bytes!("../../plugins/continuum-channel/assets/DejaVuSansMono.ttf");
const FAMILY: &str = "esker-sans";

fn register_font() -> Result<()> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    if *DONE.get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok()) {
        Ok(())
    } else {
        Err(anyhow!("the embedded font could not be loaded"))
    }
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Style {
    /// A line through the points.
    Line,
    /// Markers with no line.
    Points,
}

/// A named series of (x, y) points.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
    /// Line or markers.
    pub style: Style,
}

fn range(values: impl Iterator<Item = f64>, include_zero: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if include_zero {
        lo = lo.min(0.0);
        hi = hi.max(0.0);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo <= 1e-12 * (hi.abs() + lo.abs()).max(1e-300) {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Tick labels for an axis over `lo..hi`: as many decimals as the tick spacing needs,
/// scientific notation for very small or very large numbers.
pub fn tick_label(v: f64, lo: f64, hi: f64) -> String {
    let big = lo.abs().max(hi.abs());
    let step = (hi - lo).abs() / 8.0;
    if v == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e5).contains(&big) {
        return format!("{v:.2e}");
    }
    let decimals = if step > 0.0 { (-step.log10().floor()).max(0.0) as usize } else { 2 };
    format!("{v:.decimals$}")
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

type DrawResult<T> = std::result::Result<T, anyhow::Error>;

fn draw_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> anyhow::Error + '_ {
    move |e| anyhow!("cannot draw {}: {e}", path.display())
}

const LEGEND_ROW: u32 = 24;

/// The legend's entries laid out in rows across `width`: (row, x offset) per entry, and
/// the number of rows.
fn legend_layout(labels: &[&str], width: u32) -> (Vec<(u32, u32)>, u32) {
    // The font is monospaced: 14 px text is 8.4 px a character.
    let entry = |l: &str| 40 + (l.chars().count() as f64 * 8.4).ceil() as u32 + 24;
    let (mut row, mut x, mut places) = (0, 0, Vec::new());
    for l in labels {
        let w = entry(l);
        if x > 0 && x + w > width {
            row += 1;
            x = 0;
        }
        places.push((row, x));
        x += w;
    }
    (places, if labels.is_empty() { 0 } else { row + 1 })
}

/// Draws an x-y chart to `path` (PNG, 900 px wide, 600 px high plus a legend strip below
/// the plot when there are several series). The axis labels should carry the units.
pub fn chart(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series], y_from_zero: bool) -> Result<()> {
    register_font()?;
    let err = draw_err(path);
    let labels: Vec<&str> = if series.len() > 1 { series.iter().map(|s| s.label.as_str()).collect() } else { Vec::new() };
    let (width, left) = (900u32, 85u32);
    let (places, rows) = legend_layout(&labels, width - left - 15);
    let legend_h = if rows > 0 { rows * LEGEND_ROW + 12 } else { 0 };
    let root = BitMapBackend::new(path, (width, 600 + legend_h)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let (plot_area, legend_area) = root.split_vertically(600);
    let (xlo, xhi) = range(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)), false);
    let (ylo, yhi) = range(series.iter().flat_map(|s| s.points.iter().map(|p| p.1)), y_from_zero);
    let mut c = ChartBuilder::on(&plot_area)
        .caption(title, (FAMILY, 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(left - 15)
        .build_cartesian_2d(xlo..xhi, ylo..yhi)
        .map_err(&err)?;
    let xf = move |v: &f64| tick_label(*v, xlo, xhi);
    let yf = move |v: &f64| tick_label(*v, ylo, yhi);
    c.configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .draw()
        .map_err(&err)?;
    for (k, s) in series.iter().enumerate() {
        let col = PALETTE[k % PALETTE.len()];
        match s.style {
            Style::Line => {
                c.draw_series(LineSeries::new(s.points.iter().copied(), col.stroke_width(2))).map_err(&err)?;
            }
            Style::Points => {
                c.draw_series(s.points.iter().map(|&p| Circle::new(p, 5, col.filled()))).map_err(&err)?;
            }
        }
    }
    // The legend: below the plot, aligned with its left edge.
    let font = (FAMILY, 14).into_font().color(&BLACK);
    for (k, (s, &(row, x))) in series.iter().zip(&places).enumerate() {
        let col = PALETTE[k % PALETTE.len()];
        let (x, y) = ((left + x) as i32, (row * LEGEND_ROW + 12 + LEGEND_ROW / 2) as i32);
        match s.style {
            Style::Line => legend_area.draw(&PathElement::new(vec![(x, y), (x + 30, y)], col.stroke_width(2))),
            Style::Points => legend_area.draw(&Circle::new((x + 15, y), 5, col.filled())),
        }
        .map_err(&err)?;
        legend_area.draw_text(&s.label, &font.pos(text_anchor::Pos::new(HPos::Left, VPos::Center)), (x + 40, y)).map_err(&err)?;
    }
    root.present().map_err(&err)?;
    Ok(())
}

/// The viridis colour map at `t` in [0, 1] (clamped; NaN is grey).
pub fn viridis(t: f64) -> RGBColor {
    // Viridis at 0, 1/8, ..., 1 (matplotlib's table), linearly interpolated between.
    const STOPS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ];
    if t.is_nan() {
        return RGBColor(160, 160, 160);
    }
    let s = t.clamp(0.0, 1.0) * 8.0;
    let k = (s.floor() as usize).min(7);
    let f = s - k as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// One panel of a cross-section figure: grains seen along y (an orthographic x-z
/// projection), one value per grain for the colour.
pub struct GrainPanel {
    /// The panel's title.
    pub title: String,
    /// Grain centres (x, y, z), m.
    pub centres: Vec<[f64; 3]>,
    /// Grain radii, m.
    pub radius: Vec<f64>,
    /// The coloured value per grain.
    pub value: Vec<f64>,
    /// Height z of the ice wall, m, if the run has one.
    pub wall: Option<f64>,
}

/// A cross-section figure: panels stacked top to bottom on common axes and one colour
/// bar.
pub struct Sections {
    /// The panels.
    pub panels: Vec<GrainPanel>,
    /// The colour bar's label, e.g. `vertical_displacement [m]`.
    pub quantity: String,
    /// Values at the ends of the colour map (None: the smallest and largest over all
    /// panels).
    pub range: Option<(f64, f64)>,
    /// Width of the image, px.
    pub width: u32,
}

/// Where a panel's plot lies in the image: its pixel rectangle and the data ranges it
/// shows (equal scales in x and z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PanelLayout {
    /// Left, top, right, bottom edge of the plot, px (right and bottom exclusive).
    pub pixels: (i32, i32, i32, i32),
    /// The x range, m.
    pub x: (f64, f64),
    /// The z range, m.
    pub z: (f64, f64),
}

impl PanelLayout {
    /// The image position (continuous, px) of the point (x, z).
    pub fn pixel_of(&self, x: f64, z: f64) -> (f64, f64) {
        let (l, t, r, b) = self.pixels;
        let px = l as f64 + (x - self.x.0) / (self.x.1 - self.x.0) * (r - l) as f64;
        let py = b as f64 - (z - self.z.0) / (self.z.1 - self.z.0) * (b - t) as f64;
        (px, py)
    }

    /// Pixels per metre (the same in x and z).
    pub fn scale(&self) -> f64 {
        (self.pixels.2 - self.pixels.0) as f64 / (self.x.1 - self.x.0)
    }
}

const SEC_LEFT: u32 = 80;
const SEC_RIGHT: u32 = 20;
const SEC_TOP: u32 = 34;
const SEC_BOTTOM: u32 = 50;
const SEC_BAR: u32 = 170;

impl Sections {
    /// The colour map's end values.
    pub fn value_range(&self) -> (f64, f64) {
        let (lo, hi) = self.range.unwrap_or_else(|| {
            self.panels.iter().flat_map(|p| p.value.iter().copied()).filter(|v| v.is_finite()).fold(
                (f64::INFINITY, f64::NEG_INFINITY),
                |(l, h), v| (l.min(v), h.max(v)),
            )
        });
        if !lo.is_finite() || !hi.is_finite() {
            return (0.0, 1.0);
        }
        if hi - lo <= 1e-15 * (lo.abs() + hi.abs()).max(1e-300) {
            let d = if lo == 0.0 { 1.0 } else { 0.01 * lo.abs() };
            return (lo - d, hi + d);
        }
        (lo, hi)
    }

    /// The data ranges common to every panel: the grains' extent in x, from the lowest
    /// grain to a band of ice above the highest wall (or grain) in z.
    fn data_ranges(&self) -> ((f64, f64), (f64, f64)) {
        let (mut x0, mut x1, mut z0, mut z1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        let mut wall = f64::NEG_INFINITY;
        for p in &self.panels {
            for (c, r) in p.centres.iter().zip(&p.radius) {
                x0 = x0.min(c[0] - r);
                x1 = x1.max(c[0] + r);
                z0 = z0.min(c[2] - r);
                z1 = z1.max(c[2] + r);
            }
            if let Some(w) = p.wall.filter(|w| w.is_finite()) {
                wall = wall.max(w);
            }
        }
        if !x0.is_finite() {
            return ((0.0, 1.0), (0.0, 1.0));
        }
        let top = z1.max(wall);
        let band = if wall.is_finite() { 0.1 } else { 0.02 } * (top - z0).max(1e-9);
        let pad = 0.01 * (x1 - x0).max(1e-9);
        ((x0 - pad, x1 + pad), (z0 - 0.02 * (top - z0).max(1e-9), top + band))
    }

    /// The image size and each panel's layout.
    pub fn layout(&self) -> ((u32, u32), Vec<PanelLayout>) {
        let width = self.width.max(SEC_LEFT + SEC_RIGHT + SEC_BAR + 100);
        let ((x0, x1), (z0, z1)) = self.data_ranges();
        let plot_w = width - SEC_LEFT - SEC_RIGHT - SEC_BAR;
        // Equal scales; a tall scene is capped at twice the plot's width and widened.
        let ideal_h = plot_w as f64 * (z1 - z0) / (x1 - x0);
        let plot_h = ideal_h.clamp(60.0, 2.0 * plot_w as f64).round() as u32;
        let s = (plot_w as f64 / (x1 - x0)).min(plot_h as f64 / (z1 - z0));
        let (xc, half_x) = (0.5 * (x0 + x1), 0.5 * plot_w as f64 / s);
        let x = (xc - half_x, xc + half_x);
        let z = (z0, z0 + plot_h as f64 / s);
        let panel_h = SEC_TOP + plot_h + SEC_BOTTOM;
        let layouts = (0..self.panels.len())
            .map(|k| {
                let top = (k as u32 * panel_h + SEC_TOP) as i32;
                PanelLayout { pixels: (SEC_LEFT as i32, top, (SEC_LEFT + plot_w) as i32, top + plot_h as i32), x, z }
            })
            .collect();
        ((width, panel_h * self.panels.len().max(1) as u32), layouts)
    }
}

/// Grains as filled discs, drawn pixel by pixel straight into the backend, in the order
/// given (so the last drawn is in front): (centre x, centre y, radius in px, colour).
struct Discs {
    discs: Vec<(f64, f64, f64, RGBColor)>,
    clip: (i32, i32, i32, i32),
    /// Whether discs get a darker rim of one pixel (so touching grains of one colour
    /// stay apart): when the smallest is 4 px or more, so that every grain looks alike.
    rims: bool,
}

impl<'a> PointCollection<'a, (i32, i32)> for &'a Discs {
    type Point = &'a (i32, i32);
    type IntoIter = std::iter::Empty<&'a (i32, i32)>;
    fn point_iter(self) -> Self::IntoIter {
        std::iter::empty()
    }
}

impl<DB: DrawingBackend> Drawable<DB> for Discs {
    fn draw<I: Iterator<Item = (i32, i32)>>(&self, _: I, backend: &mut DB, _: (u32, u32)) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        let (l, t, r, b) = self.clip;
        for &(cx, cy, rad, col) in &self.discs {
            // A pixel belongs to the disc when its centre does; a grain smaller than a
            // pixel still gets the pixel under its centre.
            let rad = rad.max(0.5);
            let rim = if self.rims { (rad - 1.0) * (rad - 1.0) } else { f64::INFINITY };
            let dark = RGBColor((col.0 as f64 * 0.7) as u8, (col.1 as f64 * 0.7) as u8, (col.2 as f64 * 0.7) as u8);
            let j0 = ((cy - rad - 0.5).ceil() as i32).max(t);
            let j1 = ((cy + rad - 0.5).floor() as i32).min(b - 1);
            for j in j0..=j1 {
                let dy = j as f64 + 0.5 - cy;
                let half = (rad * rad - dy * dy).max(0.0).sqrt();
                let i0 = ((cx - half - 0.5).ceil() as i32).max(l);
                let i1 = ((cx + half - 0.5).floor() as i32).min(r - 1);
                for i in i0..=i1 {
                    let dx = i as f64 + 0.5 - cx;
                    let c = if dx * dx + dy * dy > rim { dark } else { col };
                    backend.draw_pixel((i, j), BackendColor { alpha: 1.0, rgb: (c.0, c.1, c.2) })?;
                }
            }
            if j0 > j1 && (cx as i32) >= l && (cx as i32) < r && (cy as i32) >= t && (cy as i32) < b {
                backend.draw_pixel((cx as i32, cy as i32), BackendColor { alpha: 1.0, rgb: (col.0, col.1, col.2) })?;
            }
        }
        Ok(())
    }
}

const ICE: RGBColor = RGBColor(214, 232, 248);
const WALL: RGBColor = RGBColor(20, 60, 150);

/// Draws a cross-section figure on `root` (of the size [`Sections::layout`] gives) and
/// returns the panels' layouts. Grains are drawn back to front: the viewer looks along
/// +y, so a grain with a smaller y hides those behind it.
pub fn draw_sections<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Sections) -> DrawResult<Vec<PanelLayout>>
where
    DB::ErrorType: 'static,
{
    register_font()?;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("cannot draw the cross-section: {e}");
    root.fill(&WHITE).map_err(err)?;
    let ((width, height), layouts) = fig.layout();
    let (vlo, vhi) = fig.value_range();
    let colour = |v: f64| viridis((v - vlo) / (vhi - vlo));
    for (p, lay) in fig.panels.iter().zip(&layouts) {
        let (l, t, r, b) = lay.pixels;
        let area = root.clone().shrink((0, t - SEC_TOP as i32), (width - SEC_BAR, (b - t) as u32 + SEC_TOP + SEC_BOTTOM));
        let mut c = ChartBuilder::on(&area)
            .margin_top(SEC_TOP)
            .margin_right(SEC_RIGHT)
            .x_label_area_size(SEC_BOTTOM)
            .y_label_area_size(SEC_LEFT)
            .build_cartesian_2d(lay.x.0..lay.x.1, lay.z.0..lay.z.1)
            .map_err(err)?;
        let (xr, zr) = (lay.x, lay.z);
        let xf = move |v: &f64| tick_label(*v, xr.0, xr.1);
        let zf = move |v: &f64| tick_label(*v, zr.0, zr.1);
        c.configure_mesh()
            .disable_mesh()
            .x_desc("x [m]")
            .y_desc("z [m]")
            .x_label_formatter(&xf)
            .y_label_formatter(&zf)
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 16))
            .draw()
            .map_err(err)?;
        area.draw_text(&p.title, &(FAMILY, 18).into_font().color(&BLACK), (SEC_LEFT as i32, 8)).map_err(err)?;
        let wall_px = p.wall.filter(|w| w.is_finite()).map(|w| lay.pixel_of(lay.x.0, w).1);
        if let Some(wy) = wall_px {
            let wy = (wy.round() as i32).clamp(t, b);
            root.draw(&Rectangle::new([(l, t), (r, wy)], ICE.filled())).map_err(err)?;
        }
        // Back to front: the largest y first.
        let mut order: Vec<usize> = (0..p.centres.len()).collect();
        order.sort_by(|&i, &j| p.centres[j][1].total_cmp(&p.centres[i][1]));
        let s = lay.scale();
        let smallest = p.radius.iter().copied().filter(|r| r.is_finite()).fold(f64::INFINITY, f64::min) * s;
        let discs = Discs {
            rims: smallest >= 4.0,
            discs: order
                .iter()
                .map(|&i| {
                    let (px, py) = lay.pixel_of(p.centres[i][0], p.centres[i][2]);
                    (px, py, p.radius[i] * s, colour(p.value[i]))
                })
                .collect(),
            clip: lay.pixels,
        };
        root.draw(&discs).map_err(err)?;
        if let (Some(wy), Some(w)) = (wall_px, p.wall) {
            let wy = wy.round() as i32;
            if wy >= t && wy < b {
                root.draw(&Rectangle::new([(l, wy - 1), (r - 1, wy + 1)], WALL.filled())).map_err(err)?;
                if wy - t >= 20 {
                    let label = format!("ice wall, z = {w:.3} m");
                    root.draw_text(&label, &(FAMILY, 14).into_font().color(&WALL), (l + 8, wy - 18)).map_err(err)?;
                }
            }
        }
    }
    // The colour bar: beside the plots, as tall as the first panel's plot (at most
    // 400 px), ticks on its right and the quantity along it.
    if let Some(first) = layouts.first() {
        let (_, t, r, b) = first.pixels;
        let bar_top = t;
        let bar_h = (b - t).clamp(60, 400).min(height as i32 - t - 10);
        let x0 = r + SEC_RIGHT as i32 + 10;
        let x1 = x0 + 22;
        for j in 0..bar_h {
            let v = vhi - (j as f64 + 0.5) / bar_h as f64 * (vhi - vlo);
            root.draw(&Rectangle::new([(x0, bar_top + j), (x1, bar_top + j + 1)], colour(v).filled())).map_err(err)?;
        }
        root.draw(&Rectangle::new([(x0, bar_top), (x1, bar_top + bar_h)], BLACK.stroke_width(1))).map_err(err)?;
        let font = (FAMILY, 13).into_font().color(&BLACK);
        for v in nice_ticks(vlo, vhi, 8) {
            let y = bar_top + ((vhi - v) / (vhi - vlo) * bar_h as f64).round() as i32;
            root.draw(&PathElement::new(vec![(x1, y), (x1 + 5, y)], BLACK)).map_err(err)?;
            let style = font.pos(text_anchor::Pos::new(HPos::Left, VPos::Center));
            root.draw_text(&tick_label(v, vlo, vhi), &style, (x1 + 8, y)).map_err(err)?;
        }
        let label = (FAMILY, 15).into_font().color(&BLACK).transform(FontTransform::Rotate90);
        let lx = (width as i32 - 10).min(x1 + 85);
        root.draw_text(&fig.quantity, &label.pos(text_anchor::Pos::new(HPos::Center, VPos::Center)), (lx, bar_top + bar_h / 2))
            .map_err(err)?;
    }
    Ok(layouts)
}

/// About `n` round values between `lo` and `hi` (steps of 1, 2 or 5 × 10^k).
pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if hi <= lo || hi.is_nan() || lo.is_nan() || n == 0 {
        return vec![lo];
    }
    let raw = (hi - lo) / n as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    // k / (1/step) is exact for the round steps below 1 (-6 / 20 is -0.3, -6 × 0.05 is not).
    let inv = (1.0 / step).round();
    let value = |k: i64| if step < 1.0 { k as f64 / inv } else { k as f64 * step };
    (first..=last).map(value).collect()
}

/// Draws a cross-section figure as a PNG at `path`; returns its size and the panels'
/// layouts.
pub fn sections_png(path: &Path, fig: &Sections) -> Result<((u32, u32), Vec<PanelLayout>)> {
    let (size, _) = fig.layout();
    let root = BitMapBackend::new(path, size).into_drawing_area();
    let layouts = draw_sections(&root, fig)?;
    root.present().map_err(draw_err(path))?;
    Ok((size, layouts))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_and_labels_are_round() {
        assert_eq!(nice_ticks(-0.31, 0.02, 6), vec![-0.3, -0.2, -0.1, 0.0]);
        assert_eq!(nice_ticks(-0.31, 0.02, 8), vec![-0.3, -0.25, -0.2, -0.15, -0.1, -0.05, 0.0]);
        assert_eq!(nice_ticks(0.0, 1.0, 5), vec![0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        assert_eq!(nice_ticks(0.0, 4e4, 4), vec![0.0, 1e4, 2e4, 3e4, 4e4]);
        assert_eq!(tick_label(0.6000000000000001, 0.0, 1.0), "0.6");
        assert_eq!(tick_label(2.5e-6, 0.0, 1e-5), "2.50e-6");
        assert_eq!(tick_label(12000.0, 0.0, 40000.0), "12000");
        assert_eq!((viridis(0.0), viridis(1.0), viridis(f64::NAN)), (RGBColor(68, 1, 84), RGBColor(253, 231, 37), RGBColor(160, 160, 160)));
    }

    #[test]
    fn legends_wrap_into_rows_below_the_plot() {
        let (places, rows) = legend_layout(&["N = 2.5 kPa"; 8], 800);
        assert_eq!(rows, 2);
        assert_eq!(places[0], (0, 0));
        assert!(places.iter().all(|&(_, x)| x + 40 + 93 + 24 <= 800));
        assert_eq!(legend_layout(&[], 800).1, 0);
    }

    /// With several series the legend is a strip under the plot: the figure grows by it,
    /// the series' colours are there, and the plot area keeps only the curves' pixels.
    #[test]
    fn a_legend_is_drawn_below_the_plot() {
        let path = std::env::temp_dir().join(format!("esker-legend-{}.png", std::process::id()));
        let line = |k: f64| Series { label: format!("N = {k} kPa"), points: vec![(0.0, 0.0), (1.0, k)], style: Style::Line };
        chart(&path, "t", "time [s]", "mean_displacement [m]", &[line(1.0), line(2.0), line(3.0)], true).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        let _ = std::fs::remove_file(&path);
        let (_, rows) = legend_layout(&["N = 1 kPa"; 3], 900 - 85 - 15);
        assert_eq!((img.width(), img.height()), (900, 600 + rows * LEGEND_ROW + 12));
        let has = |c: RGBColor, rows: std::ops::Range<u32>| {
            rows.into_iter().any(|y| (0..img.width()).any(|x| img.get_pixel(x, y).0 == [c.0, c.1, c.2]))
        };
        for c in &PALETTE[..3] {
            assert!(has(*c, 600..img.height()), "{c:?} not in the legend");
        }
        // The legend's sample lines start at the plot's left edge, below the x axis.
        assert!(!has(PALETTE[0], 585..600));
    }

    /// Three grains side by side: each one's centre pixel has the colour map's colour for
    /// its value, a grain in front hides the one behind, and the scales are equal.
    #[test]
    fn a_grain_is_drawn_at_its_place_in_its_colour() {
        let fig = Sections {
            panels: vec![GrainPanel {
                title: "t".into(),
                centres: vec![[0.1, 0.0, 0.1], [0.3, 0.0, 0.1], [0.5, 0.0, 0.1], [0.5, -0.05, 0.1], [0.7, 0.0, 0.2]],
                radius: vec![0.05, 0.04, 0.05, 0.02, 0.05],
                value: vec![-1.0, 0.0, 0.5, 0.25, 1.0],
                wall: Some(0.3),
            }],
            quantity: "vertical_displacement [m]".into(),
            range: None,
            width: 900,
        };
        let ((w, h), layouts) = fig.layout();
        let mut buf = vec![0u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            assert_eq!(draw_sections(&root, &fig).unwrap(), layouts);
            root.present().unwrap();
        }
        let lay = layouts[0];
        let (l, t, r, b) = lay.pixels;
        assert!((((r - l) as f64 / (lay.x.1 - lay.x.0)) - ((b - t) as f64 / (lay.z.1 - lay.z.0))).abs() < 1e-9);
        let pixel = |x: f64, z: f64| {
            let (px, py) = lay.pixel_of(x, z);
            let k = ((py as u32 * w + px as u32) * 3) as usize;
            RGBColor(buf[k], buf[k + 1], buf[k + 2])
        };
        let expect = |v: f64| viridis((v + 1.0) / 2.0);
        assert_eq!(pixel(0.1, 0.1), expect(-1.0));
        assert_eq!(pixel(0.3, 0.1), expect(0.0));
        assert_eq!(pixel(0.7, 0.2), expect(1.0));
        // The small grain in front (y = -0.05) covers the big one's centre.
        assert_eq!(pixel(0.5, 0.1), expect(0.25));
        assert_eq!(pixel(0.5 + 0.035, 0.1), expect(0.5));
        // Between grains: white; above the wall: ice; the wall itself.
        assert_eq!(pixel(0.2, 0.22), WHITE);
        assert_eq!(pixel(0.2, 0.31), ICE);
        assert_eq!(pixel(0.2, 0.3), WALL);
    }
}
