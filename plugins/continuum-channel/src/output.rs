//! Output products: `profiles.csv` (long format) and the Fig 12-style PNG.

use std::io::Write;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::solver::ChannelSolver;

/// Header of `profiles.csv`. Units: time s, s m, Q m³/s, P_c/P_i/P_w Pa, Q_s m³/s (solids),
/// S and S_max m², dS_dt m²/s.
pub const PROFILE_HEADER: &str = "time,s,Q,P_c,P_i,P_w,Q_s,S,S_max,dS_dt";

/// Appends the current profiles (one row per node) to `path`, creating it with the header
/// when `truncate` is set or when it does not exist yet.
pub fn append_profiles(path: &Path, solver: &ChannelSolver, truncate: bool) -> std::io::Result<()> {
    let exists = path.exists();
    let file = if truncate || !exists {
        std::fs::File::create(path)?
    } else {
        std::fs::OpenOptions::new().append(true).open(path)?
    };
    let mut w = std::io::BufWriter::new(file);
    if truncate || !exists {
        writeln!(w, "{PROFILE_HEADER}")?;
    }
    let t = solver.time();
    let (s, q, pc, pi) = (solver.coordinates(), solver.discharge(), solver.effective_pressure(), solver.ice_pressure());
    let (qs, a, amax, rate) = (solver.sediment_flux(), solver.area(), solver.max_area(), solver.area_rate());
    // ryu's shortest round-trip text (the same values `{}` prints, in ryu's notation for
    // fractions: 1e-5 for 0.00001),
    // several times faster than the formatting machinery: a 10⁶-node frame is written in
    // a fraction of a second.
    let mut buf = ryu::Buffer::new();
    let mut line = Vec::with_capacity(256);
    let mut put = |line: &mut Vec<u8>, v: f64, last: bool| {
        if v.fract() == 0.0 && v.abs() < 1e15 {
            // Whole numbers as `{}` writes them ("0", "1000"), not ryu's "0.0".
            line.extend_from_slice((v as i64).to_string().as_bytes());
        } else if v.is_finite() {
            line.extend_from_slice(buf.format_finite(v).as_bytes());
        } else {
            line.extend_from_slice(format!("{v}").as_bytes());
        }
        line.push(if last { b'\n' } else { b',' });
    };
    for i in 0..s.len() {
        line.clear();
        for (k, v) in [t, s[i], q[i], pc[i], pi[i], pi[i] - pc[i], qs[i], a[i], amax[i], rate[i]].into_iter().enumerate() {
            put(&mut line, v, k == 9);
        }
        w.write_all(&line)?;
    }
    w.flush()
}

/// The embedded DejaVu Sans Mono, the figures' font.
static FONT: &[u8] = include_bytes!("../assets/DejaVuSansMono.ttf");

/// Registers the embedded font as plotters' "sans-serif" (once per process).
pub(crate) fn register_font() -> Result<(), String> {
    static DONE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| "invalid embedded font".to_string())
    })
    .clone()
}

/// The axis range of the finite `values`, padded by 5 % (a flat profile by 10 % of its
/// value, or ±1 at 0); (0, 1) when none is finite.
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo <= 1e-12 * (hi.abs() + lo.abs()).max(1e-300) {
        let pad = if hi == 0.0 { 1.0 } else { 0.1 * hi.abs() };
        return (lo - pad, hi + pad);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Blue (tab10), the drawing colour of P_c and S.
const BLUE: RGBColor = RGBColor(31, 119, 180);
/// Orange (tab10), of P_i.
const ORANGE: RGBColor = RGBColor(255, 127, 14);
/// Green (tab10), of P_w.
const GREEN: RGBColor = RGBColor(44, 160, 44);
/// Red (tab10), of S_max.
const RED: RGBColor = RGBColor(214, 39, 40);
/// Purple (tab10), of Q_s.
const PURPLE: RGBColor = RGBColor(148, 103, 189);

/// How a drawing error reads: the figure's file and plotters' message.
type DrawError<'e> = &'e dyn Fn(&dyn std::fmt::Display) -> String;

/// Writes the Fig 12-style figure of the current state to `path` (PNG): top, P_c, P_i and
/// P_w (kPa) with Q (m³/s, right axis); middle, Q_s; bottom, S and S_max (m², log scale)
/// with dS/dt (m²/s, right axis).
pub fn write_figure(path: &Path, solver: &ChannelSolver, width: u32, height: u32, title: &str) -> Result<(), String> {
    register_font()?;
    let err = |e: &dyn std::fmt::Display| format!("cannot draw {}: {e}", path.display());
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (head, body) = root.split_vertically(40);
    head.titled(title, ("sans-serif", 18)).map_err(|e| err(&e))?;
    let panels = body.split_evenly((3, 1));
    let profiles = FigureProfiles::of(solver, width);
    profiles.pressure_panel(&panels[0], &err)?;
    profiles.sediment_flux_panel(&panels[1], &err)?;
    profiles.area_panel(&panels[2], &err)?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// A panel's chart builder, with the margins and label areas the three panels share.
fn panel<'a, 'b, DB: DrawingBackend>(area: &'a DrawingArea<DB, Shift>) -> ChartBuilder<'a, 'b, DB> {
    let mut builder = ChartBuilder::on(area);
    builder.margin(10).x_label_area_size(30).y_label_area_size(70).right_y_label_area_size(80);
    builder
}

/// A legend entry's sample: a 20 px line in `style`.
fn legend_line(style: ShapeStyle) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style)
}

/// Draws a chart's legend box (white, half see-through, black border).
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(c: &mut ChartContext<'a, DB, CT>, err: DrawError) -> Result<(), String> {
    c.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| err(&e))
}

/// The profiles the figure draws, in its units, at the nodes' s.
struct FigureProfiles<'a> {
    /// Node coordinates s, m.
    s: &'a [f64],
    /// Figure width, px (bounds the points a line is given).
    width: u32,
    /// Effective pressure P_c, kPa.
    pc: Vec<f64>,
    /// Ice pressure P_i, kPa.
    pi: Vec<f64>,
    /// Water pressure P_w = P_i − P_c, kPa.
    pw: Vec<f64>,
    /// Discharge Q, m³/s.
    q: &'a [f64],
    /// Bedload flux Q_s, m³/s of solids.
    qs: &'a [f64],
    /// Channel area S, m².
    area: &'a [f64],
    /// The closure's bound S_max floored at S_min/2 (for the log axis), m².
    max_area: Vec<f64>,
    /// dS/dt, m²/s.
    rate: &'a [f64],
    /// The lower bound S_min, m².
    min_area: f64,
}

impl<'a> FigureProfiles<'a> {
    /// The current profiles of `solver`, for a figure `width` px wide.
    fn of(solver: &'a ChannelSolver, width: u32) -> Self {
        let s = solver.coordinates();
        let pc: Vec<f64> = solver.effective_pressure().iter().map(|p| p / 1e3).collect();
        let pi: Vec<f64> = solver.ice_pressure().iter().map(|p| p / 1e3).collect();
        let pw: Vec<f64> = (0..s.len()).map(|i| pi[i] - pc[i]).collect();
        let max_area = solver.max_area().iter().map(|&m| m.max(solver.min_area() * 0.5)).collect();
        FigureProfiles {
            s,
            width,
            pc,
            pi,
            pw,
            q: solver.discharge(),
            qs: solver.sediment_flux(),
            area: solver.area(),
            max_area,
            rate: solver.area_rate(),
            min_area: solver.min_area(),
        }
    }

    /// The x range, 0 to the channel length L, km.
    fn x_range(&self) -> std::ops::Range<f64> {
        let length = *self.s.last().unwrap_or(&1.0);
        0.0..km(length)
    }

    /// The points (s in km, v) of the profile `v` to draw. A line cannot show more than a
    /// few points per pixel column: beyond 4 per column the nodes are binned and each bin
    /// drawn as its first, smallest and largest value (the envelope is kept), so that a
    /// 10⁶-node profile draws in milliseconds.
    fn series(&self, v: &[f64]) -> Vec<(f64, f64)> {
        let (s, n) = (self.s, self.s.len());
        if n <= 4 * self.width as usize {
            return (0..n).map(|i| (km(s[i]), v[i])).collect();
        }
        let bins = 2 * self.width as usize;
        let mut out = Vec::with_capacity(3 * bins + 1);
        for b in 0..bins {
            let (lo, hi) = (b * n / bins, ((b + 1) * n / bins).min(n));
            if lo >= hi {
                continue;
            }
            let (mut imin, mut imax) = (lo, lo);
            for i in lo..hi {
                if v[i] < v[imin] {
                    imin = i;
                }
                if v[i] > v[imax] {
                    imax = i;
                }
            }
            let mut idx = [lo, imin, imax];
            idx.sort_unstable();
            out.extend(idx.iter().map(|&i| (km(s[i]), v[i])));
        }
        out.push((km(s[n - 1]), v[n - 1]));
        out
    }

    /// The top panel: P_c, P_i and P_w (kPa) along s, with Q (m³/s) on the right axis.
    fn pressure_panel<DB: DrawingBackend>(&self, on: &DrawingArea<DB, Shift>, err: DrawError) -> Result<(), String> {
        let xr = self.x_range();
        let (lo, hi) = range(self.pc.iter().chain(&self.pi).chain(&self.pw).copied());
        let (qlo, qhi) = range(self.q.iter().copied());
        let mut c = panel(on)
            .build_cartesian_2d(xr.clone(), lo..hi)
            .map_err(|e| err(&e))?
            .set_secondary_coord(xr.clone(), qlo..qhi);
        c.configure_mesh().x_desc("s [km]").y_desc("pressure [kPa]").draw().map_err(|e| err(&e))?;
        c.configure_secondary_axes().y_desc("Q [m^3/s]").draw().map_err(|e| err(&e))?;
        for (v, col, name) in [(&self.pc, BLUE, "P_c"), (&self.pi, ORANGE, "P_i"), (&self.pw, GREEN, "P_w")] {
            c.draw_series(LineSeries::new(self.series(v), col.stroke_width(2)))
                .map_err(|e| err(&e))?
                .label(name)
                .legend(legend_line(col.stroke_width(2)));
        }
        c.draw_secondary_series(LineSeries::new(self.series(self.q), BLACK.stroke_width(1)))
            .map_err(|e| err(&e))?
            .label("Q (right)")
            .legend(legend_line(BLACK.into()));
        draw_legend(&mut c, err)
    }

    /// The middle panel: the bedload flux Q_s (m³/s of solids) along s.
    fn sediment_flux_panel<DB: DrawingBackend>(&self, on: &DrawingArea<DB, Shift>, err: DrawError) -> Result<(), String> {
        let (lo, hi) = range(self.qs.iter().copied().chain(std::iter::once(0.0)));
        let mut c = panel(on).build_cartesian_2d(self.x_range(), lo..hi).map_err(|e| err(&e))?;
        c.configure_mesh().x_desc("s [km]").y_desc("Q_s [m^3/s]").y_label_formatter(&|v| format!("{v:.1e}")).draw().map_err(|e| err(&e))?;
        c.draw_series(LineSeries::new(self.series(self.qs), PURPLE.stroke_width(2)))
            .map_err(|e| err(&e))?
            .label("Q_s")
            .legend(legend_line(PURPLE.stroke_width(2)));
        draw_legend(&mut c, err)
    }

    /// The bottom panel: S and S_max (m², log scale) along s, with dS/dt (m²/s) on the
    /// right axis.
    fn area_panel<DB: DrawingBackend>(&self, on: &DrawingArea<DB, Shift>, err: DrawError) -> Result<(), String> {
        let xr = self.x_range();
        let (lo, hi) = {
            let (l, h) = range(self.area.iter().chain(&self.max_area).copied().filter(|v| *v > 0.0));
            (l.max(self.min_area * 0.5), h.max(self.min_area * 2.0) * 1.5)
        };
        let (rlo, rhi) = range(self.rate.iter().copied().chain(std::iter::once(0.0)));
        let mut c = panel(on)
            .build_cartesian_2d(xr.clone(), (lo..hi).log_scale())
            .map_err(|e| err(&e))?
            .set_secondary_coord(xr.clone(), rlo..rhi);
        c.configure_mesh().x_desc("s [km]").y_desc("S [m^2]").y_label_formatter(&|v| format!("{v:.2}")).draw().map_err(|e| err(&e))?;
        c.configure_secondary_axes().y_desc("dS/dt [m^2/s]").label_style(("sans-serif", 12)).y_label_formatter(&|v| format!("{v:.0e}")).draw().map_err(|e| err(&e))?;
        c.draw_series(LineSeries::new(self.series(&self.max_area), RED.stroke_width(2)))
            .map_err(|e| err(&e))?
            .label("S_max (floored at S_min/2 for the log axis)")
            .legend(legend_line(RED.stroke_width(2)));
        c.draw_series(LineSeries::new(self.series(self.area), BLUE.stroke_width(2)))
            .map_err(|e| err(&e))?
            .label("S")
            .legend(legend_line(BLUE.stroke_width(2)));
        c.draw_secondary_series(LineSeries::new(self.series(self.rate), BLACK.stroke_width(1)))
            .map_err(|e| err(&e))?
            .label("dS/dt (right)")
            .legend(legend_line(BLACK.into()));
        draw_legend(&mut c, err)
    }
}

/// Metres to kilometres, the figure's unit of s.
fn km(x: f64) -> f64 {
    x / 1000.0
}
