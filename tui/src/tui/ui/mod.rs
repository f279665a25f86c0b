//! Drawing the [`App`] into any ratatui [`Frame`]: the scenario browser ([`browser`]),
//! the run screen (time series with the steady-state band, the x–z cross-section of the
//! grains, the profiles of continuum models, the status line) and the help overlay.
//!
//! Everything here is a pure function of the state, so tests draw into `TestBackend`.

use ratatui::layout::{Alignment, Constraint, Layout, Rect};
use ratatui::style::{Color, Style, Stylize};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Line as CLine, Points};
use ratatui::widgets::{Axis, Block, Borders, Chart, Clear, Dataset, GraphType, Paragraph, Wrap};
use ratatui::Frame;

use esker_core::model::{GrainView, ProfileView};
use esker_core::runner::RunStatus;

pub mod browser;

use super::app::{App, Phase, RunView, View, DISPLACEMENT, WIDTH};

/// Smallest size the screens are laid out for (the SSH default).
pub const MIN_SIZE: (u16, u16) = (80, 24);

/// Colours of the vertical-displacement scale, most downward first (256-colour palette,
/// which every terminal reached over SSH understands).
pub const DZ_PALETTE: [Color; 9] = [
    Color::Indexed(21),
    Color::Indexed(27),
    Color::Indexed(33),
    Color::Indexed(75),
    Color::Indexed(252),
    Color::Indexed(215),
    Color::Indexed(208),
    Color::Indexed(202),
    Color::Indexed(196),
];

/// Draws the whole UI.
pub fn draw(f: &mut Frame, app: &App) {
    let area = f.area();
    if area.width < 40 || area.height < 12 {
        let msg = format!("esker needs at least 40×12 (80×24 recommended); this terminal is {}×{}", area.width, area.height);
        f.render_widget(Paragraph::new(msg).wrap(Wrap { trim: true }), area);
        return;
    }
    match &app.run {
        Some(run) => draw_run(f, area, app, run),
        None => browser::draw_browser(f, area, app),
    }
    if app.help {
        draw_help(f, area, app.run.is_some());
    }
}

/// Formats a number compactly (4 significant digits, scientific outside 1e-3..1e5).
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if !v.is_finite() {
        format!("{v}")
    } else if (1e-3..1e5).contains(&v.abs()) {
        let digits = (3 - v.abs().log10().floor() as i32).clamp(0, 6) as usize;
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{v:.2e}")
    }
}

/// Formats wall seconds as `hh:mm:ss`.
pub fn fmt_duration(s: f64) -> String {
    if !s.is_finite() {
        return "--:--:--".into();
    }
    let s = s.max(0.0).round() as u64;
    format!("{:02}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

fn key(k: &str) -> Span<'_> {
    Span::styled(k, Style::new().fg(Color::Black).bg(Color::Gray))
}

fn hints<'a>(pairs: &[(&'a str, &'a str)]) -> Line<'a> {
    let mut spans = Vec::new();
    for (k, what) in pairs {
        spans.push(key(k));
        spans.push(Span::raw(format!(" {what}  ")));
    }
    Line::from(spans)
}

// ---------------------------------------------------------------------------------------
// Run screen

fn phase_badge(phase: &Phase) -> Span<'static> {
    let (text, bg) = match phase {
        Phase::Building => (" BUILDING ".to_string(), Color::Blue),
        Phase::Running => (" RUNNING ".to_string(), Color::Green),
        Phase::Paused => (" PAUSED ".to_string(), Color::Yellow),
        Phase::Stopping => (" STOPPING ".to_string(), Color::Magenta),
        Phase::Done(o) => match o.status {
            RunStatus::Completed => (" COMPLETED ".to_string(), Color::Cyan),
            RunStatus::Stopped => (" STOPPED ".to_string(), Color::Cyan),
            RunStatus::Failed(_) => (" FAILED ".to_string(), Color::Red),
        },
        Phase::Failed(_) => (" FAILED ".to_string(), Color::Red),
    };
    Span::styled(text, Style::new().bold().fg(Color::Black).bg(bg))
}

fn draw_run(f: &mut Frame, area: Rect, app: &App, run: &RunView) {
    let [header, body, status, footer] =
        Layout::vertical([Constraint::Length(1), Constraint::Min(6), Constraint::Length(2), Constraint::Length(1)]).areas(area);
    let model = run
        .info
        .as_ref()
        .map(|i| if i.grains > 0 { format!("{} · {} grains", i.model, i.grains) } else { i.model.clone() })
        .unwrap_or_else(|| "building the model…".into());
    let k = View::ALL.iter().position(|v| *v == run.view).unwrap_or(0) + 1;
    f.render_widget(
        Paragraph::new(Line::from(vec![
            Span::styled(" esker ", Style::new().bold().fg(Color::Black).bg(Color::Cyan)),
            Span::raw(format!(" {} │ {model} ", run.name)),
            phase_badge(&run.phase),
            Span::styled(format!(" view {k}/4 {}", run.view.title()), Style::new().fg(Color::DarkGray)),
        ])),
        header,
    );

    let continuum = run.profile.is_some() || (run.grains.is_none() && run.info.as_ref().is_some_and(|i| i.grains == 0));
    match run.view {
        View::Overview => {
            let [left, right] = Layout::horizontal([Constraint::Percentage(55), Constraint::Percentage(45)]).areas(body);
            draw_series_pair(f, left, run);
            if continuum {
                draw_profiles(f, right, run.profile.as_ref());
            } else {
                draw_grains(f, right, run.grains.as_ref());
            }
        }
        View::Series => draw_series_pair(f, body, run),
        View::Grains => match (&run.grains, continuum) {
            (None, true) => message(f, body, " cross-section ", "No grains in this scene (a continuum model): press 4 for the profiles."),
            _ => draw_grains(f, body, run.grains.as_ref()),
        },
        View::Profiles => match (&run.profile, continuum) {
            (None, false) => message(f, body, " profiles ", "No profiles along s: this is a grain scene. Press 3 for the cross-section."),
            _ => draw_profiles(f, body, run.profile.as_ref()),
        },
    }
    draw_status(f, status, app, run);
    let mut h: Vec<(&str, &str)> = if run.phase.is_live() {
        let pause = if matches!(run.phase, Phase::Paused) { "resume" } else { "pause" };
        vec![("space", pause), ("s", "step"), ("q", "stop"), ("Tab", "view"), ("o", "observable"), ("?", "help")]
    } else {
        vec![("q", if app.single { "quit" } else { "back" }), ("Tab", "view"), ("o", "observable"), ("?", "help")]
    };
    if area.width < MIN_SIZE.0 {
        h.retain(|(k, _)| *k != "o");
    }
    f.render_widget(Paragraph::new(hints(&h)), footer);
}

fn message(f: &mut Frame, area: Rect, title: &str, text: &str) {
    f.render_widget(
        Paragraph::new(text.to_string()).wrap(Wrap { trim: true }).fg(Color::DarkGray).block(Block::bordered().title(title.to_string())),
        area,
    );
}

fn draw_status(f: &mut Frame, area: Rect, app: &App, run: &RunView) {
    let wide = area.width >= 100;
    let sep = || Span::styled(if wide { " │ " } else { "│" }, Style::new().fg(Color::DarkGray));
    let mut l1: Vec<Span> = Vec::new();
    let total = run.info.as_ref().map(|i| i.total_duration).unwrap_or(f64::NAN);
    let nst = run.info.as_ref().map(|i| i.stages.len()).unwrap_or(0);
    match &run.last {
        Some(s) => {
            l1.push(Span::raw(format!("t {}/{} s {:.0}%", fmt_num(s.time), fmt_num(total), 100.0 * s.progress)));
            l1.push(sep());
            let stage = run.stage.as_ref().map(|(_, n, _)| n.as_str()).unwrap_or("?");
            l1.push(Span::raw(format!("stage {}/{nst} {stage}", s.stage_index + 1)));
            l1.push(sep());
            l1.push(Span::raw(format!("Δt {} s", fmt_num(s.time_step))));
            l1.push(sep());
            let rate = match (&run.phase, run.rate.steps_per_s()) {
                (Phase::Paused, _) => "paused".to_string(),
                (_, Some(r)) => format!("{} steps/s", fmt_num(r.round())),
                (_, None) => "– steps/s".to_string(),
            };
            l1.push(Span::raw(rate));
            l1.push(sep());
            let eta = match &run.phase {
                Phase::Running => run.rate.eta_s().map(fmt_duration).unwrap_or_else(|| "--:--:--".into()),
                Phase::Done(_) | Phase::Failed(_) => "00:00:00".into(),
                _ => "--:--:--".into(),
            };
            l1.push(Span::raw(format!("ETA {eta}")));
        }
        None => l1.push(Span::raw(match &run.phase {
            Phase::Building => "building the model…".to_string(),
            _ => "waiting for the first sample…".to_string(),
        })),
    }
    let mut l2: Vec<Span> = Vec::new();
    let outcome = match &run.phase {
        Phase::Done(o) => Some(match &o.status {
            RunStatus::Completed | RunStatus::Stopped => {
                let passed = o.expectations.iter().filter(|e| e.passed).count();
                let exp = if o.expectations.is_empty() {
                    String::new()
                } else {
                    let mark = if passed == o.expectations.len() { "✓" } else { "✗" };
                    format!(" · expectations {passed}/{} {mark}", o.expectations.len())
                };
                let what = if o.status == RunStatus::Completed { "completed" } else { "stopped" };
                let style = if passed == o.expectations.len() { Style::new().fg(Color::Green) } else { Style::new().fg(Color::Yellow) };
                Span::styled(
                    format!("{what} · {} steps · {}{exp} · → {} (restart.esk)", o.steps, fmt_duration(o.wall_time_s), run.out_dir.display()),
                    style,
                )
            }
            RunStatus::Failed(m) => Span::styled(format!("the run failed: {m}"), Style::new().fg(Color::Red)),
        }),
        Phase::Failed(m) => Some(Span::styled(m.clone(), Style::new().fg(Color::Red))),
        _ => None,
    };
    if let Some(n) = &app.notice {
        l2.push(Span::styled(n.clone(), Style::new().fg(Color::Yellow)));
    } else if let Some(o) = outcome {
        l2.push(o);
    } else {
        let mut parts: Vec<String> = Vec::new();
        if let Some(v) = run.latest("kinetic_energy") {
            parts.push(format!("Ek {} J", fmt_num(v)));
        }
        if let Some(v) = run.latest("max_overlap") {
            parts.push(format!("max overlap {}", fmt_num(v)));
        }
        for (n, v) in run.residuals() {
            parts.push(format!("{n} {}", fmt_num(v)));
        }
        if let Some(s) = &run.last {
            if s.particle_steps > 0 {
                if let Some(p) = run.rate.particle_steps_per_s() {
                    parts.push(format!("{} grain-steps/s", fmt_num(p)));
                }
            }
        }
        parts.push(format!("→ {}", run.out_dir.display()));
        for (k, p) in parts.into_iter().enumerate() {
            if k > 0 {
                l2.push(sep());
            }
            l2.push(Span::raw(p));
        }
    }
    f.render_widget(Paragraph::new(vec![Line::from(l1), Line::from(l2)]), area);
}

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

fn draw_series_pair(f: &mut Frame, area: Rect, run: &RunView) {
    let [a, b] = Layout::vertical([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(area);
    draw_series(f, a, run, run.column(DISPLACEMENT), None, DISPLACEMENT);
    match run.column(WIDTH) {
        Some(c) => draw_series(f, b, run, Some(c), None, WIDTH),
        None => draw_series(f, b, run, run.extra_column(), Some(format!("{WIDTH}: not in this scene")), WIDTH),
    }
}

fn axis_bounds(lo: f64, hi: f64) -> [f64; 2] {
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

/// The sediment surface: the top of the highest grain in x-bins one mean diameter wide
/// (the bed where there are no grains). Returns (x, z) at bin centres.
pub fn surface_outline(gv: &GrainView) -> Vec<(f64, f64)> {
    let n = gv.xz.len();
    if n == 0 {
        return Vec::new();
    }
    let [x0, x1, z0, _] = gv.extent;
    let mean_d = 2.0 * gv.radius.iter().sum::<f64>() / n as f64;
    if !(mean_d > 0.0) || !(x1 > x0) {
        return Vec::new();
    }
    let bins = (((x1 - x0) / mean_d).ceil() as usize).clamp(1, 4096);
    let w = (x1 - x0) / bins as f64;
    let mut top = vec![z0; bins];
    for (p, r) in gv.xz.iter().zip(&gv.radius) {
        let b = (((p[0] - x0) / w).floor().max(0.0) as usize).min(bins - 1);
        top[b] = top[b].max(p[1] + r);
    }
    top.iter().enumerate().map(|(k, z)| (x0 + (k as f64 + 0.5) * w, *z)).collect()
}

/// Bucket of the displacement scale for `dz` with scale `m` (0 = most downward).
pub fn dz_bucket(dz: f64, m: f64) -> usize {
    let n = DZ_PALETTE.len();
    if !(m > 0.0) || !dz.is_finite() {
        return n / 2;
    }
    let u = ((dz / m).clamp(-1.0, 1.0) + 1.0) * 0.5;
    ((u * (n - 1) as f64).round() as usize).min(n - 1)
}

fn draw_grains(f: &mut Frame, area: Rect, gv: Option<&GrainView>) {
    let block = Block::bordered().title(" cross-section x–z ");
    let Some(gv) = gv else {
        f.render_widget(Paragraph::new("waiting for the first snapshot of the grains…").fg(Color::DarkGray).block(block), area);
        return;
    };
    let inner = block.inner(area);
    f.render_widget(block, area);
    if inner.width < 4 || inner.height < 3 {
        return;
    }
    let [canvas_area, legend] = Layout::vertical([Constraint::Min(1), Constraint::Length(1)]).areas(inner);
    let (w, h) = (canvas_area.width as usize * 2, canvas_area.height as usize * 4);
    let [x0, x1, z0, z1] = gv.extent;
    let (dx, dz) = ((x1 - x0).max(1e-12), (z1 - z0).max(1e-12));
    // Square dots (a braille dot is about as wide as it is tall): fit, keep the aspect.
    let scale = (w as f64 / dx).min(h as f64 / dz);
    let ox = 0.5 * (w as f64 - dx * scale);
    let oz = 0.5 * (h as f64 - dz * scale);
    let to_dot = |x: f64, z: f64| (ox + (x - x0) * scale, oz + (z - z0) * scale);
    let clamp = |p: (f64, f64)| (p.0.clamp(0.0, (w - 1) as f64), p.1.clamp(0.0, (h - 1) as f64));
    let m = gv.vertical_displacement.iter().filter(|v| v.is_finite()).fold(0.0_f64, |a, v| a.max(v.abs()));
    // Raster the grains as discs into the dot grid (last grain wins, like a projection).
    let mut grid = vec![u8::MAX; w * h];
    for ((p, r), d) in gv.xz.iter().zip(&gv.radius).zip(&gv.vertical_displacement) {
        let (cx, cz) = to_dot(p[0], p[1]);
        let rr = r * scale;
        let b = dz_bucket(*d, m) as u8;
        if !(cx.is_finite() && cz.is_finite()) {
            continue;
        }
        if rr < 0.75 {
            let (i, j) = (cx.floor(), cz.floor());
            if i >= 0.0 && j >= 0.0 && (i as usize) < w && (j as usize) < h {
                grid[j as usize * w + i as usize] = b;
            }
            continue;
        }
        let (ilo, ihi) = ((cx - rr).floor().max(0.0) as usize, ((cx + rr).ceil().max(0.0) as usize).min(w));
        let (jlo, jhi) = ((cz - rr).floor().max(0.0) as usize, ((cz + rr).ceil().max(0.0) as usize).min(h));
        for j in jlo..jhi {
            for i in ilo..ihi {
                let (ex, ez) = (i as f64 + 0.5 - cx, j as f64 + 0.5 - cz);
                if ex * ex + ez * ez <= rr * rr {
                    grid[j * w + i] = b;
                }
            }
        }
    }
    let mut buckets: Vec<Vec<(f64, f64)>> = vec![Vec::new(); DZ_PALETTE.len()];
    for j in 0..h {
        for i in 0..w {
            let b = grid[j * w + i];
            if (b as usize) < buckets.len() {
                buckets[b as usize].push((i as f64, j as f64));
            }
        }
    }
    let outline: Vec<(f64, f64)> = surface_outline(gv).into_iter().map(|(x, z)| clamp(to_dot(x, z))).collect();
    let wall = gv.wall_height.map(|hz| clamp(to_dot(x0, hz)).1);
    let (bx0, bz0) = clamp(to_dot(x0, z0));
    let (bx1, bz1) = clamp(to_dot(x1, z1));
    let canvas = Canvas::default()
        .marker(Marker::Braille)
        .x_bounds([0.0, (w - 1) as f64])
        .y_bounds([0.0, (h - 1) as f64])
        .paint(|ctx| {
            // The box.
            for (a, b) in [((bx0, bz0), (bx1, bz0)), ((bx0, bz0), (bx0, bz1)), ((bx1, bz0), (bx1, bz1))] {
                ctx.draw(&CLine::new(a.0, a.1, b.0, b.1, Color::DarkGray));
            }
            for (k, pts) in buckets.iter().enumerate() {
                if !pts.is_empty() {
                    ctx.draw(&Points { coords: pts, color: DZ_PALETTE[k] });
                }
            }
            for s in outline.windows(2) {
                ctx.draw(&CLine::new(s[0].0, s[0].1, s[1].0, s[1].1, Color::Yellow));
            }
            if let Some(hz) = wall {
                ctx.draw(&CLine::new(bx0, hz, bx1, hz, Color::White));
                let above = (hz + 1.0).min((h - 1) as f64);
                ctx.draw(&CLine::new(bx0, above, bx1, above, Color::White));
            }
        });
    f.render_widget(canvas, canvas_area);
    let mut spans = vec![Span::raw(format!("dz ±{} m ", fmt_num(m)))];
    for c in DZ_PALETTE {
        spans.push(Span::styled("█", Style::new().fg(c)));
    }
    spans.push(Span::raw(" "));
    if gv.wall_height.is_some() {
        spans.push(Span::styled("━ ice ", Style::new().fg(Color::White)));
    }
    spans.push(Span::styled("─ bed", Style::new().fg(Color::Yellow)));
    f.render_widget(Paragraph::new(Line::from(spans)), legend);
}

/// Groups profiles for plotting: `X_max` goes with `X` (S with S_max), the rest alone.
pub fn profile_groups(pv: &ProfileView) -> Vec<Vec<usize>> {
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut placed = vec![false; pv.series.len()];
    for (k, (name, _)) in pv.series.iter().enumerate() {
        if placed[k] {
            continue;
        }
        let mut g = vec![k];
        placed[k] = true;
        for (j, (other, _)) in pv.series.iter().enumerate() {
            if !placed[j] && other.strip_suffix("_max").is_some_and(|base| base == name) {
                g.push(j);
                placed[j] = true;
            }
        }
        groups.push(g);
    }
    groups
}

fn draw_profiles(f: &mut Frame, area: Rect, pv: Option<&ProfileView>) {
    let Some(pv) = pv.filter(|p| !p.s.is_empty() && !p.series.is_empty()) else {
        message(f, area, " profiles along s ", "waiting for the first profiles…");
        return;
    };
    let groups = profile_groups(pv);
    let fit = (area.height / 6).max(1) as usize;
    let shown = groups.len().min(fit);
    let rows = Layout::vertical(vec![Constraint::Ratio(1, shown as u32); shown]).split(area);
    let colors = [Color::Cyan, Color::Red, Color::Yellow, Color::Green];
    let s0 = pv.s.first().copied().unwrap_or(0.0);
    let s1 = pv.s.last().copied().unwrap_or(1.0).max(s0 + 1e-12);
    for (row, g) in rows.iter().zip(groups.iter().take(shown)) {
        let data: Vec<Vec<(f64, f64)>> =
            g.iter().map(|&k| decimate(&pv.s, &pv.series[k].1, row.width.saturating_sub(10).max(4) as usize)).collect();
        let (lo, hi) = data.iter().flatten().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p.1), h.max(p.1)));
        let yb = axis_bounds(lo, hi);
        let mut title: Vec<Span> = vec![Span::raw(" ")];
        for (n, &k) in g.iter().enumerate() {
            if n > 0 {
                title.push(Span::raw(" & "));
            }
            title.push(Span::styled(pv.series[k].0.clone(), Style::new().fg(colors[n % colors.len()]).bold()));
        }
        title.push(Span::raw(" along s "));
        let sets: Vec<Dataset> = data
            .iter()
            .enumerate()
            .map(|(n, d)| Dataset::default().data(d).graph_type(GraphType::Line).marker(Marker::Braille).fg(colors[n % colors.len()]))
            .collect();
        let mut block = Block::bordered().title(Line::from(title));
        if shown < groups.len() && row == rows.last().expect("at least one row") {
            block = block.title_bottom(Line::from(format!(" {} more: enlarge the terminal ", groups.len() - shown)).right_aligned());
        }
        let chart = Chart::new(sets)
            .block(block)
            .x_axis(
                Axis::default()
                    .bounds([s0, s1])
                    .labels(vec![Span::raw(fmt_num(s0)), Span::raw(format!("s {} m", fmt_num(s1)))])
                    .style(Style::new().fg(Color::DarkGray)),
            )
            .y_axis(Axis::default().bounds(yb).labels(vec![Span::raw(fmt_num(yb[0])), Span::raw(fmt_num(yb[1]))]).style(Style::new().fg(Color::DarkGray)))
            .legend_position(None);
        f.render_widget(chart, *row);
    }
}

// ---------------------------------------------------------------------------------------
// Help

fn centered(area: Rect, w: u16, h: u16) -> Rect {
    let w = w.min(area.width);
    let h = h.min(area.height);
    Rect { x: area.x + (area.width - w) / 2, y: area.y + (area.height - h) / 2, width: w, height: h }
}

fn draw_help(f: &mut Frame, area: Rect, run: bool) {
    let rows: &[(&str, &str)] = if run {
        &[
            ("space / p", "pause or resume the simulation"),
            ("s / n", "single step: one sample interval (pauses first)"),
            ("q", "stop: write outputs and restart.esk; q again leaves"),
            ("Tab / ← →", "switch view: overview, series, grains, profiles"),
            ("1 2 3 4", "go to a view directly"),
            ("o", "next observable in the second panel (no width)"),
            ("Ctrl-C", "stop cleanly and quit (twice: quit at once)"),
            ("? / h", "this help; any key closes it"),
        ]
    } else {
        &[
            ("↑ ↓ / k j", "select a scenario"),
            ("Enter", "run the selected scenario (over an hour: Enter again or y)"),
            ("r", "reload the folder (after editing a file)"),
            ("q / Esc", "quit"),
            ("? / h", "this help; any key closes it"),
        ]
    };
    let mut lines: Vec<Line> = rows
        .iter()
        .map(|(k, what)| Line::from(vec![Span::styled(format!(" {k:<11}"), Style::new().bold().fg(Color::Cyan)), Span::raw(what.to_string())]))
        .collect();
    if run {
        lines.push(Line::from(""));
        lines.push(Line::from(Span::styled(
            " Band: the stage's steady test (window × tolerance); green when it holds.",
            Style::new().fg(Color::DarkGray),
        )));
        lines.push(Line::from(Span::styled(" Grains: coloured by vertical displacement dz (blue down, red up).", Style::new().fg(Color::DarkGray))));
    }
    let r = centered(area, 76, lines.len() as u16 + 2);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(lines).wrap(Wrap { trim: false }).block(Block::bordered().borders(Borders::ALL).title(" esker keys ").title_alignment(Alignment::Center)),
        r,
    );
}
