//! Drawing a cross-section figure: the panels, their grains, arrows and background
//! field, the ice wall and the colour bar, onto a backend or into a PNG.

use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{self, HPos, VPos};

use super::elements::{back_to_front, drawn_arrow, legend_arrow, owners, visible_grains, ArrowSet, Discs, Outlines};
use super::{PanelLayout, Sections, SEC_BOTTOM, SEC_LEFT, SEC_RIGHT, SEC_TOP};
use crate::figures::{draw_err, nice_ticks, register_font, tick_label, viridis, DrawResult, FAMILY};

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
    use crate::figures::sections::GrainPanel;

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

