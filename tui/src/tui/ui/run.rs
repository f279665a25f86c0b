//! The run screen: a header (the scenario, the model and its grain count, a badge with
//! the phase of the run, the view shown), the main area, a two-line status and a footer
//! of the keys that act now.
//!
//! The main area depends on the [`View`]: the overview puts the two time series
//! ([`super::series`]) on the left and the cross-section of the grains
//! ([`super::grains`]) on the right, or the profiles along s ([`super::profiles`]) for a
//! continuum model; the other views show one of these full size, or say why the scene
//! has nothing to show there.
//!
//! The status line's first line tells where the run is (time, stage, time step, steps/s
//! over a trailing window, time left); the second tells how it ended once it has, a
//! notice when there is one, and otherwise the kinetic energy, the largest overlap, the
//! fluid residuals, the grain-steps/s and the output folder.

use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style, Stylize};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;
use ratatui::Frame;

use esker_core::runner::RunStatus;

use super::super::app::{App, Phase, RunView, View};
use super::{draw_grains, draw_profiles, draw_series_pair, fmt_duration, fmt_num, hints, message, MIN_SIZE};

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

pub(super) fn draw_run(f: &mut Frame, area: Rect, app: &App, run: &RunView) {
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
