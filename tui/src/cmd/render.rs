//! `esker render DIR [--frame K] [--field NAME] [--out FILE.png] [--width PX] [--range LO,HI]`:
//! a run's channel cross-section as a PNG (the paper's Fig 6), without ParaView.
//!
//! Grains are discs of their own radius in an orthographic x-z projection (the viewer
//! looks along +y), drawn back to front so that a nearer grain (smaller y) hides those
//! behind it, coloured by a point field of the frame (default `vertical_displacement`;
//! a vector field by its length), with a colour bar and the ice wall at its height at
//! the frame's time (`wall_position` in observables.csv, the frame's time from
//! series.pvd). A sweep folder (`esker sweep --out DIR`: `DIR/runs/<label>=<value>/`)
//! gives one panel per run, in the order of the swept value, on common axes and one
//! colour scale.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use esker_analysis::frames::{frame_times, grain_frames, read_frame, Fields};
use esker_analysis::run_folder::read_summary;
use esker_analysis::table::{parse_lenient, read_observable_columns};
use esker_analysis::units::{axis_label, field_unit};
use rayon::prelude::*;

use crate::figures::{sections_png, GrainPanel, Sections};
use crate::CmdResult;

/// What `esker render` is asked for.
pub struct RenderOptions<'a> {
    /// A run folder or a sweep folder.
    pub dir: &'a Path,
    /// The frame number (default: each run's last).
    pub frame: Option<usize>,
    /// The point field that colours the grains.
    pub field: &'a str,
    /// The PNG (default: `DIR/section_<field>.png`).
    pub out: Option<&'a Path>,
    /// Image width, px.
    pub width: u32,
    /// Values at the ends of the colour map (default: the smallest and largest).
    pub range: Option<(f64, f64)>,
}

/// A run to draw: its folder and its panel's title prefix.
struct Run {
    dir: PathBuf,
    title: String,
}

/// The runs of `dir`: itself when it is a run folder (it has `snapshots/`), else the
/// run folders of a sweep (`dir/runs/*`) ordered by the swept value.
fn runs_of(dir: &Path) -> Result<Vec<Run>> {
    if !dir.is_dir() {
        bail!("{}: no such folder", dir.display());
    }
    if dir.join("snapshots").is_dir() || !dir.join("runs").is_dir() {
        let title = read_summary(dir)
            .and_then(|v| v["scenario"].as_str().map(str::to_string))
            .unwrap_or_else(|| dir.display().to_string());
        return Ok(vec![Run { dir: dir.to_path_buf(), title }]);
    }
    let runs = dir.join("runs");
    let mut found: Vec<(f64, String, PathBuf)> = std::fs::read_dir(&runs)
        .with_context(|| format!("cannot read {}", runs.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .filter_map(|p| {
            let name = p.file_name()?.to_str()?.to_string();
            let (label, value) = name.split_once('=')?;
            Some((value.parse().ok()?, label.to_string(), p))
        })
        .collect();
    if found.is_empty() {
        bail!("{}: no run folders (<label>=<value>)", runs.display());
    }
    found.sort_by(|a, b| a.0.total_cmp(&b.0));
    let titles = sweep_titles(dir, &found);
    Ok(found.into_iter().zip(titles).map(|((_, _, p), title)| Run { dir: p, title }).collect())
}

/// Panel titles for a sweep's runs (sorted by value): `N = 2.5 kPa` from the sweep's
/// table (`sweep.csv`, values in the sweep's unit) when it matches the folders, else
/// the folder's `label = value` in the scenario's units.
fn sweep_titles(dir: &Path, runs: &[(f64, String, PathBuf)]) -> Vec<String> {
    let raw: Vec<String> = runs.iter().map(|(v, l, _)| format!("{l} = {v}")).collect();
    let Ok(table) = std::fs::read_to_string(dir.join("sweep.csv")).map_err(anyhow::Error::from).and_then(|t| parse_lenient(&t)) else {
        return raw;
    };
    let (Some(head), label) = (table.header.first(), &runs[0].1) else { return raw };
    let n = label.chars().count();
    let unit: String = head.chars().skip(n + 1).collect();
    let shown: String = head.chars().take(n).collect();
    let mut values: Vec<f64> = table.rows.iter().filter_map(|r| r.first().copied()).collect();
    values.sort_by(f64::total_cmp);
    let scale = values.first().zip(runs.first()).map(|(p, r)| p / r.0);
    let consistent = values.len() == runs.len()
        && scale.is_some_and(|s| s.is_finite() && values.iter().zip(runs).all(|(p, r)| (p - s * r.0).abs() <= 1e-9 * p.abs().max(1e-300)));
    if !consistent {
        return raw;
    }
    values.iter().map(|p| format!("{shown} = {p} {unit}").trim_end().to_string()).collect()
}

/// The height of the ice wall at time `t` (the sample nearest `t` of `wall_position`),
/// if the run has an ice wall.
fn wall_at(run: &Path, t: f64) -> Option<f64> {
    let (header, cols) = read_observable_columns(&run.join("observables.csv")).ok()?;
    let c = header.iter().position(|h| h == "wall_position")?;
    cols[c].iter().min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs())).map(|p| p.1)
}

/// A run's panel: the frame, its field, the wall; a line for the report; the field's
/// components (3: the panel shows its length).
fn panel(run: &Run, frame: Option<usize>, field: &str) -> Result<(GrainPanel, String, usize)> {
    let frames = grain_frames(&run.dir)?;
    let (k, path) = match frame {
        None => frames.last().cloned().expect("grain_frames is never empty"),
        Some(k) => frames.iter().find(|f| f.0 == k).cloned().ok_or_else(|| {
            let have: Vec<String> = frames.iter().map(|f| f.0.to_string()).collect();
            anyhow!("{}: no frame {k} (frames: {})", run.dir.join("snapshots").display(), have.join(", "))
        })?,
    };
    let f = read_frame(&path, Fields::Only(&["radius", field]))?;
    let a = f.array(field)?;
    let value: Vec<f64> = match a.components {
        1 => a.values.clone(),
        3 => a.values.chunks_exact(3).map(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt()).collect(),
        n => bail!("{}: point field `{field}` has {n} components (1 or 3 can be drawn)", path.display()),
    };
    let rel = path.strip_prefix(&run.dir).unwrap_or(&path).to_path_buf();
    let time = frame_times(&run.dir).into_iter().find(|(_, p)| *p == rel).map(|(t, _)| t);
    let wall = time.and_then(|t| wall_at(&run.dir, t));
    let when = time.map(|t| format!(", t = {} s", if t == 0.0 || t >= 0.01 { format!("{t:.3}") } else { format!("{t:.2e}") })).unwrap_or_default();
    let note = format!(
        "{} ({}): frame {k}{when}, {} grains{}",
        run.title,
        run.dir.display(),
        f.len(),
        match (wall, time) {
            (Some(w), _) => format!(", ice wall at z = {w:.4} m"),
            (None, None) => ", no wall drawn (the frame's time is not in series.pvd)".into(),
            (None, Some(_)) => ", no ice wall".into(),
        }
    );
    let panel = GrainPanel {
        title: format!("{}: frame {k}{when}", run.title),
        centres: f.points.clone(),
        radius: f.radius()?.to_vec(),
        value,
        wall,
    };
    Ok((panel, note, a.components))
}

/// `esker render`.
pub fn render(o: &RenderOptions<'_>) -> CmdResult {
    let started = Instant::now();
    let runs = runs_of(o.dir)?;
    let drawn: Vec<(GrainPanel, String, usize)> = runs.par_iter().map(|r| panel(r, o.frame, o.field)).collect::<Result<_>>()?;
    let read_s = started.elapsed().as_secs_f64();
    let name = if drawn.iter().any(|d| d.2 == 3) { format!("|{}|", o.field) } else { o.field.to_string() };
    let (panels, notes): (Vec<GrainPanel>, Vec<String>) = drawn.into_iter().map(|(p, note, _)| (p, note)).unzip();
    let fig = Sections { quantity: axis_label(&name, field_unit(o.field)), range: o.range, width: o.width, panels };
    let out = o.out.map(Path::to_path_buf).unwrap_or_else(|| o.dir.join(format!("section_{}.png", o.field)));
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    }
    let draw = Instant::now();
    let ((w, h), layouts) = sections_png(&out, &fig)?;
    let (lo, hi) = fig.value_range();
    // Where each panel's plot lies in the image, for whoever annotates the figure.
    for (n, lay) in notes.iter().zip(&layouts) {
        let (l, t, r, b) = lay.pixels;
        println!("{n}");
        println!(
            "  plot pixels x {l}..{r}, y {t}..{b}: x {:.4} to {:.4} m, z {:.4} to {:.4} m ({:.1} px/m)",
            lay.x.0,
            lay.x.1,
            lay.z.0,
            lay.z.1,
            lay.scale()
        );
    }
    println!(
        "{} ({w} × {h} px, {} panel{}): {} from {lo:.4e} to {hi:.4e}; read in {read_s:.2} s, drawn in {:.2} s",
        out.display(),
        fig.panels.len(),
        if fig.panels.len() == 1 { "" } else { "s" },
        fig.quantity,
        draw.elapsed().as_secs_f64()
    );
    Ok(0)
}

/// Parses `--range LO,HI`.
pub fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s.split_once(',').ok_or_else(|| format!("`{s}`: expected LO,HI, e.g. -0.3,0"))?;
    let (a, b): (f64, f64) = (a.trim().parse().map_err(|_| format!("`{a}` is not a number"))?, b.trim().parse().map_err(|_| format!("`{b}` is not a number"))?);
    if b <= a || a.is_nan() || b.is_nan() {
        return Err(format!("`{s}`: HI must be larger than LO"));
    }
    Ok((a, b))
}
