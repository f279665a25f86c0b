//! The cross-section of the grains: the x–z projection of the latest grain view,
//! rastered as discs into the braille dot grid of the panel (two dots across and four
//! down a cell, about square), at one scale on both axes so that the box keeps its
//! shape.
//!
//! Each grain is coloured by its vertical displacement since the current stage began,
//! on the [`DZ_PALETTE`] from blue (down) to red (up), scaled to the largest
//! displacement in the view ([`dz_bucket`]); a grain smaller than a dot is one dot. Over
//! them: the box (bed and sides), the sediment surface ([`surface_outline`]: the top of
//! the highest grain per x-bin one mean diameter wide) and, where the scene has an ice
//! wall, its height. A legend line below gives the scale and names the lines.

use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style, Stylize};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Line as CLine, Points};
use ratatui::widgets::{Block, Paragraph};
use ratatui::Frame;

use esker_core::model::GrainView;

use super::fmt_num;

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

pub(super) fn draw_grains(f: &mut Frame, area: Rect, gv: Option<&GrainView>) {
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
    let buckets = raster_grains(gv, w, h, to_dot, scale, m);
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

/// Rasters the grains as discs into a `w`×`h` dot grid (last grain wins, like a
/// projection), `to_dot` placing a point and `scale` dots a metre; returns the dots of
/// each bucket of the displacement scale `m` (see [`dz_bucket`]).
fn raster_grains(gv: &GrainView, w: usize, h: usize, to_dot: impl Fn(f64, f64) -> (f64, f64), scale: f64, m: f64) -> Vec<Vec<(f64, f64)>> {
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
    buckets
}
