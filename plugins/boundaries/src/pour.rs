//! # `pour`: grains poured into a running scene (LAMMPS `fix pour`)
//!
//! From the time its first stage begins, the module adds grains in batches, one every
//! `interval` seconds, so that `rate` grains per second arrive on average until `count`
//! have been tried. Each grain gets a radius drawn uniformly from `radius`, the density
//! `density` and the velocity `velocity`, and a centre drawn uniformly in the box
//! `region` (the whole grain inside it) where it overlaps neither the grains already in
//! the scene nor the others of its batch. A grain that finds no such place in `attempts`
//! draws is not placed: it is counted in `grains_not_placed` (and logged once per batch),
//! not carried over. Choose `interval` so that a batch has fallen out of the region
//! before the next one comes (LAMMPS picks it from the fall time; here it is a parameter),
//! or later batches find the region full.
//!
//! Every batch draws from a generator seeded by the seed and the batch number alone, so
//! the grains are the same for a seed on every machine, thread count and after a resume;
//! the module's state (start time, batches done, counts) rides in the checkpoint.
//!
//! The time step chosen when a stage starts (Eq 13) covers the grains to come
//! ([`BoundaryCondition::grains_to_come`]: the smallest and the largest at `density`).

use esker_core::error::{ModelError, ParamError};
use esker_core::grains::GrainSet;
use esker_core::model::ObservableInfo;
use esker_core::plugin::{BoundaryCondition, BuildContext, ModuleInstance, PluginConfig, World};
use esker_core::rng::Rng;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// The box grains are poured in.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PourRegion {
    /// Lower corner, m.
    pub lo: DVec3,
    /// Upper corner, m.
    pub hi: DVec3,
}

/// Parameters of `pour`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PourParams {
    /// The insertion box, m: every poured grain lies wholly inside it (and inside the
    /// scene's box on its non-periodic axes).
    pub region: PourRegion,
    /// Mean insertion rate, grains/s.
    pub rate: f64,
    /// Grains to pour in all (placed + not placed).
    pub count: u64,
    /// Radius range (uniform), m.
    pub radius: (f64, f64),
    /// Grain density ρ_g, kg/m³.
    pub density: f64,
    /// Velocity of every new grain, m/s.
    pub velocity: DVec3,
    /// Time between batches, s (a batch holds about `rate · interval` grains).
    pub interval: f64,
    /// Random centres tried per grain before it is given up as not placed.
    pub attempts: u32,
    /// Seed of the draws (None: the scenario's `seed`).
    pub seed: Option<u64>,
}

impl Default for PourParams {
    fn default() -> Self {
        Self {
            region: PourRegion { lo: DVec3::new(0.0, 0.0, 0.8), hi: DVec3::new(0.2, 0.2, 1.0) },
            rate: 1000.0,
            count: 100,
            radius: (0.005, 0.005),
            density: 2600.0,
            velocity: DVec3::ZERO,
            interval: 0.01,
            attempts: 100,
            seed: None,
        }
    }
}

/// Most draws per grain (a region that refuses that many is full).
const MAX_ATTEMPTS: u32 = 100_000;

impl PluginConfig for PourParams {
    fn validate(&self) -> Vec<ParamError> {
        let mut e = Vec::new();
        let PourRegion { lo, hi } = self.region;
        if !(lo.is_finite() && hi.is_finite()) {
            e.push(ParamError::new("region", "the corners must be finite, m"));
        } else if (0..3).any(|a| !(hi[a] > lo[a])) {
            e.push(ParamError::new("region.hi", "the upper corner must lie above the lower one on every axis"));
        }
        let (r0, r1) = self.radius;
        if !(r0 > 0.0 && r0.is_finite() && r1.is_finite() && r1 >= r0) {
            e.push(ParamError::new("radius", format!("({r0}, {r1}): needs 0 < min ≤ max, finite, m")));
        } else if lo.is_finite() && hi.is_finite() && (0..3).any(|a| hi[a] - lo[a] < 2.0 * r1) {
            e.push(ParamError::new(
                "region",
                format!("the region is narrower than the largest grain's diameter {} m on some axis; enlarge it", 2.0 * r1),
            ));
        }
        if !(self.rate > 0.0 && self.rate.is_finite()) {
            e.push(ParamError::new("rate", format!("{}: must be a positive, finite number of grains per second", self.rate)));
        }
        if self.count == 0 {
            e.push(ParamError::new("count", "must be at least 1 grain"));
        }
        if !(self.density > 0.0 && self.density.is_finite()) {
            e.push(ParamError::new("density", format!("{}: must be positive and finite, kg/m³", self.density)));
        }
        if !self.velocity.is_finite() {
            e.push(ParamError::new("velocity", "must be finite, m/s"));
        }
        if !(self.interval > 0.0 && self.interval.is_finite()) {
            e.push(ParamError::new("interval", format!("{}: must be positive and finite, s", self.interval)));
        }
        if !(1..=MAX_ATTEMPTS).contains(&self.attempts) {
            e.push(ParamError::new("attempts", format!("{}: must lie in 1..={MAX_ATTEMPTS}", self.attempts)));
        }
        e
    }
    fn build(&self, ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        Ok(ModuleInstance::Boundary(Box::new(Pour {
            seed: self.seed.unwrap_or(ctx.seed),
            params: self.clone(),
            state: PourState::default(),
        })))
    }
}

/// What the pour has done so far (its checkpointed state).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct PourState {
    /// When the first batch came (the start of the module's first stage), s.
    started: Option<f64>,
    /// Batches done.
    batches: u64,
    /// Grains placed.
    placed: u64,
    /// Grains given up (no free place found).
    not_placed: u64,
}

impl PourState {
    const BYTES: usize = 1 + 8 * 4;

    fn encode(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(Self::BYTES);
        b.push(self.started.is_some() as u8);
        b.extend_from_slice(&self.started.unwrap_or(0.0).to_le_bytes());
        for v in [self.batches, self.placed, self.not_placed] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b
    }

    fn decode(b: &[u8]) -> Option<Self> {
        if b.len() != Self::BYTES || b[0] > 1 {
            return None;
        }
        let word = |k: usize| <[u8; 8]>::try_from(&b[1 + 8 * k..9 + 8 * k]).ok();
        let started = f64::from_le_bytes(word(0)?);
        Some(Self {
            started: (b[0] == 1).then_some(started),
            batches: u64::from_le_bytes(word(1)?),
            placed: u64::from_le_bytes(word(2)?),
            not_placed: u64::from_le_bytes(word(3)?),
        })
    }
}

/// Pours grains into the scene (see the module docs).
pub struct Pour {
    params: PourParams,
    seed: u64,
    state: PourState,
}

/// splitmix64's finaliser: a well-mixed 64-bit hash of `x`.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

impl Pour {
    /// Grains tried so far (placed + not placed).
    fn tried(&self) -> u64 {
        self.state.placed + self.state.not_placed
    }

    /// Grains the batch numbered `b` tries: the cumulative target `rate · interval ·
    /// (b + 1)`, rounded and capped at `count`, less those tried before.
    fn batch_size(&self, b: u64) -> u64 {
        let target = (self.params.rate * self.params.interval * (b as f64 + 1.0)).round();
        let target = if target >= self.params.count as f64 { self.params.count } else { target as u64 };
        target.saturating_sub(self.tried())
    }
}

impl BoundaryCondition for Pour {
    fn name(&self) -> &str {
        "pour"
    }
    fn touches_grains_each_step(&self) -> bool {
        false
    }
    fn inserts_grains(&self) -> bool {
        true
    }
    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError> {
        let d = world.domain;
        let PourRegion { lo, hi } = self.params.region;
        for (a, axis) in ["x", "y", "z"].iter().enumerate() {
            if !d.periodic[a] && (lo[a] < d.lo[a] || hi[a] > d.hi[a]) {
                return Err(ModelError::Setup(format!(
                    "pour: `region` spans [{}, {}] m on {axis}, outside the box's [{}, {}] m (`domain`); poured grains would start outside it",
                    lo[a], hi[a], d.lo[a], d.hi[a]
                )));
            }
        }
        if self.state.started.is_none() {
            self.state.started = Some(world.time);
        }
        Ok(())
    }
    fn next_insertion(&self) -> Option<f64> {
        let t0 = self.state.started?;
        (self.tried() < self.params.count).then(|| t0 + self.state.batches as f64 * self.params.interval)
    }
    fn insert_grains(&mut self, world: &World, new: &mut GrainSet) -> Result<(), ModelError> {
        let b = self.state.batches;
        let want = self.batch_size(b);
        self.state.batches += 1;
        if want == 0 {
            return Ok(());
        }
        let p = &self.params;
        let PourRegion { lo, hi } = p.region;
        let (r0, r1) = p.radius;
        let d = &world.domain;
        let g = &world.grains;
        // Grains already in the scene that a new grain could touch: within the largest
        // radii of the region (its distance under the periodic images).
        let centre = 0.5 * (lo + hi);
        let half = 0.5 * (hi - lo);
        let r_old = g.radius.iter().cloned().fold(0.0, f64::max);
        let reach = r_old + r1;
        let mut near: Vec<(DVec3, f64)> = (0..g.len())
            .filter(|&k| {
                let off = d.min_image(g.position[k] - centre).abs() - half;
                off.max_element() < reach
            })
            .map(|k| (g.position[k], g.radius[k]))
            .collect();
        let first_new = near.len();
        let mut rng = Rng::new(mix(self.seed ^ mix(b)));
        let mut placed = 0u64;
        for _ in 0..want {
            let r = if r1 > r0 { rng.range(r0, r1) } else { r0 };
            let mut spot = None;
            for _ in 0..p.attempts {
                let x = DVec3::new(rng.range(lo.x + r, hi.x - r), rng.range(lo.y + r, hi.y - r), rng.range(lo.z + r, hi.z - r));
                let free = near.iter().all(|&(y, ry)| {
                    let s = r + ry;
                    d.min_image(x - y).length_squared() >= s * s
                });
                if free {
                    spot = Some(x);
                    break;
                }
            }
            if let Some(x) = spot {
                near.push((x, r));
                let k = new.push(x, r, p.density);
                new.velocity[k] = p.velocity;
                placed += 1;
            }
        }
        let missed = want - placed;
        self.state.placed += placed;
        self.state.not_placed += missed;
        debug_assert_eq!(near.len() - first_new, placed as usize);
        if missed > 0 {
            esker_core::log::message(&format!(
                "warning: pour: batch {b} at t = {:.4e} s placed {placed} of {want} grains; {missed} found no free place in {} draws each and are not poured ({} so far): enlarge `region`, lower `rate` or lengthen `interval`",
                world.time, p.attempts, self.state.not_placed
            ));
        }
        Ok(())
    }
    fn grains_to_come(&self) -> Option<GrainSet> {
        if self.tried() >= self.params.count {
            return None;
        }
        let mut g = GrainSet::new();
        g.push(DVec3::ZERO, self.params.radius.0, self.params.density);
        g.push(DVec3::ZERO, self.params.radius.1, self.params.density);
        Some(g)
    }
    fn observables(&self) -> Vec<ObservableInfo> {
        vec![
            ObservableInfo::new("grains_poured", "1", "grains the pour has placed so far"),
            ObservableInfo::new("grains_not_placed", "1", "grains the pour found no free place for (not poured)"),
        ]
    }
    fn sample(&self, _world: &World, out: &mut Vec<f64>) {
        out.push(self.state.placed as f64);
        out.push(self.state.not_placed as f64);
    }
    fn save_state(&self) -> Vec<u8> {
        self.state.encode()
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), ModelError> {
        self.state = PourState::decode(bytes).ok_or_else(|| {
            ModelError::Checkpoint(format!("pour: a saved state of {} bytes, expected {}", bytes.len(), PourState::BYTES))
        })?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_round_trips() {
        let s = PourState { started: Some(0.25), batches: 7, placed: 600, not_placed: 3 };
        assert_eq!(PourState::decode(&s.encode()), Some(s));
        assert_eq!(PourState::decode(&PourState::default().encode()), Some(PourState::default()));
        assert_eq!(PourState::decode(&[1, 2, 3]), None);
    }

    #[test]
    fn bad_parameters_name_their_field() {
        let p = PourParams { rate: -1.0, count: 0, radius: (0.02, 0.01), interval: 0.0, attempts: 0, ..Default::default() };
        let fields: Vec<String> = p.validate().into_iter().map(|e| e.field).collect();
        for f in ["rate", "count", "radius", "interval", "attempts"] {
            assert!(fields.iter().any(|x| x == f), "{f} not reported: {fields:?}");
        }
        let p = PourParams { region: PourRegion { lo: DVec3::ZERO, hi: DVec3::new(1.0, 0.001, 1.0) }, ..Default::default() };
        assert!(p.validate().iter().any(|e| e.field == "region"), "a region narrower than a grain");
        assert!(PourParams::default().validate().is_empty());
    }
}
