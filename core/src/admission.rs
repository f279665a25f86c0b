//! Admission before work: what a scene will need, checked before anything is allocated
//! or run, so a scenario that cannot run is refused at once with the reason instead of
//! running for hours or until the allocator aborts.
//!
//! - [`estimate`] counts what a scene will hold (grains, fluid cells, continuum nodes)
//!   from its scenario alone, without building it, and the memory that takes.
//! - [`admit`] refuses a scene whose estimate exceeds the memory the machine (or its
//!   cgroup, its address-space limit, or `ESKER_MEMORY_LIMIT`) allows, naming the
//!   number and the field that sets it.
//! - [`crate::assemble::check_build`] builds the scene's modules around a single grain (cheap: no
//!   placement, no preparation) and so refuses what building would refuse (two contact
//!   laws, grains without a contact law...) and expectations or steady tests on
//!   observables that the scene does not have.

use std::path::Path;


use crate::error::{ScenarioError, SourceLocation};
use crate::plugin::ModuleKind;
use crate::scenario::{GrainSource, LoadedScenario};

/// Memory per grain that admission counts, bytes. `esker bench` measures 778 bytes per
/// grain for the paper's packing in the running scene (README); building the scene holds
/// the generated grains and the scene's copy at once, and arrays grow by doubling, so
/// admission counts about twice that.
pub const BYTES_PER_GRAIN: u64 = 1500;
/// Memory per fluid cell that admission counts, bytes (pressure, porosity, permeability,
/// mean grain velocity and the conjugate-gradient vectors: about 25 f64).
pub const BYTES_PER_FLUID_CELL: u64 = 200;
/// Memory per cell of the contact search grid that admission counts, bytes (the grid
/// has up to 4096 cells per axis of about a grain diameter: a box far larger than its
/// grains costs memory of its own).
pub const BYTES_PER_CONTACT_CELL: u64 = 8;
/// Memory per continuum grid node that admission counts, bytes (about 50 f64 of state,
/// fluxes and solver work arrays).
pub const BYTES_PER_NODE: u64 = 400;

/// What a scene will hold, estimated from its scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// Grains (an upper bound for tiled and cut packings).
    pub grains: u64,
    /// The field that sets the grain count, e.g. `grains.counts`.
    pub grain_field: String,
    /// Cells of the contact search grid.
    pub contact_cells: u64,
    /// Fluid cells.
    pub fluid_cells: u64,
    /// Continuum grid nodes.
    pub nodes: u64,
    /// The field that sets the node count or the fluid cells, when there are any.
    pub grid_field: Option<String>,
    /// Memory, bytes.
    pub bytes: u64,
}

/// Grain count (saturating), the field that sets it, and the radius range when known.
fn grains_of(loaded: &LoadedScenario, depth: usize) -> Result<(u64, String, Option<(f64, f64)>), ScenarioError> {
    let s = &loaded.scenario;
    let dir = loaded.dir();
    let field = match &s.grains {
        Some(GrainSource::Tiled(_)) => "grains.tile",
        _ => "grains.scenario",
    };
    let here = |message: String| ScenarioError::Invalid {
        location: SourceLocation { file: loaded.path.clone(), line_col: loaded.locate(field), field: Some(field.into()) },
        message,
    };
    let prep = |file: &str| -> Result<LoadedScenario, ScenarioError> {
        if depth > 8 {
            return Err(here("preparations nest more than 8 deep (does one prepare itself?)".into()));
        }
        // A preparation that cannot be read is named where this file names it; one that
        // does not parse is named by its own position.
        crate::scenario::load(&dir.join(file), &loaded.registry, &[]).map_err(|e| match e {
            ScenarioError::Io { .. } | ScenarioError::Unreadable { .. } => here(format!("the preparation: {e}")),
            other => other,
        })
    };
    Ok(match &s.grains {
        None => (0, "grains".into(), None),
        Some(GrainSource::Lattice(l)) => {
            let n = (l.counts.0 as u64).saturating_mul(l.counts.1 as u64).saturating_mul(l.counts.2 as u64);
            (n, "grains.counts".into(), Some(l.radius))
        }
        Some(GrainSource::Random(r)) => (r.count as u64, "grains.count".into(), Some(r.radius)),
        Some(GrainSource::Explicit(e)) => {
            let r = e.grains.iter().map(|g| g.radius).fold((f64::INFINITY, 0.0f64), |(a, b), r| (a.min(r), b.max(r)));
            (e.grains.len() as u64, "grains.grains".into(), (r.1 > 0.0).then_some(r))
        }
        Some(GrainSource::File(f)) => {
            // A packing takes about 107 bytes per grain and a checkpoint more: the size
            // over 100 bounds the count from above.
            let len = std::fs::metadata(dir.join(f)).map(|m| m.len()).unwrap_or(0);
            (len / 100, "grains".into(), None)
        }
        // A grain takes at least one line of an imported file.
        Some(GrainSource::LammpsData(spec)) | Some(GrainSource::Csv(spec)) => {
            (crate::interop::line_count(&dir.join(&spec.file)), "grains.file".into(), None)
        }
        Some(GrainSource::Prepared(p)) => {
            let l = prep(&p.scenario)?;
            let (n, _, r) = grains_of(&l, depth + 1)?;
            (n, field.into(), r)
        }
        Some(GrainSource::Tiled(t)) => {
            let l = prep(&t.tile)?;
            let (n, _, r) = grains_of(&l, depth + 1)?;
            (n.saturating_mul(t.columns as u64).saturating_mul(t.rows as u64), field.into(), r)
        }
    })
}

/// Counts what the scene will hold and the memory that takes (see [`Estimate`]).
/// Preparations the scene starts from are read (not run) to count their grains.
pub fn estimate(loaded: &LoadedScenario) -> Result<Estimate, ScenarioError> {
    estimate_at(loaded, 0)
}

fn estimate_at(loaded: &LoadedScenario, depth: usize) -> Result<Estimate, ScenarioError> {
    let s = &loaded.scenario;
    let (grains, grain_field, radius) = grains_of(loaded, depth)?;
    let mut fluid_cells = 0u64;
    let mut nodes = 0u64;
    let mut grid_field = None;
    for (k, m) in s.modules.iter().enumerate() {
        let Some(factory) = loaded.registry.get(&m.plugin) else { continue };
        let params = serde_json::to_value(&m.params).unwrap_or(serde_json::Value::Null);
        match factory.kind() {
            ModuleKind::Fluid => {
                let cell = params.get("cell_size").and_then(|v| v.as_f64()).or_else(|| {
                    radius.map(|(a, b)| 2.0 * (2.0 * b + 0.2 * 0.5 * (a + b)))
                });
                if let (Some(h), Some(d)) = (cell, &s.domain) {
                    if h > 0.0 {
                        let n = (0..3).fold(1u64, |acc, a| {
                            let c = ((d.hi[a] - d.lo[a]) / h).floor();
                            acc.saturating_mul(if c.is_finite() && c >= 1.0 { c.min(u64::MAX as f64) as u64 } else { 1 })
                        });
                        fluid_cells = fluid_cells.saturating_add(n);
                        grid_field = Some(format!("modules[{k}].params.cell_size"));
                    }
                }
            }
            ModuleKind::Model => {
                if let Some(n) = params.get("nodes").and_then(|v| v.as_u64()) {
                    nodes = nodes.saturating_add(n);
                    grid_field = Some(format!("modules[{k}].params.nodes"));
                }
            }
            _ => {}
        }
    }
    // The contact grid: cells of at least a diameter, 1..=4096 per axis, at most
    // `max_contact_cells` in all.
    let contact_cells = match (&s.domain, radius) {
        (Some(d), Some((_, r_max))) if grains > 0 && r_max > 0.0 => (0..3).fold(1u64, |acc, a| {
            let n = ((d.hi[a] - d.lo[a]) / (2.0 * r_max)).floor();
            acc.saturating_mul(if n.is_finite() { n.clamp(1.0, 4096.0) as u64 } else { 1 })
        }),
        _ => 0,
    }
    // The grid never has more cells than the kernel allows for this many grains.
    .min(crate::neighbors::max_contact_cells(grains as usize) as u64);
    let bytes = grains
        .saturating_mul(BYTES_PER_GRAIN)
        .saturating_add(contact_cells.saturating_mul(BYTES_PER_CONTACT_CELL))
        .saturating_add(fluid_cells.saturating_mul(BYTES_PER_FLUID_CELL))
        .saturating_add(nodes.saturating_mul(BYTES_PER_NODE));
    Ok(Estimate { grains, grain_field, contact_cells, fluid_cells, nodes, grid_field, bytes })
}

/// Parses a size such as `2G`, `512M`, `64k`, `1.5GiB` or `1000000` (bytes; the
/// suffixes are binary).
pub fn parse_size(text: &str) -> Option<u64> {
    let t = text.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let x: f64 = num.parse().ok()?;
    let scale = match unit.trim().to_ascii_lowercase().trim_end_matches("ib").trim_end_matches('b') {
        "" => 1u64,
        "k" => 1 << 10,
        "m" => 1 << 20,
        "g" => 1 << 30,
        "t" => 1 << 40,
        _ => return None,
    };
    let v = x * scale as f64;
    (v.is_finite() && v >= 0.0).then(|| v.min(u64::MAX as f64) as u64)
}

/// The memory a scene may take, bytes, and where the limit comes from: the smallest of
/// `ESKER_MEMORY_LIMIT` (a size such as `8G`), the machine's memory (`MemTotal`), the
/// cgroup's `memory.max` (a batch job's limit) and the address-space limit (`ulimit -v`).
/// None when none of them can be read.
pub fn memory_limit() -> Option<(u64, String)> {
    let mut best: Option<(u64, String)> = None;
    let mut offer = |bytes: u64, what: String| {
        if best.as_ref().is_none_or(|(b, _)| bytes < *b) {
            best = Some((bytes, what));
        }
    };
    if let Some(v) = std::env::var("ESKER_MEMORY_LIMIT").ok().and_then(|v| parse_size(&v)) {
        offer(v, "ESKER_MEMORY_LIMIT".into());
    }
    if let Ok(text) = std::fs::read_to_string("/proc/meminfo") {
        if let Some(kb) = text
            .lines()
            .find(|l| l.starts_with("MemTotal:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
        {
            offer(kb.saturating_mul(1024), "the machine's memory (MemTotal)".into());
        }
    }
    // cgroup v2: the limit of this process's own cgroup.
    let own = std::fs::read_to_string("/proc/self/cgroup")
        .ok()
        .and_then(|t| t.lines().find_map(|l| l.strip_prefix("0::").map(|p| p.trim().to_string())));
    let mut candidates = vec![Path::new("/sys/fs/cgroup/memory.max").to_path_buf()];
    if let Some(p) = own.filter(|p| p != "/") {
        candidates.insert(0, Path::new("/sys/fs/cgroup").join(p.trim_start_matches('/')).join("memory.max"));
    }
    for c in candidates {
        if let Some(v) = std::fs::read_to_string(&c).ok().and_then(|t| t.trim().parse::<u64>().ok()) {
            offer(v, format!("the cgroup's memory limit ({})", c.display()));
            break;
        }
    }
    // SAFETY: getrlimit only writes the struct it is given.
    let mut lim = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    if unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut lim) } == 0 && lim.rlim_cur != libc::RLIM_INFINITY {
        offer(lim.rlim_cur as u64, "the address-space limit (ulimit -v)".into());
    }
    best
}

/// A size in bytes for messages: `1.8 TB`, `23.4 GB`, `512 MB`.
pub fn human_bytes(b: u64) -> String {
    let x = b as f64;
    if x >= 1e12 {
        format!("{:.1} TB", x / 1e12)
    } else if x >= 1e9 {
        format!("{:.1} GB", x / 1e9)
    } else if x >= 1e6 {
        format!("{:.0} MB", x / 1e6)
    } else {
        format!("{:.0} kB", x / 1e3)
    }
}

/// Refuses a scene whose [`estimate`] exceeds [`memory_limit`], naming the numbers and
/// the field that sets them; returns the estimate otherwise.
pub fn admit(loaded: &LoadedScenario) -> Result<Estimate, ScenarioError> {
    let e = estimate(loaded)?;
    let Some((limit, source)) = memory_limit() else { return Ok(e) };
    if e.bytes <= limit {
        return Ok(e);
    }
    let mut parts = Vec::new();
    if e.grains > 0 {
        parts.push(format!("{} grains × {:.1} kB", e.grains, BYTES_PER_GRAIN as f64 / 1e3));
    }
    if e.contact_cells.saturating_mul(BYTES_PER_CONTACT_CELL) > e.bytes / 10 {
        parts.push(format!("a contact grid of {} cells × {} B (the box is large beside its grains)", e.contact_cells, BYTES_PER_CONTACT_CELL));
    }
    if e.fluid_cells > 0 {
        parts.push(format!("{} fluid cells × {} B", e.fluid_cells, BYTES_PER_FLUID_CELL));
    }
    if e.nodes > 0 {
        parts.push(format!("{} grid nodes × {} B", e.nodes, BYTES_PER_NODE));
    }
    let grain_bytes = e.grains.saturating_mul(BYTES_PER_GRAIN);
    let cell_bytes = e.contact_cells.saturating_mul(BYTES_PER_CONTACT_CELL);
    let field = if cell_bytes >= e.bytes / 2 {
        "domain.hi".to_string()
    } else if grain_bytes >= e.bytes / 2 || e.grid_field.is_none() {
        e.grain_field.clone()
    } else {
        e.grid_field.clone().unwrap_or_default()
    };
    Err(ScenarioError::Invalid {
        location: SourceLocation { file: loaded.path.clone(), line_col: loaded.locate(&field), field: Some(field) },
        message: format!(
            "the scene needs about {} of memory ({}), more than the {} that {source} allows; make the scene smaller (or raise ESKER_MEMORY_LIMIT if the estimate is wrong)",
            human_bytes(e.bytes),
            parts.join(" + "),
            human_bytes(limit)
        ),
    })
}


#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_suffixes() {
        assert_eq!(parse_size("1000"), Some(1000));
        assert_eq!(parse_size("2G"), Some(2 << 30));
        assert_eq!(parse_size("512MiB"), Some(512 << 20));
        assert_eq!(parse_size("1.5k"), Some(1536));
        assert_eq!(parse_size("lots"), None);
        assert_eq!(parse_size("3X"), None);
    }
}
