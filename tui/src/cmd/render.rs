//! `esker render DIR... [--frame K,...|--time T,...] [--field NAME] [--arrows VECTOR]
//! [--background CELL_FIELD] [--columns C] [--out FILE.png] [--width PX] [--range LO,HI]`:
//! a run's channel cross-section as a PNG (the paper's Figs 6, 9, 10 and 11), without
//! ParaView.
//!
//! Grains are discs of their own radius in an orthographic x-z projection (the viewer
//! looks along +y), drawn back to front so that a nearer grain (smaller y) hides those
//! behind it, coloured by a point field of the frame (default `vertical_displacement`;
//! a vector field by its length), with a colour bar and the ice wall at its height at
//! the frame's time (`wall_position` in observables.csv, the frame's time from
//! series.pvd). A sweep folder (`esker sweep --out DIR`: `DIR/runs/<label>=<value>/`)
//! gives one panel per run, in the order of the swept value, on common axes and one
//! colour scale; several folders give their panels in the order given.
//!
//! Several frames (`--frame 1,3,5`) or times (`--time 0.5,1.5`, the nearest frame of
//! each run) give one panel per frame and run: a row per frame, a column per run (Fig 11:
//! the displacement at several times for the three gradients). `--arrows fluid_force`
//! draws a vector field of the frame (a 3-component field, or the scalars `NAME_x`,
//! `NAME_z`) as arrows from the grains' centres, its x and z components, on one scale
//! with a legend arrow above each panel; `--background fluid_pressure` draws a cell field
//! of the run's fluid grid (`snapshots/fluid_K.vti`, averaged along y) under the grains,
//! which are then outlines, and the colour bar is that field's (Fig 10).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use esker_analysis::fluid_grid::{fluid_frame, read_fluid_grid};
use esker_analysis::frames::{frame_times, grain_frames, read_frame, Fields, Frame};
use esker_analysis::run_folder::read_summary;
use esker_analysis::table::{parse_lenient, read_observable_columns};
use esker_analysis::units::{axis_label, field_unit};
use rayon::prelude::*;

use crate::figures::{drawn_arrow, sections_png, visible_grains, ArrowScale, GrainPanel, Sections};
use crate::CmdResult;

/// What `esker render` is asked for.
pub struct RenderOptions<'a> {
    /// Run folders or sweep folders, their panels in this order.
    pub dirs: &'a [PathBuf],
    /// Frame numbers, one row of panels each (empty, and no `times`: each run's last).
    pub frames: &'a [usize],
    /// Times, s: each run's frame nearest to each, one row of panels each.
    pub times: &'a [f64],
    /// The point field that colours the grains.
    pub field: &'a str,
    /// A vector field drawn as arrows (a 3-component field, or `NAME_x` and `NAME_z`).
    pub arrows: Option<&'a str>,
    /// Arrow length, m of the figure per unit of the arrows' field (default: the 95th
    /// percentile of the arrows' lengths is drawn one mean grain diameter long).
    pub arrow_scale: Option<f64>,
    /// A cell field of the fluid grid drawn under the grains.
    pub background: Option<&'a str>,
    /// Panels per row (default: one per run when several frames or times are asked,
    /// else 1).
    pub columns: Option<usize>,
    /// The PNG (default: `DIR/section_<field>.png`).
    pub out: Option<&'a Path>,
    /// Image width, px.
    pub width: u32,
    /// Values at the ends of the colour map (default: the smallest and largest).
    pub range: Option<(f64, f64)>,
    /// Panel titles, one per run in the order drawn (empty: the scenario's name or the
    /// sweep table's `label = value unit`).
    pub labels: &'a [String],
}

/// Which frame of a run a row of panels shows.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Pick {
    /// The last frame.
    Last,
    /// Frame K.
    Frame(usize),
    /// The frame nearest to this time, s.
    Time(f64),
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

/// The frame of `run` that `pick` names: its number and file.
fn pick_frame(run: &Run, pick: Pick) -> Result<(usize, PathBuf)> {
    let frames = grain_frames(&run.dir)?;
    let have = || frames.iter().map(|f| f.0.to_string()).collect::<Vec<_>>().join(", ");
    match pick {
        Pick::Last => Ok(frames.last().cloned().expect("grain_frames is never empty")),
        Pick::Frame(k) => frames
            .iter()
            .find(|f| f.0 == k)
            .cloned()
            .ok_or_else(|| anyhow!("{}: no frame {k} (frames: {})", run.dir.join("snapshots").display(), have())),
        Pick::Time(t) => {
            let times: Vec<(f64, PathBuf)> = frame_times(&run.dir).into_iter().filter(|(_, p)| frames.iter().any(|f| f.1.ends_with(p))).collect();
            let (_, file) = times
                .iter()
                .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
                .ok_or_else(|| anyhow!("{}: no grain frame times (--time needs the run's series.pvd; --frame picks by number: {})", run.dir.join("series.pvd").display(), have()))?;
            Ok(frames.iter().find(|f| f.1.ends_with(file)).cloned().expect("filtered above"))
        }
    }
}

/// The x and z components of the vector field `name` of a frame: a 3-component field, or
/// the scalars `NAME_x` and `NAME_z`; an error lists the frame's fields.
fn vector_xz(f: &Frame, name: &str) -> Result<Vec<[f64; 2]>> {
    if f.fields.iter().any(|n| n == name) {
        let a = f.array(name)?;
        if a.components != 3 {
            bail!("{}: point field `{name}` has {} components; arrows need a vector (3, or `{name}_x` and `{name}_z`)", f.path.display(), a.components);
        }
        return Ok(a.values.chunks_exact(3).map(|c| [c[0], c[2]]).collect());
    }
    let (x, z) = (format!("{name}_x"), format!("{name}_z"));
    if f.fields.contains(&x) && f.fields.contains(&z) {
        let (fx, fz) = (f.scalar(&x)?, f.scalar(&z)?);
        return Ok(fx.iter().zip(fz).map(|(a, b)| [*a, *b]).collect());
    }
    bail!("{}: no vector field `{name}` (nor `{x}` and `{z}`) for the arrows; fields: {}", f.path.display(), f.fields.join(", "))
}

/// The unit of a vector field drawn as arrows (its own, or that of its x component).
fn vector_unit(name: &str) -> &'static str {
    field_unit(name).or_else(|| field_unit(&format!("{name}_x"))).unwrap_or("")
}

/// One panel as read: the panel, a line for the report, the colour field's components
/// (3: the panel shows its length).
struct Drawn {
    panel: GrainPanel,
    note: String,
    components: usize,
}

/// A run's panel at `pick`: the frame, its field, the wall, the arrows and background
/// the options ask for.
fn panel(run: &Run, pick: Pick, o: &RenderOptions<'_>) -> Result<Drawn> {
    let (k, path) = pick_frame(run, pick)?;
    let f = read_frame(&path, Fields::All)?;
    let (value, components) = if o.background.is_some() {
        (vec![f64::NAN; f.len()], 1)
    } else {
        let a = f.array(o.field)?;
        let value: Vec<f64> = match a.components {
            1 => a.values.clone(),
            3 => a.values.chunks_exact(3).map(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt()).collect(),
            n => bail!("{}: point field `{}` has {n} components (1 or 3 can be drawn)", path.display(), o.field),
        };
        (value, a.components)
    };
    let arrows = match o.arrows {
        Some(name) => vector_xz(&f, name)?,
        None => Vec::new(),
    };
    let background = match o.background {
        Some(name) => read_fluid_grid(&fluid_frame(&run.dir, k)?)?.xz_mean(name)?,
        None => Vec::new(),
    };
    let rel = path.strip_prefix(&run.dir).unwrap_or(&path).to_path_buf();
    let time = frame_times(&run.dir).into_iter().find(|(_, p)| *p == rel).map(|(t, _)| t);
    let wall = time.and_then(|t| wall_at(&run.dir, t));
    let when = time.map(|t| format!(", t = {} s", if t == 0.0 || t >= 0.01 { format!("{t:.3}") } else { format!("{t:.2e}") })).unwrap_or_default();
    let mut note = format!(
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
    if let Some(name) = o.background {
        note += &format!(", `{name}` of {} fluid cells", background.len());
    }
    let panel = GrainPanel {
        title: format!("{}: frame {k}{when}", run.title),
        centres: f.points.clone(),
        radius: f.radius()?.to_vec(),
        value,
        wall,
        arrows,
        background,
    };
    Ok(Drawn { panel, note, components })
}

/// The arrows' scale: `--arrow-scale`, else the 95th percentile of the arrows' lengths
/// drawn one mean grain diameter long; the legend arrow a round value near that percentile.
fn arrow_scale(panels: &[GrainPanel], name: &str, given: Option<f64>) -> ArrowScale {
    let mut lengths: Vec<f64> =
        panels.iter().flat_map(|p| p.arrows.iter().map(|v| v[0].hypot(v[1]))).filter(|l| l.is_finite() && *l > 0.0).collect();
    lengths.sort_by(f64::total_cmp);
    let typical = lengths.get(((lengths.len() as f64 * 0.95) as usize).min(lengths.len().saturating_sub(1))).copied().unwrap_or(1.0);
    let radii: Vec<f64> = panels.iter().flat_map(|p| p.radius.iter().copied()).filter(|r| r.is_finite()).collect();
    let mean_r = if radii.is_empty() { 0.01 } else { radii.iter().sum::<f64>() / radii.len() as f64 };
    let fitted = ArrowScale::fit(typical, 2.0 * mean_r, vector_unit(name), name);
    match given {
        Some(m) => ArrowScale::new(m, fitted.legend_value, vector_unit(name), name),
        None => fitted,
    }
}

/// `esker render`.
pub fn render(o: &RenderOptions<'_>) -> CmdResult {
    let started = Instant::now();
    let Some(first) = o.dirs.first() else { bail!("no run or sweep folder given") };
    if o.columns == Some(0) {
        bail!("--columns 0: at least one panel per row");
    }
    if let Some(m) = o.arrow_scale.filter(|m| !(m.is_finite() && *m > 0.0)) {
        bail!("--arrow-scale {m}: the arrows' length per unit must be a positive number of metres");
    }
    let mut runs: Vec<Run> = o.dirs.iter().map(|d| runs_of(d)).collect::<Result<Vec<_>>>()?.into_iter().flatten().collect();
    if !o.labels.is_empty() {
        if o.labels.len() != runs.len() {
            bail!(
                "{} --label for {} runs ({}): give one title per run, in the order they are drawn",
                o.labels.len(),
                runs.len(),
                runs.iter().map(|r| r.dir.display().to_string()).collect::<Vec<_>>().join(", ")
            );
        }
        for (r, l) in runs.iter_mut().zip(o.labels) {
            r.title = l.clone();
        }
    }
    let picks: Vec<Pick> = if !o.frames.is_empty() {
        o.frames.iter().map(|&k| Pick::Frame(k)).collect()
    } else if !o.times.is_empty() {
        o.times.iter().map(|&t| Pick::Time(t)).collect()
    } else {
        vec![Pick::Last]
    };
    let cells: Vec<(Pick, &Run)> = picks.iter().flat_map(|&p| runs.iter().map(move |r| (p, r))).collect();
    let drawn: Vec<Drawn> = cells.par_iter().map(|(p, r)| panel(r, *p, o)).collect::<Result<_>>()?;
    let read_s = started.elapsed().as_secs_f64();
    let (name, unit) = match o.background {
        Some(bg) => (bg.to_string(), field_unit(bg)),
        None => (if drawn.iter().any(|d| d.components == 3) { format!("|{}|", o.field) } else { o.field.to_string() }, field_unit(o.field)),
    };
    let (panels, notes): (Vec<GrainPanel>, Vec<String>) = drawn.into_iter().map(|d| (d.panel, d.note)).unzip();
    let columns = o.columns.unwrap_or(if picks.len() > 1 && runs.len() > 1 { runs.len() } else { 1 });
    let arrows = o.arrows.map(|name| arrow_scale(&panels, name, o.arrow_scale));
    let mut fig = Sections { quantity: axis_label(&name, unit), range: o.range, width: o.width, columns, arrows, panels, bar_factor: 1.0 };
    // Pressures of 10 kPa and more read better in kPa (Fig 9: up to ~1e5 Pa).
    let (lo, hi) = fig.value_range();
    if unit == Some("Pa") && lo.abs().max(hi.abs()) >= 1e4 {
        fig.bar_factor = 1e-3;
        fig.quantity = axis_label(&name, Some("kPa"));
    }
    let stem = match (o.background, o.arrows) {
        (Some(bg), Some(a)) => format!("{bg}_{a}"),
        (Some(bg), None) => bg.to_string(),
        (None, Some(a)) => format!("{}_{a}", o.field),
        (None, None) => o.field.to_string(),
    };
    let out = o.out.map(Path::to_path_buf).unwrap_or_else(|| first.join(format!("section_{stem}.png")));
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    }
    let draw = Instant::now();
    let ((w, h), layouts) = sections_png(&out, &fig)?;
    // Where each panel's plot lies in the image, for whoever annotates the figure.
    for ((n, lay), p) in notes.iter().zip(&layouts).zip(&fig.panels) {
        let (l, t, r, b) = lay.pixels;
        match o.arrows {
            Some(name) => {
                let seen = visible_grains(p, lay);
                let nonzero: Vec<bool> = p.arrows.iter().map(|v| drawn_arrow(*v)).collect();
                let drawn = nonzero.iter().zip(&seen).filter(|(a, s)| **a && **s).count();
                let hidden = nonzero.iter().filter(|a| **a).count() - drawn;
                println!("{n}, {drawn} arrows (the seen grains with a non-zero x-z `{name}`; {hidden} more behind nearer grains)");
            }
            None => println!("{n}"),
        }
        println!(
            "  plot pixels x {l}..{r}, y {t}..{b}: x {:.4} to {:.4} m, z {:.4} to {:.4} m ({:.1} px/m)",
            lay.x.0,
            lay.x.1,
            lay.z.0,
            lay.z.1,
            lay.scale()
        );
    }
    let (bx0, bt, bx1, bb) = fig.colour_bar();
    // Values in the colour bar's unit from here on.
    let (lo, hi) = (lo * fig.bar_factor, hi * fig.bar_factor);
    println!("colour bar pixels x {bx0}..{bx1}, y {bt}..{bb}: {lo:.4e} at the bottom to {hi:.4e} at the top");
    if let (Some(a), Some(name)) = (&fig.arrows, o.arrows) {
        let unit = match vector_unit(name) {
            "" | "1" => "unit",
            u => u,
        };
        println!("arrows: {:.4e} m per {unit} ({name}), legend arrow {}", a.metres_per_unit, a.legend);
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
