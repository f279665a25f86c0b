//! The time-series panels: the history of an observable against simulated time, drawn
//! as a braille line over the full run, with faint vertical lines at the stage
//! boundaries and, where the current stage has a steady-state test that watches the
//! observable, its band.
//!
//! The band ([`SteadyBand`], from [`steady_band`]) spans the test's window back from
//! the latest sample (not before the stage began) and is as tall as the tolerance,
//! centred on the middle of the values seen in the window; it is green once the test
//! holds (the window is full and the range is within the tolerance), yellow before, and
//! the panel's bottom title gives the range against the tolerance.
//!
//! The first panel shows `mean_displacement`; the second `channel_width`, or, in a scene
//! without it, the observable [`RunView::extra_column`] picks (`o` cycles it). Long
//! histories are cut down to the panel's width by min/max [`decimate`], which keeps the
//! spikes a plain subsampling would drop.

use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style, Stylize};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Paragraph, Wrap};
use ratatui::Frame;

use super::super::app::{RunView, DISPLACEMENT, WIDTH};
use super::fmt_num;

/// Min/max decimation of a time series into at most `2 * bins` points (keeps spikes).
pub fn decimate(xs: &[f64], ys: &[f64], bins: usize) -> Vec<(f64, f64)> {
    let n = xs.len().min(ys.len());
    let pts = (0..n).filter(|&k| xs[k].is_finite() && ys[k].is_finite());
    if n <= 2 * bins.max(1) {
        return pts.map(|k| (xs[k], ys[k])).collect();
    }
    let per = n.div_ceil(bins.max(1));
    let mut out = Vec::with_capacity(2 * bins + 2);
    for chunk in (0..n).collect::<Vec<_>>().chunks(per) {
        let mut lo: Option<usize> = None;
        let mut hi: Option<usize> = None;
        for &k in chunk {
            if !(xs[k].is_finite() && ys[k].is_finite()) {
                continue;
            }
            if lo.is_none_or(|l| ys[k] < ys[l]) {
                lo = Some(k);
            }
            if hi.is_none_or(|h| ys[k] > ys[h]) {
                hi = Some(k);
            }
        }
        match (lo, hi) {
            (Some(a), Some(b)) if a == b => out.push((xs[a], ys[a])),
            (Some(a), Some(b)) => {
                let (p, q) = if a < b { (a, b) } else { (b, a) };
                out.push((xs[p], ys[p]));
                out.push((xs[q], ys[q]));
            }
            _ => {}
        }
    }
    out
}

/// The steady-state test of the current stage for one observable, as drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct SteadyBand {
    /// Band start and end time, s.
    pub t: [f64; 2],
    /// Band bottom and top (centre of the window's range ± tolerance / 2).
    pub v: [f64; 2],
    /// Range (max − min) over the window so far.
    pub range: f64,
    /// Tolerance.
    pub tol: f64,
    /// Whether the test holds (the window is full and the range is within tolerance).
    pub holds: bool,
}

/// The band of the current stage's steady test on column `col`, if the test watches it.
pub fn steady_band(run: &RunView, col: usize) -> Option<SteadyBand> {
    let info = run.info.as_ref()?;
    let name = &info.observables.get(col)?.name;
    let (si, _, t0) = run.stage.as_ref()?;
    let ss = info.stages.get(*si)?.steady.as_ref()?;
    let tol = ss.tolerances.iter().find(|(n, _)| n == name)?.1;
    let t = *run.times.last()?;
    let from = (t - ss.window).max(*t0);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in (0..run.times.len()).rev() {
        if run.stage_of[k] != *si || run.times[k] < from - 1e-12 {
            break;
        }
        let v = run.columns[col][k];
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !lo.is_finite() {
        return None;
    }
    let mid = 0.5 * (lo + hi);
    let range = hi - lo;
    let holds = t - t0 >= ss.min_time.max(ss.window) - 1e-12 && range <= tol;
    Some(SteadyBand { t: [from, t], v: [mid - 0.5 * tol, mid + 0.5 * tol], range, tol, holds })
}

pub(super) fn draw_series_pair(f: &mut Frame, area: Rect, run: &RunView) {
    let [a, b] = Layout::vertical([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(area);
    draw_series(f, a, run, run.column(DISPLACEMENT), None, DISPLACEMENT);
    match run.column(WIDTH) {
        Some(c) => draw_series(f, b, run, Some(c), None, WIDTH),
        None => draw_series(f, b, run, run.extra_column(), Some(format!("{WIDTH}: not in this scene")), WIDTH),
    }
}

pub(super) fn axis_bounds(lo: f64, hi: f64) -> [f64; 2] {
    if !(lo.is_finite() && hi.is_finite()) {
        return [0.0, 1.0];
    }
    if hi - lo <= 1e-300_f64.max(1e-12 * hi.abs().max(lo.abs())) {
        let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        return [lo - d, hi + d];
    }
    let pad = 0.05 * (hi - lo);
    [lo - pad, hi + pad]
}

/// Draws the time series of column `col` with the steady band; `missing` replaces the
/// title's first part when the wanted observable is absent (the panel then shows `col`).
fn draw_series(f: &mut Frame, area: Rect, run: &RunView, col: Option<usize>, missing: Option<String>, wanted: &str) {
    let info = run.info.as_ref();
    let obs = col.and_then(|c| info.and_then(|i| i.observables.get(c)));
    let mut block = Block::bordered();
    match (&missing, obs) {
        (Some(m), o) => {
            block = block.title(Span::styled(format!(" {m} "), Style::new().fg(Color::Yellow)));
            if let Some(o) = o {
                block = block.title_bottom(Line::from(format!(" {} ({}) [o] ", o.name, o.unit)).left_aligned());
            }
        }
        (None, Some(o)) => block = block.title(Span::styled(format!(" {} ({}) ", o.name, o.unit), Style::new().bold())),
        (None, None) => block = block.title(format!(" {wanted} ")),
    }
    let band = col.and_then(|c| steady_band(run, c));
    if let Some(b) = &band {
        let (text, color) = if b.holds {
            (format!(" steady ✓ {}≤{} ", fmt_num(b.range), fmt_num(b.tol)), Color::Green)
        } else {
            (format!(" steady … {}/{} ", fmt_num(b.range), fmt_num(b.tol)), Color::Yellow)
        };
        block = block.title_bottom(Line::from(Span::styled(text, Style::new().fg(color))).right_aligned());
    }
    let Some(c) = col.filter(|c| run.columns.get(*c).is_some_and(|v| !v.is_empty())) else {
        let text = if info.is_none() { "waiting for the run to start…" } else { "no samples yet" };
        f.render_widget(Paragraph::new(text).fg(Color::DarkGray).block(block), area);
        return;
    };
    if !run.columns[c].iter().any(|v| v.is_finite()) {
        let text = "no finite values yet (the module is not active in this stage)";
        f.render_widget(Paragraph::new(text).wrap(Wrap { trim: true }).fg(Color::DarkGray).block(block), area);
        return;
    }
    let inner_w = area.width.saturating_sub(12).max(4) as usize;
    let data = decimate(&run.times, &run.columns[c], inner_w);
    let t0 = run.times.first().copied().unwrap_or(0.0);
    let t1 = run.times.last().copied().unwrap_or(1.0).max(t0 + 1e-12);
    let (mut lo, mut hi) = data.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p.1), h.max(p.1)));
    let band_pts: Vec<(f64, f64)> = match &band {
        Some(b) => {
            lo = lo.min(b.v[0]);
            hi = hi.max(b.v[1]);
            vec![(b.t[0], b.v[0]), (b.t[1], b.v[0]), (b.t[1], b.v[1]), (b.t[0], b.v[1]), (b.t[0], b.v[0])]
        }
        None => Vec::new(),
    };
    let yb = axis_bounds(lo, hi);
    // Stage boundaries as faint vertical lines.
    let mut seps: Vec<Vec<(f64, f64)>> = Vec::new();
    for k in 1..run.stage_of.len() {
        if run.stage_of[k] != run.stage_of[k - 1] {
            seps.push(vec![(run.times[k], yb[0]), (run.times[k], yb[1])]);
        }
    }
    let mut sets: Vec<Dataset> = seps
        .iter()
        .map(|s| Dataset::default().data(s).graph_type(GraphType::Line).marker(Marker::Braille).style(Style::new().fg(Color::DarkGray)))
        .collect();
    if !band_pts.is_empty() {
        let color = if band.as_ref().is_some_and(|b| b.holds) { Color::Green } else { Color::Yellow };
        sets.push(Dataset::default().data(&band_pts).graph_type(GraphType::Line).marker(Marker::Braille).style(Style::new().fg(color)));
    }
    sets.push(Dataset::default().data(&data).graph_type(GraphType::Line).marker(Marker::Braille).style(Style::new().fg(Color::Cyan)));
    let xlabels = vec![Span::raw(fmt_num(t0)), Span::raw(format!("t {} s", fmt_num(t1)))];
    let ylabels = vec![Span::raw(fmt_num(yb[0])), Span::raw(fmt_num(yb[1]))];
    let chart = Chart::new(sets)
        .block(block)
        .x_axis(Axis::default().bounds([t0, t1]).labels(xlabels).style(Style::new().fg(Color::DarkGray)))
        .y_axis(Axis::default().bounds(yb).labels(ylabels).style(Style::new().fg(Color::DarkGray)))
        .legend_position(None);
    f.render_widget(chart, area);
}
