//! The profiles along s of continuum models (the channel's effective pressure,
//! discharge, cross-section and the like, as the model's profile view gives them): one
//! chart per profile, stacked, as many as the panel has room for (six rows each), with
//! a note of how many more an enlarged terminal would show.
//!
//! A profile named `X_max` is drawn in the same chart as `X` ([`profile_groups`]), in a
//! second colour, so that a quantity and its bound read together.

use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style, Stylize};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType};
use ratatui::Frame;

use esker_core::model::ProfileView;

use super::{axis_bounds, decimate, fmt_num, message};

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

pub(super) fn draw_profiles(f: &mut Frame, area: Rect, pv: Option<&ProfileView>) {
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
