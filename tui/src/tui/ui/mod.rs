//! Drawing the [`App`] into any ratatui [`Frame`]: the scenario browser ([`browser`]),
//! the run screen ([`run`]: the time series with the steady-state band in [`series`],
//! the x–z cross-section of the grains in [`grains`], the profiles of continuum models
//! in [`profiles`], the status line) and the help overlay ([`help`]).
//!
//! Everything here is a pure function of the state, so tests draw into `TestBackend`.
//!
//! This file holds the entry point [`draw`] (which also refuses a terminal too small to
//! lay anything out in), the number and duration formats every screen shares, and the
//! small pieces of the screens' frames: the key hints of the footers and the bordered
//! message a panel shows when it has nothing to draw. The items of the submodules keep
//! their paths `ui::…` through the re-exports below.

use ratatui::layout::Rect;
use ratatui::style::{Color, Style, Stylize};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph, Wrap};
use ratatui::Frame;

pub mod browser;
mod grains;
mod help;
mod profiles;
mod run;
mod series;

pub use grains::*;
pub use profiles::*;
pub use series::*;

use super::app::App;
use help::draw_help;
use run::draw_run;

/// Smallest size the screens are laid out for (the SSH default).
pub const MIN_SIZE: (u16, u16) = (80, 24);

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

fn message(f: &mut Frame, area: Rect, title: &str, text: &str) {
    f.render_widget(
        Paragraph::new(text.to_string()).wrap(Wrap { trim: true }).fg(Color::DarkGray).block(Block::bordered().title(title.to_string())),
        area,
    );
}
