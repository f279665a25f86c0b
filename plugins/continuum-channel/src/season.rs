//! Space-time records of a run and the melt-season figure (issue 17, item 4): S(s, t) and
//! P_c(s, t) as space-time diagrams side by side for two closures, with the channel volume
//! and the sediment export against time.

use std::path::Path;

use plotters::prelude::*;

use crate::solver::ChannelSolver;

/// Profiles of one run at the sample times, on at most a given number of nodes (every k-th
/// node, the terminus always included), plus scalar series.
#[derive(Debug, Clone, Default)]
pub struct History {
    /// Name shown in the figure (e.g. the closure).
    pub name: String,
    /// The nodes kept (indices into the solver's grid).
    pub nodes: Vec<usize>,
    /// s of the nodes kept, m.
    pub s: Vec<f64>,
    /// Sample times of the scalar series, s.
    pub time: Vec<f64>,
    /// Times of the profile rows, s.
    pub profile_time: Vec<f64>,
    /// S at the nodes kept, one row per profile time, m².
    pub area: Vec<Vec<f64>>,
    /// P_c at the nodes kept, one row per profile time, Pa.
    pub pressure: Vec<Vec<f64>>,
    /// Channel volume Σ S V, m³, per sample.
    pub volume: Vec<f64>,
    /// Cumulative bedload exported at the terminus, m³ of solids, per sample.
    pub exported: Vec<f64>,
    /// Water discharge at the terminus, m³/s, per sample.
    pub terminus_discharge: Vec<f64>,
    /// Channel start (m), per sample.
    pub start: Vec<f64>,
}

impl History {
    /// An empty record keeping at most `max_nodes` (≥ 2) of the solver's nodes.
    pub fn new(name: &str, solver: &ChannelSolver, max_nodes: usize) -> History {
        let n = solver.coordinates().len();
        let stride = n.div_ceil(max_nodes.max(2) - 1).max(1);
        let mut nodes: Vec<usize> = (0..n).step_by(stride).collect();
        if *nodes.last().unwrap() != n - 1 {
            nodes.push(n - 1);
        }
        let s = nodes.iter().map(|&i| solver.coordinates()[i]).collect();
        History { name: name.to_string(), nodes, s, ..Default::default() }
    }

    /// Appends the solver's current profiles (S and P_c rows).
    pub fn record_profiles(&mut self, solver: &ChannelSolver) {
        self.profile_time.push(solver.time());
        self.area.push(self.nodes.iter().map(|&i| solver.area()[i]).collect());
        self.pressure.push(self.nodes.iter().map(|&i| solver.effective_pressure()[i]).collect());
    }

    /// Appends the solver's current scalars (volume, export, discharge, start).
    pub fn record(&mut self, solver: &ChannelSolver) {
        self.time.push(solver.time());
        self.volume.push(solver.channel_volume());
        self.exported.push(solver.budget().exported);
        self.terminus_discharge.push(*solver.discharge().last().unwrap_or(&0.0));
        self.start.push(solver.channel_start());
    }
}

/// Viridis-like colour for v in [0, 1].
fn colour(v: f64) -> RGBColor {
    const STOPS: [(f64, (f64, f64, f64)); 5] = [
        (0.0, (68.0, 1.0, 84.0)),
        (0.25, (59.0, 82.0, 139.0)),
        (0.5, (33.0, 145.0, 140.0)),
        (0.75, (94.0, 201.0, 98.0)),
        (1.0, (253.0, 231.0, 37.0)),
    ];
    let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
    let k = STOPS.iter().position(|(x, _)| *x >= v).unwrap_or(4).max(1);
    let (x0, c0) = STOPS[k - 1];
    let (x1, c1) = STOPS[k];
    let w = (v - x0) / (x1 - x0);
    let mix = |a: f64, b: f64| (a + w * (b - a)).round() as u8;
    RGBColor(mix(c0.0, c1.0), mix(c0.1, c1.1), mix(c0.2, c1.2))
}

/// One space-time panel: x time (d), y s (km), colour `value(row, col)` mapped through
/// `scale` to [0, 1]; with a colour bar labelled from `lo` to `hi` by `label`.
#[allow(clippy::too_many_arguments)]
fn space_time<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    h: &History,
    caption: &str,
    field: &[Vec<f64>],
    scale: &dyn Fn(f64) -> f64,
    lo: f64,
    hi: f64,
    label: &dyn Fn(f64) -> String,
) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| format!("cannot draw: {e}");
    let (plot, bar) = area.split_horizontally(area.dim_in_pixel().0.saturating_sub(110));
    let days: Vec<f64> = h.profile_time.iter().map(|t| t / 86400.0).collect();
    let (t0, t1) = (days.first().copied().unwrap_or(0.0), days.last().copied().unwrap_or(1.0).max(1e-9));
    let km: Vec<f64> = h.s.iter().map(|s| s / 1000.0).collect();
    let (s0, s1) = (km[0], *km.last().unwrap());
    let mut c = ChartBuilder::on(&plot)
        .caption(caption, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(t0..t1, s0..s1)
        .map_err(|e| err(&e))?;
    c.configure_mesh().disable_mesh().x_desc("t [d]").y_desc("s [km]").draw().map_err(|e| err(&e))?;
    let edges = |v: &[f64], k: usize| -> (f64, f64) {
        let a = if k == 0 { v[0] } else { 0.5 * (v[k - 1] + v[k]) };
        let b = if k + 1 == v.len() { v[k] } else { 0.5 * (v[k] + v[k + 1]) };
        (a, b)
    };
    let mut cells = Vec::with_capacity(days.len() * km.len());
    for (r, row) in field.iter().enumerate() {
        let (ta, tb) = edges(&days, r);
        for (j, &v) in row.iter().enumerate() {
            let (sa, sb) = edges(&km, j);
            cells.push(Rectangle::new([(ta, sa), (tb, sb)], colour(scale(v)).filled()));
        }
    }
    c.draw_series(cells).map_err(|e| err(&e))?;
    // Colour bar.
    let mut b = ChartBuilder::on(&bar)
        .margin_top(30)
        .margin_bottom(38)
        .margin_right(8)
        .y_label_area_size(72)
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)
        .map_err(|e| err(&e))?;
    b.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(5)
        .y_label_style(("sans-serif", 12))
        .y_label_formatter(&|y| label(lo + y * (hi - lo)))
        .draw()
        .map_err(|e| err(&e))?;
    b.draw_series((0..100).map(|k| {
        let y = k as f64 / 100.0;
        Rectangle::new([(0.0, y), (1.0, y + 0.01)], colour(y + 0.005).filled())
    }))
    .map_err(|e| err(&e))?;
    Ok(())
}

/// Writes the melt-season figure for two runs (PNG): S(s, t) (log colour scale, shared) and
/// P_c(s, t) (kPa, shared, saturating at ±100 kPa) at the profile times for each, then the channel volume and the cumulative sediment
/// export of both against time. `runs` holds one or two histories.
pub fn write_season_figure(path: &Path, runs: &[&History], title: &str) -> Result<(), String> {
    crate::output::register_font()?;
    let err = |e: &dyn std::fmt::Display| format!("cannot draw {}: {e}", path.display());
    if runs.is_empty() || runs.iter().any(|h| h.time.is_empty() || h.profile_time.len() < 2) {
        return Err(format!("cannot draw {}: no samples", path.display()));
    }
    let cols = runs.len();
    let root = BitMapBackend::new(path, (700 * cols as u32, 1200)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (head, body) = root.split_vertically(36);
    head.titled(title, ("sans-serif", 18)).map_err(|e| err(&e))?;
    let rows = body.split_evenly((3, 1));
    // Shared colour ranges.
    let all = |f: &dyn Fn(&History) -> &Vec<Vec<f64>>| -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for h in runs {
            for v in f(h).iter().flatten().filter(|v| v.is_finite()) {
                lo = lo.min(*v);
                hi = hi.max(*v);
            }
        }
        (lo, if hi > lo { hi } else { lo + 1.0 })
    };
    let (alo, ahi) = all(&|h| &h.area);
    let (alo, ahi) = (alo.max(1e-12).log10(), ahi.max(1e-12).log10().max(alo.max(1e-12).log10() + 1e-3));
    let (plo, phi) = all(&|h| &h.pressure);
    // P_c spans hundreds of kPa upstream and may reach MPa of overpressure; the closures act
    // within ~±40 kPa: the colour saturates at ±100 kPa.
    let plo = (plo / 1e3).max(-100.0);
    let phi = (phi / 1e3).min(100.0).max(plo + 1.0);
    let s_panels = rows[0].split_evenly((1, cols));
    let p_panels = rows[1].split_evenly((1, cols));
    for (k, h) in runs.iter().enumerate() {
        let ascale = |v: f64| (v.max(1e-12).log10() - alo) / (ahi - alo);
        space_time(&s_panels[k], h, &format!("{}: S(s, t) [m²]", h.name), &h.area, &ascale, alo, ahi, &|y| format!("{:.2e}", 10f64.powf(y)))?;
        let pscale = |v: f64| (v / 1e3 - plo) / (phi - plo);
        space_time(&p_panels[k], h, &format!("{}: P_c(s, t) [kPa, colour saturates at ±100]", h.name), &h.pressure, &pscale, plo, phi, &|y| format!("{y:.0}"))?;
    }
    // Bottom: volume and export against time, both runs.
    let bottom = rows[2].split_evenly((1, 2));
    let palette = [RGBColor(31, 119, 180), RGBColor(214, 39, 40)];
    for (panel, (what, pick)) in bottom.iter().zip([
        ("channel volume [m^3]", (|h: &History| h.volume.clone()) as fn(&History) -> Vec<f64>),
        ("sediment exported [m^3 of solids]", |h: &History| h.exported.clone()),
    ]) {
        let series: Vec<Vec<f64>> = runs.iter().map(|h| pick(h)).collect();
        let hi = series.iter().flatten().copied().fold(0.0f64, f64::max).max(1e-12) * 1.05;
        let t1 = runs.iter().map(|h| *h.time.last().unwrap() / 86400.0).fold(1e-9, f64::max);
        let mut c = ChartBuilder::on(panel)
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t1, 0.0..hi)
            .map_err(|e| err(&e))?;
        c.configure_mesh().x_desc("t [d]").y_desc(what).y_label_formatter(&|v| format!("{v:.3}")).draw().map_err(|e| err(&e))?;
        for (k, (h, v)) in runs.iter().zip(&series).enumerate() {
            let col = palette[k % 2];
            c.draw_series(LineSeries::new(h.time.iter().zip(v).map(|(t, y)| (t / 86400.0, *y)), col.stroke_width(2)))
                .map_err(|e| err(&e))?
                .label(h.name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        }
        c.configure_series_labels().position(SeriesLabelPosition::UpperLeft).background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
