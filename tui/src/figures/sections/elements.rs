//! The grains, outlines and arrows of a cross-section, as plotters elements that draw
//! pixel by pixel straight into the backend, and which grains can be seen.

use plotters::element::{Drawable, PointCollection};
use plotters::prelude::*;
use plotters_backend::{BackendColor, DrawingErrorKind};

use super::{GrainPanel, PanelLayout};

/// The grains' outline over a background field.
const OUTLINE: RGBColor = RGBColor(70, 70, 70);

/// Grains as filled discs, drawn pixel by pixel straight into the backend, in the order
/// given (so the last drawn is in front): (centre x, centre y, radius in px, colour).
pub(super) struct Discs {
    pub(super) discs: Vec<(f64, f64, f64, RGBColor)>,
    pub(super) clip: (i32, i32, i32, i32),
    /// Whether discs get a darker rim of one pixel (so touching grains of one colour
    /// stay apart): when the smallest is 4 px or more, so that every grain looks alike.
    pub(super) rims: bool,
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
pub(super) fn back_to_front(p: &GrainPanel) -> Vec<usize> {
    let mut order: Vec<usize> = (0..p.centres.len()).collect();
    order.sort_by(|&i, &j| p.centres[j][1].total_cmp(&p.centres[i][1]));
    order
}

/// Which grains of a panel can be seen in its layout: those whose centre pixel no
/// nearer grain covers, with the discs drawn back to front as [`super::draw_sections`] draws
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
pub(super) fn owners(p: &GrainPanel, lay: &PanelLayout) -> Vec<usize> {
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
pub(super) struct Outlines {
    pub(super) owner: Vec<usize>,
    pub(super) clip: (i32, i32, i32, i32),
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
pub(super) struct ArrowSet {
    pub(super) arrows: Vec<(f64, f64, f64, f64)>,
    pub(super) clip: (i32, i32, i32, i32),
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
pub(super) fn legend_arrow(x: i32, y: i32, len: f64) -> ArrowSet {
    ArrowSet { arrows: vec![(x as f64 + 0.5, y as f64 + 0.5, x as f64 + 0.5 + len, y as f64 + 0.5)], clip: (i32::MIN, i32::MIN, i32::MAX, i32::MAX) }
}
