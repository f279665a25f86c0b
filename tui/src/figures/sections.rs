//! Cross-section figures (Figs 6, 9, 10, 11; `esker render`): grains as discs in an
//! orthographic x-z projection, a colour bar, the ice wall, and optionally arrows of a
//! vector field over a cell field of the fluid grid.

use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::element::{Drawable, PointCollection};
use plotters::prelude::*;
use plotters::style::text_anchor::{self, HPos, VPos};
use plotters_backend::{BackendColor, DrawingErrorKind};

pub use esker_analysis::fluid_grid::SliceCell;

use super::{draw_err, nice_ticks, register_font, tick_label, viridis, DrawResult, FAMILY};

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
    /// Arrows, one per grain (empty: none): the (x, z) components of a vector in the
    /// field's unit, drawn from the grain's centre `Sections::arrows` metres per unit,
    /// for the grains that can be seen ([`visible_grains`]) and whose vector is not zero.
    pub arrows: Vec<[f64; 2]>,
    /// A cell field drawn under the grains (e.g. the pore pressure of the fluid grid,
    /// averaged along y); empty: none. With one, the colour bar is this field's and the
    /// grains are drawn as outlines.
    pub background: Vec<SliceCell>,
}

/// How the panels' arrows are scaled, and the legend arrow drawn above each panel.
#[derive(Debug, Clone, PartialEq)]
pub struct ArrowScale {
    /// Arrow length, m of the figure per unit of the field (e.g. m/N).
    pub metres_per_unit: f64,
    /// The legend arrow's value, in the field's unit.
    pub legend_value: f64,
    /// The legend's text after the arrow, e.g. `0.05 N (fluid_force)`.
    pub legend: String,
}

/// A number as short as it reads: `0.05`, `2`, `20`, `5e-7` (the digits a round value
/// of 1, 2 or 5 × 10^k needs).
pub fn round_number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let e = v.abs().log10().floor() as i32;
    if (-4..=5).contains(&e) {
        // Enough decimals for the leading digit and one more if it is not round.
        let d = (-e).max(0) as usize;
        let s = format!("{v:.d$}");
        if (s.parse::<f64>().unwrap_or(v) - v).abs() <= 1e-9 * v.abs() {
            return s;
        }
        let d = d + 1;
        return format!("{v:.d$}");
    }
    let m = v / 10f64.powi(e);
    format!("{}e{e}", (m * 100.0).round() / 100.0)
}

impl ArrowScale {
    /// The scale that draws a vector of length `typical` (e.g. the 95th percentile of
    /// the arrows' lengths) `length` metres long, with a legend arrow of a round value
    /// (1, 2 or 5 × 10^k) near `typical`; `unit` and `name` go into the legend.
    pub fn fit(typical: f64, length: f64, unit: &str, name: &str) -> Self {
        let typical = if typical.is_finite() && typical > 0.0 { typical } else { 1.0 };
        let mag = 10f64.powf(typical.log10().floor());
        let legend_value = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).rev().find(|v| *v <= typical).unwrap_or(mag);
        Self::new(length / typical, legend_value, unit, name)
    }

    /// A given scale (m per unit) with a legend arrow of `legend_value`.
    pub fn new(metres_per_unit: f64, legend_value: f64, unit: &str, name: &str) -> Self {
        let v = round_number(legend_value);
        let unit = if unit.is_empty() || unit == "1" { String::new() } else { format!(" {unit}") };
        Self { metres_per_unit, legend_value, legend: format!("{v}{unit} ({name})") }
    }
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
    /// Panels per row (1: stacked top to bottom); panel k is in row k / columns, column
    /// k % columns.
    pub columns: usize,
    /// The scale of the panels' arrows (needed when a panel has some).
    pub arrows: Option<ArrowScale>,
    /// Factor from the values to the colour bar's tick labels (1; 1e-3 for a bar in kPa
    /// of values in Pa, with `quantity` saying kPa).
    pub bar_factor: f64,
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
    /// Whether the colour bar is a background field's (some panel has one): then the
    /// grains are drawn as outlines.
    pub fn has_background(&self) -> bool {
        self.panels.iter().any(|p| !p.background.is_empty())
    }

    /// The colour map's end values: `range`, else the smallest and largest of the
    /// background fields (when there are some) or of the grains' values.
    pub fn value_range(&self) -> (f64, f64) {
        let (lo, hi) = self.range.unwrap_or_else(|| {
            let values: Box<dyn Iterator<Item = f64>> = if self.has_background() {
                Box::new(self.panels.iter().flat_map(|p| p.background.iter().map(|c| c.value)))
            } else {
                Box::new(self.panels.iter().flat_map(|p| p.value.iter().copied()))
            };
            values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)))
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

    /// Panels per row, at least 1 and at most the number of panels.
    fn cols(&self) -> usize {
        self.columns.clamp(1, self.panels.len().max(1))
    }

    /// The image size and each panel's layout: panels in rows of [`Sections::columns`],
    /// on common axes, the colour bar right of the last column.
    pub fn layout(&self) -> ((u32, u32), Vec<PanelLayout>) {
        let cols = self.cols() as u32;
        let width = self.width.max(cols * (SEC_LEFT + SEC_RIGHT + 100) + SEC_BAR);
        let ((x0, x1), (z0, z1)) = self.data_ranges();
        let plot_w = (width - SEC_BAR) / cols - SEC_LEFT - SEC_RIGHT;
        // Equal scales; a tall scene is capped at twice the plot's width and widened.
        let ideal_h = plot_w as f64 * (z1 - z0) / (x1 - x0);
        let plot_h = ideal_h.clamp(60.0, 2.0 * plot_w as f64).round() as u32;
        let s = (plot_w as f64 / (x1 - x0)).min(plot_h as f64 / (z1 - z0));
        let (xc, half_x) = (0.5 * (x0 + x1), 0.5 * plot_w as f64 / s);
        let x = (xc - half_x, xc + half_x);
        let z = (z0, z0 + plot_h as f64 / s);
        let panel_h = SEC_TOP + plot_h + SEC_BOTTOM;
        let panel_w = SEC_LEFT + plot_w + SEC_RIGHT;
        let layouts = (0..self.panels.len() as u32)
            .map(|k| {
                let (row, col) = (k / cols, k % cols);
                let (left, top) = ((col * panel_w + SEC_LEFT) as i32, (row * panel_h + SEC_TOP) as i32);
                PanelLayout { pixels: (left, top, left + plot_w as i32, top + plot_h as i32), x, z }
            })
            .collect();
        let rows = (self.panels.len().max(1) as u32).div_ceil(cols);
        ((width, panel_h * rows), layouts)
    }

    /// Where the colour bar lies: left, top, right, bottom, px (right and bottom
    /// exclusive), right of the plots, from the first row's top.
    pub fn colour_bar(&self) -> (i32, i32, i32, i32) {
        let ((_, height), layouts) = self.layout();
        let first = layouts.first().copied().unwrap_or(PanelLayout { pixels: (SEC_LEFT as i32, SEC_TOP as i32, SEC_LEFT as i32 + 100, SEC_TOP as i32 + 60), x: (0.0, 1.0), z: (0.0, 1.0) });
        let right = layouts.iter().map(|l| l.pixels.2).max().unwrap_or(first.pixels.2);
        // As tall as the plots from the first row's top to the last row's bottom, at
        // most 400 px (and at least 60, within the image).
        let (t, b) = (first.pixels.1, layouts.iter().map(|l| l.pixels.3).max().unwrap_or(first.pixels.3));
        let bar_h = (b - t).clamp(60, 400).min(height as i32 - t - 10);
        let x0 = right + SEC_RIGHT as i32 + 10;
        (x0, t, x0 + 22, t + bar_h)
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
            let mut any = false;
            for (j, i0, i1, dy) in disc_rows(cx, cy, rad, self.clip) {
                any = true;
                for i in i0..=i1 {
                    let dx = i as f64 + 0.5 - cx;
                    let c = if dx * dx + dy * dy > rim { dark } else { col };
                    backend.draw_pixel((i, j), BackendColor { alpha: 1.0, rgb: (c.0, c.1, c.2) })?;
                }
            }
            if !any && (cx as i32) >= l && (cx as i32) < r && (cy as i32) >= t && (cy as i32) < b {
                backend.draw_pixel((cx as i32, cy as i32), BackendColor { alpha: 1.0, rgb: (col.0, col.1, col.2) })?;
            }
        }
        Ok(())
    }
}

/// The pixel rows of a disc (centre and radius in px) inside `clip`: (row, first and
/// last column, the row's centre's offset from the disc's centre). A pixel belongs to
/// the disc when its centre does.
fn disc_rows(cx: f64, cy: f64, rad: f64, (l, t, r, b): (i32, i32, i32, i32)) -> impl Iterator<Item = (i32, i32, i32, f64)> {
    let j0 = ((cy - rad - 0.5).ceil() as i32).max(t);
    let j1 = ((cy + rad - 0.5).floor() as i32).min(b - 1);
    (j0..=j1).filter_map(move |j| {
        let dy = j as f64 + 0.5 - cy;
        let half = (rad * rad - dy * dy).max(0.0).sqrt();
        let i0 = ((cx - half - 0.5).ceil() as i32).max(l);
        let i1 = ((cx + half - 0.5).floor() as i32).min(r - 1);
        (i0 <= i1).then_some((j, i0, i1, dy))
    })
}

/// A panel's grains back to front (the largest y first: the viewer looks along +y).
fn back_to_front(p: &GrainPanel) -> Vec<usize> {
    let mut order: Vec<usize> = (0..p.centres.len()).collect();
    order.sort_by(|&i, &j| p.centres[j][1].total_cmp(&p.centres[i][1]));
    order
}

/// Which grains of a panel can be seen in its layout: those whose centre pixel no
/// nearer grain covers, with the discs drawn back to front as [`draw_sections`] draws
/// them (a grain outside the plot cannot be seen). The arrows are drawn for these only,
/// so that each arrow sits on the grain one sees.
pub fn visible_grains(p: &GrainPanel, lay: &PanelLayout) -> Vec<bool> {
    let (l, t, r, b) = lay.pixels;
    let w = (r - l).max(0) as usize;
    let owner = owners(p, lay);
    (0..p.centres.len())
        .map(|i| {
            let (cx, cy) = lay.pixel_of(p.centres[i][0], p.centres[i][2]);
            let (ci, cj) = (cx.floor() as i32, cy.floor() as i32);
            ci >= l && ci < r && cj >= t && cj < b && owner[(cj - t) as usize * w + (ci - l) as usize] == i
        })
        .collect()
}

/// The grain each pixel of a panel's plot shows (row after row from the plot's top
/// left; `usize::MAX` where there is none), the discs drawn back to front.
fn owners(p: &GrainPanel, lay: &PanelLayout) -> Vec<usize> {
    let (l, t, r, b) = lay.pixels;
    let w = (r - l).max(0) as usize;
    let mut owner = vec![usize::MAX; w * (b - t).max(0) as usize];
    let s = lay.scale();
    for i in back_to_front(p) {
        let (cx, cy) = lay.pixel_of(p.centres[i][0], p.centres[i][2]);
        let mut any = false;
        for (j, i0, i1, _) in disc_rows(cx, cy, (p.radius[i] * s).max(0.5), lay.pixels) {
            any = true;
            let row = (j - t) as usize * w;
            owner[row + (i0 - l) as usize..=row + (i1 - l) as usize].fill(i);
        }
        let (ci, cj) = (cx.floor() as i32, cy.floor() as i32);
        if !any && ci >= l && ci < r && cj >= t && cj < b {
            owner[(cj - t) as usize * w + (ci - l) as usize] = i;
        }
    }
    owner
}

/// The outlines of what one sees of the grains: the pixels of a grain next to a pixel
/// of another grain or of none, so that a field under the grains shows through them and
/// a grain hidden behind nearer ones leaves no line over them.
struct Outlines {
    owner: Vec<usize>,
    clip: (i32, i32, i32, i32),
}

impl<'a> PointCollection<'a, (i32, i32)> for &'a Outlines {
    type Point = &'a (i32, i32);
    type IntoIter = std::iter::Empty<&'a (i32, i32)>;
    fn point_iter(self) -> Self::IntoIter {
        std::iter::empty()
    }
}

impl<DB: DrawingBackend> Drawable<DB> for Outlines {
    fn draw<I: Iterator<Item = (i32, i32)>>(&self, _: I, backend: &mut DB, _: (u32, u32)) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        let (l, t, r, b) = self.clip;
        let (w, h) = ((r - l).max(0) as usize, (b - t).max(0) as usize);
        let rgb = (OUTLINE.0, OUTLINE.1, OUTLINE.2);
        for j in 0..h {
            for i in 0..w {
                let o = self.owner[j * w + i];
                if o == usize::MAX {
                    continue;
                }
                let differs = |di: isize, dj: isize| {
                    let (x, y) = (i as isize + di, j as isize + dj);
                    x < 0 || y < 0 || x >= w as isize || y >= h as isize || self.owner[y as usize * w + x as usize] != o
                };
                if differs(-1, 0) || differs(1, 0) || differs(0, -1) || differs(0, 1) {
                    backend.draw_pixel((l + i as i32, t + j as i32), BackendColor { alpha: 1.0, rgb })?;
                }
            }
        }
        Ok(())
    }
}

/// Arrows drawn pixel by pixel, clipped to the plot: (start x, start y, end x, end y)
/// in px. Every arrow first gets a white halo, then all are drawn black, so that they
/// read over any colour.
struct ArrowSet {
    arrows: Vec<(f64, f64, f64, f64)>,
    clip: (i32, i32, i32, i32),
}

impl ArrowSet {
    /// The segments of an arrow: its shaft and the two strokes of its head.
    fn segments(&(x0, y0, x1, y1): &(f64, f64, f64, f64)) -> Vec<(f64, f64, f64, f64)> {
        let (dx, dy) = (x1 - x0, y1 - y0);
        let len = (dx * dx + dy * dy).sqrt();
        if len < 1e-9 {
            return vec![(x0, y0, x0, y0)];
        }
        let head = (0.35 * len).clamp(1.5, 7.0);
        let (ux, uy) = (dx / len, dy / len);
        let (c, s) = (0.906, 0.423); // cos, sin of 25°
        let back = |sign: f64| (x1 - head * (ux * c - sign * uy * s), y1 - head * (uy * c + sign * ux * s));
        let (a, b) = (back(1.0), back(-1.0));
        vec![(x0, y0, x1, y1), (x1, y1, a.0, a.1), (x1, y1, b.0, b.1)]
    }

    /// The pixels of a segment (steps of half a pixel).
    fn pixels((x0, y0, x1, y1): (f64, f64, f64, f64)) -> impl Iterator<Item = (i32, i32)> {
        let n = (2.0 * (x1 - x0).abs().max((y1 - y0).abs())).ceil().max(1.0) as usize;
        (0..=n).map(move |k| {
            let f = k as f64 / n as f64;
            ((x0 + f * (x1 - x0)).floor() as i32, (y0 + f * (y1 - y0)).floor() as i32)
        })
    }
}

impl<'a> PointCollection<'a, (i32, i32)> for &'a ArrowSet {
    type Point = &'a (i32, i32);
    type IntoIter = std::iter::Empty<&'a (i32, i32)>;
    fn point_iter(self) -> Self::IntoIter {
        std::iter::empty()
    }
}

impl<DB: DrawingBackend> Drawable<DB> for ArrowSet {
    fn draw<I: Iterator<Item = (i32, i32)>>(&self, _: I, backend: &mut DB, _: (u32, u32)) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        let (l, t, r, b) = self.clip;
        let inside = |(i, j): (i32, i32)| i >= l && i < r && j >= t && j < b;
        let segments: Vec<_> = self.arrows.iter().flat_map(ArrowSet::segments).collect();
        for (halo, rgb) in [(true, (255, 255, 255)), (false, (0, 0, 0))] {
            for &seg in &segments {
                for (i, j) in ArrowSet::pixels(seg) {
                    let around: &[(i32, i32)] = if halo { &[(-1, 0), (1, 0), (0, -1), (0, 1)] } else { &[(0, 0)] };
                    for &(di, dj) in around {
                        if inside((i + di, j + dj)) {
                            backend.draw_pixel((i + di, j + dj), BackendColor { alpha: 1.0, rgb })?;
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

/// Whether a grain's vector gets an arrow: finite and not zero.
pub fn drawn_arrow(v: [f64; 2]) -> bool {
    v[0].is_finite() && v[1].is_finite() && (v[0] != 0.0 || v[1] != 0.0)
}

/// An arrow of the legend: from (x, y) `len` px to the right, unclipped.
fn legend_arrow(x: i32, y: i32, len: f64) -> ArrowSet {
    ArrowSet { arrows: vec![(x as f64 + 0.5, y as f64 + 0.5, x as f64 + 0.5 + len, y as f64 + 0.5)], clip: (i32::MIN, i32::MIN, i32::MAX, i32::MAX) }
}

const ICE: RGBColor = RGBColor(214, 232, 248);
const WALL: RGBColor = RGBColor(20, 60, 150);
/// The grains' outline over a background field.
const OUTLINE: RGBColor = RGBColor(70, 70, 70);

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
    let ((width, _), layouts) = fig.layout();
    let (vlo, vhi) = fig.value_range();
    let colour = |v: f64| viridis((v - vlo) / (vhi - vlo));
    let outline = fig.has_background();
    let many = fig.cols() > 1;
    for (p, lay) in fig.panels.iter().zip(&layouts) {
        let (l, t, r, b) = lay.pixels;
        let panel_w = (r - l) as u32 + SEC_LEFT + SEC_RIGHT;
        let area = root.clone().shrink((l - SEC_LEFT as i32, t - SEC_TOP as i32), (panel_w, (b - t) as u32 + SEC_TOP + SEC_BOTTOM));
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
            .x_labels(((r - l) / 60).clamp(3, 10) as usize)
            .x_desc("x [m]")
            .y_desc("z [m]")
            .x_label_formatter(&xf)
            .y_label_formatter(&zf)
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 16))
            .draw()
            .map_err(err)?;
        let title_size = if many { 14 } else { 18 };
        area.draw_text(&p.title, &(FAMILY, title_size).into_font().color(&BLACK), (SEC_LEFT as i32, 8)).map_err(err)?;
        let wall_px = p.wall.filter(|w| w.is_finite()).map(|w| lay.pixel_of(lay.x.0, w).1);
        if let Some(wy) = wall_px {
            let wy = (wy.round() as i32).clamp(t, b);
            root.draw(&Rectangle::new([(l, t), (r, wy)], ICE.filled())).map_err(err)?;
        }
        // The background field: each cell a rectangle, clipped to the plot.
        for cell in &p.background {
            let (ax, ay) = lay.pixel_of(cell.x.0, cell.z.1);
            let (bx, by) = lay.pixel_of(cell.x.1, cell.z.0);
            let (x0, x1) = ((ax.round() as i32).max(l), (bx.round() as i32).min(r));
            let (y0, y1) = ((ay.round() as i32).max(t), (by.round() as i32).min(b));
            if x0 < x1 && y0 < y1 {
                root.draw(&Rectangle::new([(x0, y0), (x1, y1)], colour(cell.value).filled())).map_err(err)?;
            }
        }
        let order = back_to_front(p);
        let s = lay.scale();
        let smallest = p.radius.iter().copied().filter(|r| r.is_finite()).fold(f64::INFINITY, f64::min) * s;
        if outline {
            root.draw(&Outlines { owner: owners(p, lay), clip: lay.pixels }).map_err(err)?;
        } else {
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
        }
        if let (Some(scale), false) = (&fig.arrows, p.arrows.is_empty()) {
            let k = scale.metres_per_unit * s;
            let seen = visible_grains(p, lay);
            let arrows = ArrowSet {
                arrows: (0..p.centres.len().min(p.arrows.len()))
                    .filter(|&i| seen[i] && drawn_arrow(p.arrows[i]))
                    .map(|i| {
                        let (px, py) = lay.pixel_of(p.centres[i][0], p.centres[i][2]);
                        (px, py, px + k * p.arrows[i][0], py - k * p.arrows[i][1])
                    })
                    .collect(),
                clip: lay.pixels,
            };
            root.draw(&arrows).map_err(err)?;
            // The legend arrow, in the strip above the plot at its right end: never over data.
            let font = (FAMILY, 14).into_font().color(&BLACK);
            let text_w = (scale.legend.chars().count() as f64 * 8.4).ceil() as i32;
            let len = scale.legend_value * k;
            let y = t - SEC_TOP as i32 / 2;
            let x = r - text_w - 8 - len.ceil() as i32;
            root.draw(&legend_arrow(x, y, len)).map_err(err)?;
            root.draw_text(&scale.legend, &font.pos(text_anchor::Pos::new(HPos::Left, VPos::Center)), (r - text_w, y)).map_err(err)?;
        }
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
    // The colour bar: right of the plots (`Sections::colour_bar`), ticks on its right
    // and the quantity along it.
    if !layouts.is_empty() {
        let (x0, bar_top, x1, bar_bottom) = fig.colour_bar();
        let bar_h = bar_bottom - bar_top;
        for j in 0..bar_h {
            let v = vhi - (j as f64 + 0.5) / bar_h as f64 * (vhi - vlo);
            root.draw(&Rectangle::new([(x0, bar_top + j), (x1, bar_top + j + 1)], colour(v).filled())).map_err(err)?;
        }
        root.draw(&Rectangle::new([(x0, bar_top), (x1, bar_top + bar_h)], BLACK.stroke_width(1))).map_err(err)?;
        let font = (FAMILY, 13).into_font().color(&BLACK);
        let f = if fig.bar_factor.is_finite() && fig.bar_factor > 0.0 { fig.bar_factor } else { 1.0 };
        let (slo, shi) = (vlo * f, vhi * f);
        for v in nice_ticks(slo, shi, 8) {
            let y = bar_top + ((shi - v) / (shi - slo) * bar_h as f64).round() as i32;
            root.draw(&PathElement::new(vec![(x1, y), (x1 + 5, y)], BLACK)).map_err(err)?;
            let style = font.pos(text_anchor::Pos::new(HPos::Left, VPos::Center));
            root.draw_text(&tick_label(v, slo, shi), &style, (x1 + 8, y)).map_err(err)?;
        }
        let label = (FAMILY, 15).into_font().color(&BLACK).transform(FontTransform::Rotate90);
        let lx = (width as i32 - 10).min(x1 + 85);
        root.draw_text(&fig.quantity, &label.pos(text_anchor::Pos::new(HPos::Center, VPos::Center)), (lx, bar_top + bar_h / 2))
            .map_err(err)?;
    }
    Ok(layouts)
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
    fn legend_arrows_have_round_values() {
        assert_eq!([0.05, 2.0, 20.0, 5e-7, 1.5, 2e6].map(round_number), ["0.05", "2", "20", "5e-7", "1.5", "2e6"]);
        let a = ArrowScale::fit(0.073, 0.03, "N", "fluid_force");
        assert_eq!((a.legend_value, a.legend.as_str()), (0.05, "0.05 N (fluid_force)"));
        assert!((a.metres_per_unit - 0.03 / 0.073).abs() < 1e-15);
        assert_eq!(ArrowScale::fit(3.0, 1.0, "", "v").legend, "2 (v)");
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
                arrows: Vec::new(),
                background: Vec::new(),
            }],
            quantity: "vertical_displacement [m]".into(),
            range: None,
            width: 900,
            columns: 1,
            arrows: None,
            bar_factor: 1.0,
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
