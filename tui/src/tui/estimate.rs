//! What a scenario will cost, told without building it: its grain count (from the grain
//! source, following `Prepared` and `Tiled` sources to the scenarios they come from) and
//! its particle-steps, grains × total stage duration / time step, turned into wall time
//! at a nominal rate ([`RATE_PER_CORE`]). The browser shows it so that the hours-long
//! paper runs are not one keypress away from the one-minute quick ones unannounced.
//!
//! The time step is `integration.time_step` when the scenario sets one, else the paper's
//! Eq 13 critical step Δt = ε·sqrt(m_min / k_max), with ε = `integration.safety_factor`,
//! m_min the mass of the smallest grain (smallest radius, lightest density) and k_max =
//! π E (r_i + r_j) / 4 for two of the largest grains (π E r_max / 2, the Hookean–Coulomb
//! law's largest stiffness), E the contact module's `youngs_modulus` ([`DEFAULT_YOUNGS`]
//! when none is given). Fluid modules that shorten the step further are not counted, so
//! the estimate errs short for them.

use std::path::{Path, PathBuf};

use esker_core::scenario::{GrainSource, LoadedScenario, Scenario};

/// Nominal speed of the DEM kernel, particle-steps per wall second on one core: the
/// figure the browser converts particle-steps with (a Skylake-SP core does about twice
/// that on the paper's scene; small scenes scale worse over cores).
pub const RATE_PER_CORE: f64 = 3e6;

/// Young's modulus assumed when no module names one, Pa (the paper's Table 1).
pub const DEFAULT_YOUNGS: f64 = 7e8;

/// Wall seconds over which an entry is marked long in the browser.
pub const LONG_S: f64 = 30.0 * 60.0;

/// Wall seconds over which Enter asks for confirmation before starting the run.
pub const CONFIRM_S: f64 = 3600.0;

/// How many `Prepared` / `Tiled` links are followed before giving up (a guard against
/// chains that loop back; loops are also caught by the files already visited).
pub const MAX_DEPTH: usize = 8;

/// The grains of a scene, as far as the browser can tell without building it.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum GrainCount {
    /// No grain source (a continuum model).
    #[default]
    None,
    /// Exactly this many.
    Exact(u64),
    /// About this many (a tiled packing, a prepared bed with a flank cut out of it).
    About(u64),
    /// Read from this file; the count is not known without reading it whole.
    FromFile(String),
    /// Not known, and why (a preparation that does not load, a loop of preparations).
    Unknown(String),
}

impl GrainCount {
    /// The count, exact or approximate, when known.
    pub fn value(&self) -> Option<u64> {
        match self {
            GrainCount::Exact(n) | GrainCount::About(n) => Some(*n),
            _ => None,
        }
    }

    fn about(self) -> Self {
        match self {
            GrainCount::Exact(n) => GrainCount::About(n),
            other => other,
        }
    }

    fn scaled(self, k: u64) -> Self {
        match self {
            GrainCount::Exact(n) | GrainCount::About(n) => GrainCount::About(n.saturating_mul(k)),
            other => other,
        }
    }
}

/// A preparation that must run first because neither its cache entry nor a shipped
/// packing holds its final state.
#[derive(Debug, Clone, PartialEq)]
pub struct PrepCost {
    /// The preparation scenario file.
    pub path: PathBuf,
    /// Its particle-steps, when known.
    pub particle_steps: Option<f64>,
}

/// Where the time step of an estimate comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum StepSource {
    /// `integration.time_step`.
    Given,
    /// Eq 13 with this safety factor ε and Young's modulus E, Pa.
    Eq13 {
        /// ε.
        safety_factor: f64,
        /// E.
        youngs_modulus: f64,
    },
}

/// The estimated cost of one scenario.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Estimate {
    /// Its grains.
    pub grains: GrainCount,
    /// Sum of the stage durations, simulated s.
    pub duration: f64,
    /// The time step, s, and where it comes from; None when neither is known (grains read
    /// from a file, no grains).
    pub time_step: Option<(f64, StepSource)>,
    /// Preparations that are not stored yet, nearest first: they run before the scene.
    pub preparations: Vec<PrepCost>,
}

impl Estimate {
    /// Particle-steps of the run itself: grains × duration / time step.
    pub fn particle_steps(&self) -> Option<f64> {
        let n = self.grains.value()? as f64;
        let (dt, _) = self.time_step.as_ref()?;
        (*dt > 0.0 && dt.is_finite()).then(|| n * self.duration / dt)
    }

    /// Particle-steps of the preparations that must run first (those whose cost is known).
    pub fn preparation_steps(&self) -> f64 {
        self.preparations.iter().filter_map(|p| p.particle_steps).sum()
    }

    /// Particle-steps of the run and its unstored preparations.
    pub fn total_particle_steps(&self) -> Option<f64> {
        self.particle_steps().map(|p| p + self.preparation_steps())
    }

    /// Estimated wall seconds of the run and its unstored preparations on `cores` cores
    /// at [`RATE_PER_CORE`].
    pub fn wall_s(&self, cores: usize) -> Option<f64> {
        self.total_particle_steps().map(|p| p / (RATE_PER_CORE * cores.max(1) as f64))
    }

    /// Whether the browser marks it long (over [`LONG_S`]).
    pub fn is_long(&self, cores: usize) -> bool {
        self.wall_s(cores).is_some_and(|s| s > LONG_S)
    }

    /// Whether starting it asks for confirmation (over [`CONFIRM_S`]).
    pub fn needs_confirmation(&self, cores: usize) -> bool {
        self.wall_s(cores).is_some_and(|s| s > CONFIRM_S)
    }
}

/// The grains of a source and the extremes the time step depends on.
#[derive(Debug, Clone, Default)]
struct Grains {
    count: GrainCount,
    /// Smallest and largest radius, m.
    radius: Option<(f64, f64)>,
    /// Smallest grain density, kg/m³.
    density: Option<f64>,
    preparations: Vec<PrepCost>,
}

/// The estimate of a loaded scenario. Files it refers to (preparations, grain files) are
/// read relative to the scenario file; none is written, nothing is built.
pub fn estimate(l: &LoadedScenario) -> Estimate {
    let mut seen = vec![canonical(&l.path)];
    estimate_in(l, &mut seen, 0).0
}

fn estimate_in(l: &LoadedScenario, seen: &mut Vec<PathBuf>, depth: usize) -> (Estimate, Grains) {
    let s = &l.scenario;
    let g = grains_of(l, seen, depth);
    let duration: f64 = s.stages.iter().map(|st| st.duration).sum();
    let time_step = match s.integration.time_step {
        Some(dt) => Some((dt, StepSource::Given)),
        None => critical_step(s, &g),
    };
    let e = Estimate { grains: g.count.clone(), duration, time_step, preparations: g.preparations.clone() };
    (e, g)
}

/// Eq 13: ε·sqrt(m_min / k_max) with k_max = π E r_max / 2.
fn critical_step(s: &Scenario, g: &Grains) -> Option<(f64, StepSource)> {
    let (r_min, r_max) = g.radius?;
    let rho = g.density?;
    let e = youngs_modulus(s);
    let m_min = rho * 4.0 / 3.0 * std::f64::consts::PI * r_min.powi(3);
    let k_max = std::f64::consts::PI * e * (r_max + r_max) / 4.0;
    let eps = s.integration.safety_factor;
    let dt = eps * (m_min / k_max).sqrt();
    (dt > 0.0 && dt.is_finite()).then_some((dt, StepSource::Eq13 { safety_factor: eps, youngs_modulus: e }))
}

/// The largest `youngs_modulus` among the modules' parameters, else [`DEFAULT_YOUNGS`].
fn youngs_modulus(s: &Scenario) -> f64 {
    s.modules
        .iter()
        .filter_map(|m| serde_json::to_value(&m.params).ok())
        .filter_map(|v| v.get("youngs_modulus").and_then(|e| e.as_f64()))
        .filter(|e| *e > 0.0 && e.is_finite())
        .fold(None, |a: Option<f64>, e| Some(a.map_or(e, |a| a.max(e))))
        .unwrap_or(DEFAULT_YOUNGS)
}

fn canonical(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

fn range(it: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    it.fold(None, |a, r| Some(a.map_or((r, r), |(lo, hi): (f64, f64)| (lo.min(r), hi.max(r)))))
}

fn grains_of(l: &LoadedScenario, seen: &mut Vec<PathBuf>, depth: usize) -> Grains {
    let dir = l.dir();
    match &l.scenario.grains {
        None => Grains::default(),
        Some(GrainSource::Lattice(s)) => {
            let (a, b, c) = s.counts;
            Grains {
                count: GrainCount::Exact((a as u64).saturating_mul(b as u64).saturating_mul(c as u64)),
                radius: Some(s.radius),
                density: Some(s.density),
                preparations: Vec::new(),
            }
        }
        Some(GrainSource::Random(s)) => {
            Grains { count: GrainCount::Exact(s.count as u64), radius: Some(s.radius), density: Some(s.density), preparations: Vec::new() }
        }
        Some(GrainSource::Explicit(s)) => Grains {
            count: GrainCount::Exact(s.grains.len() as u64),
            radius: range(s.grains.iter().map(|g| g.radius)),
            density: range(s.grains.iter().map(|g| g.density.unwrap_or(s.density))).map(|(lo, _)| lo),
            preparations: Vec::new(),
        },
        Some(GrainSource::File(f)) => Grains { count: GrainCount::FromFile(f.clone()), ..Default::default() },
        Some(GrainSource::LammpsData(spec)) => Grains {
            count: lammps_atoms(&dir.join(&spec.file)).map(GrainCount::Exact).unwrap_or_else(|| GrainCount::FromFile(spec.file.clone())),
            ..Default::default()
        },
        Some(GrainSource::Csv(spec)) => Grains {
            count: csv_rows(&dir.join(&spec.file)).map(GrainCount::Exact).unwrap_or_else(|| GrainCount::FromFile(spec.file.clone())),
            ..Default::default()
        },
        Some(GrainSource::Prepared(p)) => {
            let mut g = from_preparation(l, &dir.join(&p.scenario), seen, depth);
            if p.cut.is_some() {
                g.count = g.count.about();
            }
            g
        }
        Some(GrainSource::Tiled(t)) => {
            let mut g = from_preparation(l, &dir.join(&t.tile), seen, depth);
            let flank_rows = t.flank_rows.min(t.rows) as u64;
            let full = (t.columns as u64).saturating_mul(t.rows as u64 - flank_rows);
            let tiles = full.saturating_add((t.flank_columns.min(t.columns) as u64).saturating_mul(flank_rows));
            g.count = g.count.scaled(tiles);
            g
        }
    }
}

/// The grains of the preparation `path` that `l` starts from, and the preparations that
/// must run first (it, when it is not stored, then those it needs in turn).
fn from_preparation(l: &LoadedScenario, path: &Path, seen: &mut Vec<PathBuf>, depth: usize) -> Grains {
    let c = canonical(path);
    let shown = path.display().to_string();
    if depth >= MAX_DEPTH || seen.contains(&c) {
        return Grains { count: GrainCount::Unknown(format!("preparations loop back at {shown}")), ..Default::default() };
    }
    seen.push(c);
    // Preparations load without the `--set` overrides, as `esker_core::prepare` does.
    let prep = match crate::cmd::load(path, &[]) {
        Ok(p) => p,
        Err(e) => {
            seen.pop();
            let first = format!("{e:#}").lines().next().unwrap_or_default().to_string();
            return Grains { count: GrainCount::Unknown(format!("preparation {shown}: {first}")), ..Default::default() };
        }
    };
    let (e, mut g) = estimate_in(&prep, seen, depth + 1);
    seen.pop();
    let stored = esker_core::prepare::cache_path(path, &l.registry).is_ok_and(|p| p.is_file())
        || esker_core::prepare::packing_path(path, &l.registry).is_ok_and(|p| p.is_file());
    g.preparations = if stored {
        Vec::new()
    } else {
        let mut v = vec![PrepCost { path: path.to_path_buf(), particle_steps: e.particle_steps() }];
        v.extend(e.preparations);
        v
    };
    g
}

/// Files larger than this are not read for a grain count.
const COUNT_LIMIT_BYTES: u64 = 64 << 20;

/// The `N atoms` line of a LAMMPS data file's header.
fn lammps_atoms(path: &Path) -> Option<u64> {
    use std::io::BufRead;
    let f = std::fs::File::open(path).ok()?;
    for line in std::io::BufReader::new(f).lines().take(64) {
        let line = line.ok()?;
        let mut w = line.split_whitespace();
        if let (Some(n), Some("atoms")) = (w.next(), w.next()) {
            return n.parse().ok();
        }
    }
    None
}

/// Data rows of a CSV table (non-empty lines after the header), when the file is small.
fn csv_rows(path: &Path) -> Option<u64> {
    if std::fs::metadata(path).ok()?.len() > COUNT_LIMIT_BYTES {
        return None;
    }
    let text = std::fs::read_to_string(path).ok()?;
    let rows = text.lines().filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#')).count();
    Some(rows.saturating_sub(1) as u64)
}

/// A wall time in at most 6 characters: `<1 min`, `12 min`, `2.5 h`, `37 h`, `3.2 d`.
pub fn fmt_wall(s: f64) -> String {
    if !s.is_finite() {
        "?".into()
    } else if s < 60.0 {
        "<1 min".into()
    } else if s < 5400.0 {
        format!("{:.0} min", s / 60.0)
    } else if s < 10.0 * 3600.0 {
        format!("{:.1} h", s / 3600.0)
    } else if s < 72.0 * 3600.0 {
        format!("{:.0} h", s / 3600.0)
    } else {
        format!("{:.1} d", s / 86400.0)
    }
}

/// A count with thousands separators: `58,000`.
pub fn fmt_count(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (k, c) in s.chars().enumerate() {
        if k > 0 && (s.len() - k) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// A count in at most 4 characters: `950`, `1k`, `1.2k`, `58k`, `1.3M`, `13M`.
pub fn fmt_count_short(n: u64) -> String {
    let v = n as f64;
    let s = if n < 1000 {
        return n.to_string();
    } else if v < 9950.0 {
        format!("{:.1}k", v / 1e3)
    } else if v < 999_500.0 {
        format!("{:.0}k", v / 1e3)
    } else if v < 9.95e6 {
        format!("{:.1}M", v / 1e6)
    } else {
        format!("{:.0}M", v / 1e6)
    };
    s.replace(".0k", "k").replace(".0M", "M")
}
