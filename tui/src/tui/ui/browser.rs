//! The scenario browser: the list of scenarios grouped by folder, each with its grain
//! count and estimated cost, the details pane of the selected one, and the confirmation
//! asked before a run estimated at over an hour.

use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style, Stylize};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, List, ListItem, ListState, Paragraph, Wrap};
use ratatui::Frame;

use super::super::app::{group_title, rate_legend, App, Row, ScenarioEntry};
use super::super::estimate::{LONG_S, fmt_count, fmt_count_short, fmt_wall, Estimate, GrainCount, StepSource};
use super::{fmt_num, hints};

pub(super) fn draw_browser(f: &mut Frame, area: Rect, app: &App) {
    let [header, body, notice, footer] =
        Layout::vertical([Constraint::Length(1), Constraint::Min(3), Constraint::Length(1), Constraint::Length(1)]).areas(area);
    let ok = app.entries.iter().filter(|e| e.error.is_none()).count();
    f.render_widget(
        Paragraph::new(Line::from(vec![
            Span::styled(" esker ", Style::new().bold().fg(Color::Black).bg(Color::Cyan)),
            Span::raw(format!(" scenarios in {}: {} ({} invalid)", app.dir.display(), app.entries.len(), app.entries.len() - ok)),
        ])),
        header,
    );
    let list_w = (area.width * 9 / 20).clamp(20, 52);
    let [left, right] = Layout::horizontal([Constraint::Length(list_w), Constraint::Min(10)]).areas(body);
    // Inside the borders, less the highlight symbol's column.
    let inner = left.width.saturating_sub(3) as usize;
    let rows = app.rows();
    let items: Vec<ListItem> = rows
        .iter()
        .map(|r| match r {
            Row::Header(g) => ListItem::new(Line::from(Span::styled(
                if g.is_empty() { group_title(g).to_string() } else { format!("{g}/") },
                Style::new().bold().fg(Color::Cyan),
            ))),
            Row::Entry(k) => ListItem::new(entry_line(&app.entries[*k], inner, app.cores)),
        })
        .collect();
    let list = List::new(items)
        .block(Block::bordered().title(" scenarios "))
        .highlight_style(Style::new().add_modifier(Modifier::REVERSED))
        .highlight_symbol("▸");
    let mut state = ListState::default().with_selected(app.selected_row());
    f.render_stateful_widget(list, left, &mut state);

    let mut lines: Vec<Line> = Vec::new();
    match app.entries.get(app.selected) {
        None => {
            lines.push(Line::from(format!("No scenario files (*.ron) in {}.", app.dir.display())));
            lines.push(Line::from("Start esker from the repository root, or name a folder: esker tui FOLDER"));
        }
        Some(e) => {
            lines.push(Line::from(Span::styled(e.name.clone(), Style::new().bold())));
            lines.push(Line::from(Span::styled(e.path.display().to_string(), Style::new().fg(Color::DarkGray))));
            lines.push(Line::from(""));
            if !e.description.is_empty() {
                lines.push(Line::from(e.description.clone()));
                lines.push(Line::from(""));
            }
            if !e.modules.is_empty() {
                lines.push(Line::from(vec![Span::styled("modules: ", Style::new().bold()), Span::raw(e.modules.join(", "))]));
            }
            if !e.stages.is_empty() {
                lines.push(Line::from(vec![Span::styled("stages:  ", Style::new().bold()), Span::raw(e.stages.join(", "))]));
            }
            match &e.error {
                Some(err) => {
                    lines.push(Line::from(Span::styled("does not validate:", Style::new().bold().fg(Color::Red))));
                    for l in err.lines() {
                        lines.push(Line::from(Span::styled(l.to_string(), Style::new().fg(Color::Red))));
                    }
                }
                None => {
                    cost_lines(&mut lines, &e.estimate, app.cores);
                    lines.push(Line::from(""));
                    if app.confirm.as_ref() == Some(&e.path) {
                        lines.push(Line::from(Span::styled("Enter or y to start it, any other key cancels", Style::new().bold().fg(Color::Red))));
                    } else if e.estimate.needs_confirmation(app.cores) {
                        lines.push(Line::from(Span::styled("Enter, then Enter again (or y) to run: over an hour", Style::new().fg(Color::Yellow))));
                    } else {
                        lines.push(Line::from(Span::styled("Enter to run", Style::new().fg(Color::Green))));
                    }
                }
            }
        }
    }
    f.render_widget(Paragraph::new(lines).wrap(Wrap { trim: false }).block(Block::bordered().title(" details ")), right);
    match &app.notice {
        Some(n) => f.render_widget(Paragraph::new(Span::styled(n.clone(), Style::new().fg(Color::Yellow))), notice),
        None => f.render_widget(
            Paragraph::new(Span::styled(format!("time estimates {}; long: over {} min", rate_legend(app.cores), LONG_S / 60.0), Style::new().fg(Color::DarkGray))),
            notice,
        ),
    }
    f.render_widget(
        Paragraph::new(hints(&[("↑↓", "select"), ("Enter", "run"), ("r", "reload"), ("?", "help"), ("q", "quit")])),
        footer,
    );
}

/// The short cost of an entry for the list: its wall time, `file` (grains read from a
/// file, time step unknown), `—` (no grains) or `?`.
pub fn cost_cell(e: &Estimate, cores: usize) -> String {
    match e.wall_s(cores) {
        Some(s) => fmt_wall(s),
        None => match &e.grains {
            GrainCount::None => "—".into(),
            GrainCount::FromFile(_) => "file".into(),
            _ => "?".into(),
        },
    }
}

/// The colour of an entry's cost: red when starting it asks for confirmation, yellow
/// when it is long, grey otherwise.
pub fn cost_style(e: &Estimate, cores: usize) -> Style {
    if e.needs_confirmation(cores) {
        Style::new().fg(Color::Red).bold()
    } else if e.is_long(cores) {
        Style::new().fg(Color::Yellow)
    } else {
        Style::new().fg(Color::DarkGray)
    }
}

/// Keeps the first `w` characters of `s`, ending in `…` when cut.
fn truncate(s: &str, w: usize) -> String {
    if s.chars().count() <= w {
        s.to_string()
    } else {
        let mut t: String = s.chars().take(w.saturating_sub(1)).collect();
        t.push('…');
        t
    }
}

/// One entry of the list, `width` columns: mark, name, grain count (when there is room)
/// and cost, right-aligned.
fn entry_line(e: &ScenarioEntry, width: usize, cores: usize) -> Line<'static> {
    let bad = e.error.is_some();
    let (mark, mark_style) = if bad { ("✗ ", Style::new().fg(Color::Red)) } else { ("✓ ", Style::new().fg(Color::Green)) };
    let cost = if bad { String::new() } else { cost_cell(&e.estimate, cores) };
    let grains = match (&e.estimate.grains, bad) {
        (_, true) => String::new(),
        (g, false) => g.value().map(fmt_count_short).unwrap_or_default(),
    };
    // 2 columns for the mark, then a space and 6 for the cost, a space and 4 for the count
    // when the name keeps at least 16.
    let show_grains = width >= 2 + 16 + 5 + 7;
    let name_w = width.saturating_sub(2 + 7 + if show_grains { 5 } else { 0 });
    let name = truncate(&e.name, name_w);
    let mut spans = vec![
        Span::styled(mark, mark_style),
        Span::styled(format!("{name:<name_w$}"), if bad { Style::new().fg(Color::Red) } else { Style::new() }),
    ];
    if show_grains {
        spans.push(Span::styled(format!(" {grains:>4}"), Style::new().fg(Color::DarkGray)));
    }
    spans.push(Span::styled(format!(" {cost:>6}"), cost_style(&e.estimate, cores)));
    Line::from(spans)
}

/// The grain count and cost lines of the details pane.
fn cost_lines(lines: &mut Vec<Line>, e: &Estimate, cores: usize) {
    let grains = match &e.grains {
        GrainCount::None => "none (no grain source: a continuum model)".to_string(),
        GrainCount::Exact(n) => fmt_count(*n),
        GrainCount::About(n) => format!("≈ {}", fmt_count(*n)),
        GrainCount::FromFile(f) => format!("from file {f}"),
        GrainCount::Unknown(why) => format!("unknown ({why})"),
    };
    lines.push(Line::from(vec![Span::styled("grains:  ", Style::new().bold()), Span::raw(grains)]));
    let Some(ps) = e.particle_steps() else {
        if e.grains != GrainCount::None {
            lines.push(Line::from(vec![
                Span::styled("cost:    ", Style::new().bold()),
                Span::raw("not estimated (no grain count or time step without building the scene)"),
            ]));
        }
        return;
    };
    let (dt, from) = match &e.time_step {
        Some((dt, StepSource::Given)) => (*dt, "integration.time_step".to_string()),
        Some((dt, StepSource::Eq13 { safety_factor, youngs_modulus })) => {
            (*dt, format!("Eq 13, ε = {}, E = {youngs_modulus:e} Pa", fmt_num(*safety_factor)))
        }
        None => return,
    };
    lines.push(Line::from(vec![
        Span::styled("cost:    ", Style::new().bold()),
        Span::raw(format!("{} particle-steps (N·T/Δt)", fmt_num(ps))),
    ]));
    lines.push(Line::from(vec![Span::styled("Δt:      ", Style::new().bold()), Span::raw(format!("{} s ({from})", fmt_num(dt)))]));
    if !e.preparations.is_empty() {
        let names: Vec<String> = e.preparations.iter().map(|p| p.path.display().to_string()).collect();
        lines.push(Line::from(vec![
            Span::styled("prepare: ", Style::new().bold()),
            Span::raw(format!("+ {} particle-steps first (not stored yet): {}", fmt_num(e.preparation_steps()), names.join(", "))),
        ]));
    }
    if let Some(s) = e.wall_s(cores) {
        let mut spans = vec![
            Span::styled("time:    ", Style::new().bold()),
            Span::styled(format!("≈ {}", fmt_wall(s)), cost_style(e, cores)),
            Span::raw(format!(" on {} core{}", cores.max(1), if cores > 1 { "s" } else { "" })),
        ];
        if e.is_long(cores) {
            spans.push(Span::raw(" "));
            let bg = if e.needs_confirmation(cores) { Color::Red } else { Color::Yellow };
            spans.push(Span::styled(" long ", Style::new().bold().fg(Color::Black).bg(bg)));
        }
        lines.push(Line::from(spans));
    }
}

