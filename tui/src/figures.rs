//! PNG figures without system fonts (plotters' bitmap backend with an embedded DejaVu
//! font): x-y charts (the sweep's W_max(N) with its fit, Fig 7; time series per run,
//! Fig 5; `esker plot`, Fig 12 with `--profile`) and, in [`sections`], channel
//! cross-sections with grains as discs, arrows and a fluid field (Figs 6, 9, 10, 11;
//! `esker render`).
//!
//! Every chart's legend sits in a strip below the plot, so it never covers data; axis
//! labels carry the unit (`esker_analysis::units::axis_label`).

use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{self, HPos, VPos};
use plotters::style::FontStyle;

pub mod sections;
pub use sections::*;

static FONT: &[u8] = include_bytes!("../../plugins/continuum-channel/assets/DejaVuSansMono.ttf");
pub(crate) const FAMILY: &str = "esker-sans";

pub(crate) fn register_font() -> Result<()> {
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

pub(crate) type DrawResult<T> = std::result::Result<T, anyhow::Error>;

pub(crate) fn draw_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> anyhow::Error + '_ {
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
    chart_scaled(path, title, x_label, y_label, series, y_from_zero, false)
}

/// Two significant digits, as short as they read (`0.032`, `3.2`, `4.5e-7`).
fn two_digits(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let e = v.abs().log10().floor();
    round_number((v / 10f64.powf(e) * 10.0).round() / 10.0 * 10f64.powf(e))
}

/// [`chart`], with a logarithmic y axis when `log_y` is set: each series keeps its
/// points with y > 0, the ticks are labelled with the values (two significant digits)
/// and the y label says `(log scale)`.
pub fn chart_scaled(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series], y_from_zero: bool, log_y: bool) -> Result<()> {
    if log_y {
        let logs: Vec<Series> = series
            .iter()
            .map(|s| Series {
                label: s.label.clone(),
                points: s.points.iter().filter(|p| p.1 > 0.0 && p.1.is_finite()).map(|p| (p.0, p.1.log10())).collect(),
                style: s.style,
            })
            .collect();
        return draw_chart(path, title, x_label, &format!("{y_label} (log scale)"), &logs, false, Some(&|v| two_digits(10f64.powf(v))));
    }
    draw_chart(path, title, x_label, y_label, series, y_from_zero, None)
}

/// Draws the chart; `y_ticks`, when given, labels the y ticks (a logarithmic axis: the
/// points' y are log10 of the values).
fn draw_chart(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series], y_from_zero: bool, y_ticks: Option<&dyn Fn(f64) -> String>) -> Result<()> {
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
    let yf = move |v: &f64| match y_ticks {
        Some(f) => f(*v),
        None => tick_label(*v, ylo, yhi),
    };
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
    fn log_ticks_have_two_significant_digits() {
        assert_eq!([0.0316227766, 3.16227766, 1e-2, 4.47e-7, 100.0].map(two_digits), ["0.032", "3.2", "0.01", "4.5e-7", "100"]);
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
}
