//! Validation of a loaded scenario: unphysical or inconsistent values (a NaN, a negative
//! radius, a lattice outside its box, a module listed twice) are refused before anything
//! is built, each with the field path and its place in the file.
//!
//! May import the foundations (`crate::error`, `crate::finite`) and the other parts of
//! [`crate::scenario`]; nothing above.

use super::load::LoadedScenario;
use super::schema::{ExplicitSpec, GrainSource, LatticeSpec, RandomSpec, Scenario, TiledSpec, FACE_NAMES};
use crate::error::{ParamError, ScenarioError};

impl LoadedScenario {
    /// Refuses unphysical or inconsistent values before the run starts: the first
    /// problem found, in the order the checks below run, with its field and its place
    /// in the file.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let mut errs: Vec<(String, String)> = Vec::new();
        let mut bad = |field: &str, msg: String| errs.push((field.to_string(), msg));
        check_finite(s, &mut bad);
        check_integration(s, &mut bad);
        check_stages_and_output(s, &mut bad);
        check_grains(s, &mut bad);
        check_domain_and_modules(s, &mut bad);
        if let Some((field, message)) = errs.into_iter().next() {
            return Err(ScenarioError::Invalid { location: self.location(&field), message });
        }
        Ok(())
    }
}

/// Numbers that are not finite, checked first: NaN passes every range check below (each
/// comparison is false) and ∞ would be reported as out of range. An expectation's bound
/// may be ±∞ (no bound).
fn check_finite(s: &Scenario, bad: &mut impl FnMut(&str, String)) {
    for nf in crate::finite::non_finite(s) {
        if nf.path.starts_with("expect") && nf.value.is_infinite() {
            continue;
        }
        let how = if nf.value.is_nan() {
            "NaN is not a number".to_string()
        } else {
            format!("{} is not a finite number (a literal beyond ±1.8e308, such as 1e400, reads as ∞)", nf.value)
        };
        bad(&nf.path, format!("{how}; every number in a scenario must be finite"));
    }
}

/// The time step and neighbour-search settings.
fn check_integration(s: &Scenario, bad: &mut impl FnMut(&str, String)) {
    let ip = &s.integration;
    if !(ip.safety_factor > 0.0 && ip.safety_factor < 1.0) {
        bad(
            "integration.safety_factor",
            format!(
                "safety factor ε = {} must lie in (0, 1); the paper uses 0.07 and ε above ~0.3 is close to the stability limit",
                ip.safety_factor
            ),
        );
    }
    if let Some(dt) = ip.time_step {
        if !(dt > 0.0 && dt.is_finite()) {
            bad("integration.time_step", format!("time step {dt} s must be positive"));
        }
    }
    if !(ip.skin > 0.0 && ip.skin.is_finite()) {
        bad("integration.skin", format!("skin {} must be positive (fraction of the mean radius)", ip.skin));
    }
    if !(ip.max_overlap > 0.0 && ip.max_overlap <= 1.0) {
        bad("integration.max_overlap", format!("max_overlap {} must lie in (0, 1]", ip.max_overlap));
    }
}

/// The stages (at least one, positive durations, unique names) and the output intervals.
fn check_stages_and_output(s: &Scenario, bad: &mut impl FnMut(&str, String)) {
    if s.stages.is_empty() {
        bad("stages", "a scenario needs at least one stage".into());
    }
    for (k, st) in s.stages.iter().enumerate() {
        if !(st.duration > 0.0 && st.duration.is_finite()) {
            bad(&format!("stages[{k}].duration"), format!("stage duration {} s must be positive", st.duration));
        }
        if let Some(ss) = &st.steady {
            if !(ss.window > 0.0) {
                bad(&format!("stages[{k}].steady.window"), "window must be positive".into());
            }
        }
        if s.stages[..k].iter().any(|o| o.name == st.name) {
            bad(&format!("stages[{k}].name"), format!("stage name `{}` is used twice", st.name));
        }
    }
    if !(s.output.interval > 0.0 && s.output.interval.is_finite()) {
        bad("output.interval", format!("output interval {} s must be positive", s.output.interval));
    }
    if let Some(ci) = s.output.checkpoint_interval {
        if !(ci > 0.0 && ci.is_finite()) {
            bad("output.checkpoint_interval", format!("checkpoint interval {ci} s (wall clock) must be positive"));
        }
    }
    if let Some(fi) = s.output.fields_interval {
        if !(fi > 0.0) {
            bad("output.fields_interval", format!("fields interval {fi} s must be positive"));
        }
    }
}

/// The grain source, each kind by its own rules.
fn check_grains(s: &Scenario, bad: &mut impl FnMut(&str, String)) {
    match &s.grains {
        Some(GrainSource::Lattice(l)) => check_lattice(s, l, bad),
        Some(GrainSource::Random(r)) => check_random(s, r, bad),
        Some(GrainSource::Explicit(e)) => check_explicit(e, bad),
        Some(GrainSource::Tiled(t)) => check_tiled(t, bad),
        Some(GrainSource::Prepared(p)) => {
            if let Some(c) = &p.cut {
                if !(c.angle > 0.0 && c.angle <= 90.0) {
                    bad("grains.cut.angle", format!("flank angle {}° must lie in (0, 90]", c.angle));
                }
            }
        }
        Some(GrainSource::LammpsData(spec)) | Some(GrainSource::Csv(spec)) => {
            if spec.file.trim().is_empty() {
                bad("grains.file", "the file name is empty".into());
            }
            check_density(bad, "grains.density", spec.density);
            if spec.fixed_types.contains(&0) {
                bad("grains.fixed_types", "type 0: types are numbered 1, 2, 3, ... as in LAMMPS".into());
            }
        }
        Some(GrainSource::File(_)) | None => {}
    }
}

/// A lattice: radii, density, spacing, jitter, counts, and that it fits its box.
fn check_lattice(s: &Scenario, l: &LatticeSpec, bad: &mut impl FnMut(&str, String)) {
    check_radius(bad, "grains.radius", l.radius);
    check_density(bad, "grains.density", l.density);
    if !(l.spacing >= 2.0 * l.radius.1) {
        bad("grains.spacing", format!("spacing {} m is below the largest diameter {} m", l.spacing, 2.0 * l.radius.1));
    }
    if !(0.0..=1.0).contains(&l.jitter) {
        bad("grains.jitter", format!("jitter {} must lie in [0, 1]", l.jitter));
    }
    let (nx, ny, nz) = l.counts;
    if nx == 0 || ny == 0 || nz == 0 {
        bad("grains.counts", format!("a lattice of {nx} × {ny} × {nz} grains has no grains"));
    }
    if let Some(d) = &s.domain {
        let n = [nx, ny, nz];
        for a in 0..3 {
            let (lo, hi) = (l.lo[a], l.lo[a] + n[a] as f64 * l.spacing);
            if outside(lo, hi, d.lo[a], d.hi[a]) {
                bad(
                    "grains.lo",
                    format!(
                        "the lattice spans {} = [{lo}, {hi}] m ({} grains × spacing {} m from lo), outside the box's [{}, {}] m; move `lo`, lower `counts` or enlarge `domain`",
                        AXES[a], n[a], l.spacing, d.lo[a], d.hi[a]
                    ),
                );
                break;
            }
        }
    }
}

/// A random placement: radii, density, overlap, region, and a volume fraction that
/// random placement can reach.
fn check_random(s: &Scenario, r: &RandomSpec, bad: &mut impl FnMut(&str, String)) {
    check_radius(bad, "grains.radius", r.radius);
    check_density(bad, "grains.density", r.density);
    if !(0.0..1.0).contains(&r.allowed_overlap) {
        bad("grains.allowed_overlap", format!("allowed_overlap {} must lie in [0, 1)", r.allowed_overlap));
    }
    if (0..3).any(|a| !(r.hi[a] > r.lo[a])) {
        bad("grains.hi", "region upper corner must be above the lower corner".into());
    } else if (0..3).any(|a| r.hi[a] - r.lo[a] < 2.0 * r.radius.0) {
        bad("grains.hi", format!("the region is narrower than the smallest grain's diameter {} m on some axis", 2.0 * r.radius.0));
    } else if r.count == 0 {
        bad("grains.count", "`count: 0` places no grains".into());
    } else {
        let phi = random_fraction(r);
        if phi > MAX_RANDOM_FRACTION {
            bad(
                "grains.count",
                format!(
                    "{} grains of radius {}-{} m in the region ({:.4e} m³) fill a volume fraction of {:.3}{}; random placement without overlap jams near 0.38 and cannot place more than {MAX_RANDOM_FRACTION} of the volume: lower `count` (at most about {}), enlarge the region or use a `Lattice`",
                    r.count,
                    r.radius.0,
                    r.radius.1,
                    (0..3).map(|a| r.hi[a] - r.lo[a]).product::<f64>(),
                    phi,
                    if r.allowed_overlap > 0.0 { " (counting the allowed overlap)" } else { "" },
                    (r.count as f64 * 0.38 / phi).floor()
                ),
            );
        }
    }
    if let Some(d) = &s.domain {
        if (0..3).any(|a| outside(r.lo[a], r.hi[a], d.lo[a], d.hi[a])) {
            bad("grains.lo", "the placement region reaches outside the box (`domain`); grains would start outside it".into());
        }
    }
}

/// Grains listed one by one.
fn check_explicit(e: &ExplicitSpec, bad: &mut impl FnMut(&str, String)) {
    check_density(bad, "grains.density", e.density);
    if e.grains.is_empty() {
        bad("grains.grains", "the list of grains is empty".into());
    }
    for (k, g) in e.grains.iter().enumerate() {
        if !(g.radius > 0.0 && g.radius.is_finite()) {
            bad(&format!("grains.grains[{k}].radius"), format!("radius {} m must be positive", g.radius));
        }
        if let Some(rho) = g.density {
            check_density(bad, &format!("grains.grains[{k}].density"), rho);
        }
        if g.kind == 0 {
            bad(&format!("grains.grains[{k}].type"), "type 0: types are numbered 1, 2, 3, ... as in LAMMPS".into());
        }
    }
}

/// A tiled packing: counts, flank, angle, headroom.
fn check_tiled(t: &TiledSpec, bad: &mut impl FnMut(&str, String)) {
    if t.columns == 0 || t.rows == 0 {
        bad("grains.columns", "a tiled packing needs at least one column and one row".into());
    }
    if t.flank_columns > t.columns {
        bad("grains.flank_columns", format!("flank_columns {} exceeds columns {}", t.flank_columns, t.columns));
    }
    if t.flank_rows > t.rows {
        bad("grains.flank_rows", format!("flank_rows {} exceeds rows {}", t.flank_rows, t.rows));
    }
    if !(t.flank_angle > 0.0 && t.flank_angle <= 90.0) {
        bad("grains.flank_angle", format!("flank angle {}° must lie in (0, 90]", t.flank_angle));
    }
    if !(t.headroom >= 0.0) {
        bad("grains.headroom", "headroom must be ≥ 0".into());
    }
}

/// The box, a box for every grain source that does not bring one, and the modules
/// (each once, stages that exist, parameters their plugin accepts).
fn check_domain_and_modules(s: &Scenario, bad: &mut impl FnMut(&str, String)) {
    if let Some(d) = &s.domain {
        if (0..3).any(|a| !(d.hi[a] > d.lo[a])) {
            bad("domain.hi", "the box's upper corner must lie above its lower corner on every axis".into());
        }
        let periodic = [d.periodic.0, d.periodic.1, d.periodic.2];
        for (k, f) in d.open_faces.iter().enumerate() {
            let field = format!("domain.open_faces[{k}]");
            match FACE_NAMES.iter().position(|n| n == f) {
                None => bad(&field, format!("unknown face `{f}`; the faces are {}", FACE_NAMES.join(", "))),
                Some(face) if periodic[face / 2] => bad(
                    &field,
                    format!("face `{f}` lies on a periodic axis (`domain.periodic`), which has no face to leave through"),
                ),
                Some(_) => {}
            }
            if d.open_faces[..k].contains(f) {
                bad(&field, format!("face `{f}` is listed twice"));
            }
        }
    }
    let derives_domain =
        matches!(s.grains, Some(GrainSource::Prepared(_)) | Some(GrainSource::Tiled(_)) | Some(GrainSource::LammpsData(_)));
    if s.grains.is_some() && s.domain.is_none() && !derives_domain {
        let why = if matches!(s.grains, Some(GrainSource::Csv(_))) { " (a CSV table has no box)" } else { "" };
        bad("domain", format!("a scene with grains needs a `domain`{why}"));
    }
    for (k, m) in s.modules.iter().enumerate() {
        if let Some(j) = s.modules[..k].iter().position(|o| o.plugin == m.plugin) {
            bad(
                &format!("modules[{k}]"),
                format!(
                    "module `{}` is listed twice (modules[{j}] and modules[{k}]); every module acts once per step, so a second copy would act twice (gravity listed twice doubles gravity): keep one",
                    m.plugin
                ),
            );
        }
        if let Some(st) = &m.stages {
            for name in st {
                if !s.stages.iter().any(|x| &x.name == name) {
                    bad(&format!("modules[{k}].stages"), format!("module `{}` names stage `{name}`, which does not exist", m.plugin));
                }
            }
        }
        for ParamError { field, message } in m.params.validate() {
            bad(&format!("modules[{k}].params.{field}"), format!("{}: {message}", m.plugin));
        }
    }
}

const AXES: [&str; 3] = ["x", "y", "z"];

/// Whether [lo, hi] reaches outside [box_lo, box_hi] (beyond rounding).
fn outside(lo: f64, hi: f64, box_lo: f64, box_hi: f64) -> bool {
    let tol = 1e-9 * (box_hi - box_lo).abs().max(1e-12);
    lo < box_lo - tol || hi > box_hi + tol
}

/// The volume fraction above which a `Random` source is refused up front: random
/// sequential placement of equal spheres jams at about 0.38 of the volume, so no number
/// of attempts places more (polydisperse radii gain a little; below the limit, a
/// placement that cannot finish gives up after 200 attempts per grain).
pub const MAX_RANDOM_FRACTION: f64 = 0.40;

/// The volume fraction a `Random` source asks for: `count` grains of the mean volume of
/// radii uniform in the range (shrunk by the allowed overlap) over the region's volume.
pub fn random_fraction(r: &RandomSpec) -> f64 {
    let (a, b) = r.radius;
    let mean_r3 = if b > a { (b.powi(4) - a.powi(4)) / (4.0 * (b - a)) } else { a.powi(3) };
    let shrink = (1.0 - 0.5 * r.allowed_overlap).powi(3);
    let volume: f64 = (0..3).map(|k| r.hi[k] - r.lo[k]).product();
    r.count as f64 * 4.0 / 3.0 * std::f64::consts::PI * mean_r3 * shrink / volume
}

fn check_radius(bad: &mut impl FnMut(&str, String), field: &str, r: (f64, f64)) {
    if !(r.0 > 0.0 && r.0.is_finite()) {
        bad(field, format!("radius {} m must be positive", r.0));
    } else if !(r.1 >= r.0 && r.1.is_finite()) {
        bad(field, format!("radius range ({}, {}) m must be (min, max) with max ≥ min", r.0, r.1));
    }
}

fn check_density(bad: &mut impl FnMut(&str, String), field: &str, rho: f64) {
    if !(rho > 0.0 && rho.is_finite()) {
        bad(field, format!("density {rho} kg/m³ must be positive"));
    }
}
