//! Grain generators: the [`crate::scenario::GrainSource`] of a scenario turned into a
//! [`GrainSet`].

use glam::DVec3;

use crate::error::ModelError;
use crate::grains::{GrainFlags, GrainSet};
use crate::rng::Rng;
use crate::scenario::{GrainSource, LatticeSpec, RandomSpec};

/// Builds the grains a scenario asks for (`File` sources are loaded by the caller).
pub fn generate(source: &GrainSource, seed: u64) -> Result<GrainSet, ModelError> {
    let mut rng = Rng::new(seed);
    match source {
        GrainSource::Lattice(l) => lattice(l, &mut rng),
        GrainSource::Random(r) => random(r, &mut rng),
        GrainSource::Explicit(e) => {
            let mut g = GrainSet::new();
            for spec in &e.grains {
                let k = g.push(spec.position, spec.radius, spec.density.unwrap_or(e.density));
                g.velocity[k] = spec.velocity;
                g.angular_velocity[k] = spec.angular_velocity;
                if spec.fixed {
                    g.flags[k] = GrainFlags(GrainFlags::FIXED | GrainFlags::NO_ROTATION);
                }
            }
            Ok(g)
        }
        GrainSource::File(_)
        | GrainSource::LammpsData(_)
        | GrainSource::Csv(_)
        | GrainSource::Prepared(_)
        | GrainSource::Tiled(_) => {
            Err(ModelError::Setup("file, imported, prepared and tiled grains are built by the scene builder (esker_core::assemble)".into()))
        }
    }
}

/// Placement attempts between two looks at the stop flag: far below
/// a millisecond of work, so a stop (SIGTERM from a scheduler) acts at once.
const STOP_CHECK_EVERY: usize = 4096;

fn stopped(what: &str, done: usize, total: usize) -> ModelError {
    ModelError::Stopped(format!("{what} ({done} of {total} grains placed)"))
}

fn lattice(l: &LatticeSpec, rng: &mut Rng) -> Result<GrainSet, ModelError> {
    let mut g = GrainSet::new();
    let (nx, ny, nz) = l.counts;
    let total = nx.saturating_mul(ny).saturating_mul(nz);
    for k in 0..nz {
        for j in 0..ny {
            // One look per row (an atomic load): negligible beside a row of grains.
            if crate::stop::stop_all_requested() {
                return Err(stopped("building the grain lattice", g.len(), total));
            }
            for i in 0..nx {
                let r = rng.range(l.radius.0, l.radius.1);
                let gap = 0.5 * l.spacing - r;
                let jit = DVec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)) * (gap * l.jitter);
                let c = l.lo + DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * l.spacing + jit;
                g.push(c, r, l.density);
            }
        }
    }
    Ok(g)
}

fn random(spec: &RandomSpec, rng: &mut Rng) -> Result<GrainSet, ModelError> {
    let mut g = GrainSet::new();
    let r_max = spec.radius.1;
    let size = spec.hi - spec.lo;
    // Cells of at least a diameter (the overlap test looks one cell around), and no more
    // cells than grains: a few grains in a large region would otherwise allocate a grid
    // of (size / diameter)³ cells. Which grains a candidate is tested against does not
    // change what is accepted, so the packing is the same for any cell size.
    let cell = (2.0 * r_max).max((size.x * size.y * size.z / spec.count.max(1) as f64).cbrt());
    let dims = [
        ((size.x / cell).ceil() as usize).max(1),
        ((size.y / cell).ceil() as usize).max(1),
        ((size.z / cell).ceil() as usize).max(1),
    ];
    let mut cells: Vec<Vec<u32>> = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
    let coord = |x: DVec3| -> [usize; 3] {
        let mut c = [0; 3];
        for a in 0..3 {
            c[a] = (((x[a] - spec.lo[a]) / cell).floor().max(0.0) as usize).min(dims[a] - 1);
        }
        c
    };
    let max_attempts = 200 * spec.count.max(1);
    let mut attempts = 0;
    while g.len() < spec.count {
        attempts += 1;
        if attempts % STOP_CHECK_EVERY == 0 && crate::stop::stop_all_requested() {
            return Err(stopped("placing grains at random", g.len(), spec.count));
        }
        if attempts > max_attempts {
            return Err(ModelError::Setup(format!(
                "could only place {} of {} grains without overlap in the region; enlarge the region, lower `count` or allow some overlap",
                g.len(),
                spec.count
            )));
        }
        let r = rng.range(spec.radius.0, spec.radius.1);
        let lo = spec.lo + DVec3::splat(r);
        let hi = spec.hi - DVec3::splat(r);
        if (0..3).any(|a| hi[a] < lo[a]) {
            return Err(ModelError::Setup("the random-placement region is smaller than one grain".into()));
        }
        let x = DVec3::new(rng.range(lo.x, hi.x), rng.range(lo.y, hi.y), rng.range(lo.z, hi.z));
        let c = coord(x);
        let mut ok = true;
        'search: for dz in -1i64..=1 {
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let n = [c[0] as i64 + dx, c[1] as i64 + dy, c[2] as i64 + dz];
                    if (0..3).any(|a| n[a] < 0 || n[a] >= dims[a] as i64) {
                        continue;
                    }
                    let idx = (n[2] as usize * dims[1] + n[1] as usize) * dims[0] + n[0] as usize;
                    for &o in &cells[idx] {
                        let o = o as usize;
                        let min_r = r.min(g.radius[o]);
                        let allowed = r + g.radius[o] - spec.allowed_overlap * min_r;
                        if (g.position[o] - x).length_squared() < allowed * allowed {
                            ok = false;
                            break 'search;
                        }
                    }
                }
            }
        }
        if ok {
            let k = g.push(x, r, spec.density);
            cells[(c[2] * dims[1] + c[1]) * dims[0] + c[0]].push(k as u32);
        }
    }
    Ok(g)
}
