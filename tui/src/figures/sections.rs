//! Cross-section figures (Figs 6, 9, 10, 11; `esker render`): grains as discs in an
//! orthographic x-z projection, a colour bar, the ice wall, and optionally arrows of a
//! vector field over a cell field of the fluid grid.

mod draw;
mod elements;

// `draw_sections` keeps its path `figures::draw_sections`, though only the tests draw on
// a backend of their own so far.
#[allow(unused_imports)]
pub use draw::draw_sections;
pub use draw::sections_png;
pub use elements::{drawn_arrow, visible_grains};
pub use esker_analysis::fluid_grid::SliceCell;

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
}
