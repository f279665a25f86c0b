//! The help overlay: a box centred over the screen listing the keys of the screen
//! below it (the browser's or the run screen's), and on the run screen what the band and
//! the colours of the grains mean. Any key closes it (see [`super::super::app`]).

use ratatui::layout::{Alignment, Rect};
use ratatui::style::{Color, Style, Stylize};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph, Wrap};
use ratatui::Frame;

fn centered(area: Rect, w: u16, h: u16) -> Rect {
    let w = w.min(area.width);
    let h = h.min(area.height);
    Rect { x: area.x + (area.width - w) / 2, y: area.y + (area.height - h) / 2, width: w, height: h }
}

pub(super) fn draw_help(f: &mut Frame, area: Rect, run: bool) {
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
