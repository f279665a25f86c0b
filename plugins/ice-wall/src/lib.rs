//! # `ice-wall`: the ice-bed interface as a dynamic wall under effective normal stress N
//!
//! A frictionless horizontal plane on top of the grains (DESIGN §3). When its first stage
//! begins it is placed on the highest grain (max z + r). Its acceleration along its
//! normal is (N(t)·A − Σ grain forces on it)/m_w, with A = L_x·L_y the whole box top
//! (the part over the channel included, so the flanks carry more than N), m_w the total
//! grain mass unless given, and no gravity on the wall. N may oscillate:
//! N(t) = N_0 + N_a sin(2π f t).
//!
//! Without viscous damping (the paper's setup) the heavy wall and the stiff packing ring
//! at a high frequency after every collapse of the flank, so the instantaneous
//! `wall_stress` jumps between far below and far above N from one output sample to the
//! next (aliased). `wall_stress_mean`, the mean over every step since the previous
//! sample, is the stress the wall carries on the output's time scale.
//!
//! The optional `damping` c (N s/m, default 0: the paper's undamped wall, bit for bit) is
//! a dashpot on the wall while grains push on it: it adds −c·v_w to the load, so the
//! wall's equation of motion is m_w a_w = N(t)·A − c v_w − Σ grain forces (a wall that
//! touches no grain falls freely as before). At rest (v_w = 0) the wall carries exactly
//! N; while the bed compacts (or dilates) at v_w the stress on it is short (or over) by
//! c·v_w/A, so a damped wall compacts a loose bed more slowly. Critical damping of the
//! wall on an elastic bed is c = 2 √(k_bed m_w), k_bed ≈ E_bed A / H the bed's stiffness
//! under the wall (E_bed its effective modulus, H its height); docs/interop.md works an
//! example.

use esker_core::error::{ModelError, ParamError};
use esker_core::geometry::{Wall, WallMotion};
use esker_core::model::ObservableInfo;
use esker_core::plugin::{
    BoundaryCondition, BuildContext, ModuleInstance, ModuleKind, Plugin, PluginConfig, Registry, RegistryError,
    TypedFactory, World,
};
use glam::DVec3;
use std::sync::atomic::{AtomicBool, Ordering};
use serde::{Deserialize, Serialize};

/// Parameters of `ice-wall`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct IceWallParams {
    /// Effective normal stress N_0, Pa (the paper sweeps 2.5e3 to 40e3). Must be ≥ 0.
    pub normal_stress: f64,
    /// Amplitude N_a of the sinusoidal variation, Pa (0: constant N).
    pub amplitude: f64,
    /// Frequency f of the variation, Hz.
    pub frequency: f64,
    /// Wall mass m_w, kg (None: the total grain mass, as in the authors' setup).
    pub mass: Option<f64>,
    /// Viscous damping c of the wall's motion, N s/m: a force −c·v_w along the wall's
    /// normal (v_w the wall's velocity) while grains push on the wall (0: none, the
    /// paper's wall, bit for bit).
    pub damping: f64,
}

impl Default for IceWallParams {
    fn default() -> Self {
        Self { normal_stress: 10.0e3, amplitude: 0.0, frequency: 0.0, mass: None, damping: 0.0 }
    }
}

impl PluginConfig for IceWallParams {
    fn validate(&self) -> Vec<ParamError> {
        let mut e = Vec::new();
        if !(self.normal_stress >= 0.0 && self.normal_stress.is_finite()) {
            e.push(ParamError::new(
                "normal_stress",
                format!("effective normal stress N = {} Pa must be ≥ 0 (the wall pushes, it cannot pull)", self.normal_stress),
            ));
        }
        if !(self.amplitude >= 0.0 && self.amplitude <= self.normal_stress.max(0.0)) {
            e.push(ParamError::new(
                "amplitude",
                format!("amplitude {} Pa must lie in [0, normal_stress] so that N(t) stays ≥ 0", self.amplitude),
            ));
        }
        if !(self.frequency >= 0.0 && self.frequency.is_finite()) {
            e.push(ParamError::new("frequency", format!("frequency {} Hz must be ≥ 0", self.frequency)));
        }
        if let Some(m) = self.mass {
            if !(m > 0.0 && m.is_finite()) {
                e.push(ParamError::new("mass", format!("wall mass {m} kg must be positive")));
            }
        }
        if !(self.damping >= 0.0 && self.damping.is_finite()) {
            e.push(ParamError::new("damping", format!("wall damping {} N s/m must be ≥ 0 (0: no damper)", self.damping)));
        }
        e
    }
    fn build(&self, _ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        Ok(ModuleInstance::Boundary(Box::new(IceWall {
            params: self.clone(),
            stress_sum: 0.0,
            stress_steps: 0,
            sampled: AtomicBool::new(false),
        })))
    }
}

/// The ice wall.
pub struct IceWall {
    params: IceWallParams,
    /// Σ of the grains' stress on the wall over the steps since the last sample, Pa.
    stress_sum: f64,
    /// Number of steps in `stress_sum`.
    stress_steps: u64,
    /// Set by a sample: the next step starts a new averaging window.
    sampled: AtomicBool,
}

/// Name of the wall in the [`esker_core::geometry::WallSet`].
pub const ICE_WALL: &str = "ice";

impl IceWall {
    /// N(t), Pa.
    pub fn normal_stress_at(&self, t: f64) -> f64 {
        self.params.normal_stress + self.params.amplitude * (2.0 * std::f64::consts::PI * self.params.frequency * t).sin()
    }
}

impl BoundaryCondition for IceWall {
    fn touches_grains_each_step(&self) -> bool {
        false
    }
    fn name(&self) -> &str {
        "ice-wall"
    }
    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError> {
        if world.walls.find(ICE_WALL).is_some() {
            return Ok(());
        }
        let g = &world.grains;
        let top = (0..g.len()).map(|i| g.position[i].z + g.radius[i]).fold(f64::NEG_INFINITY, f64::max);
        if !top.is_finite() {
            return Err(ModelError::Setup("ice-wall: no grains to place the wall on".into()));
        }
        let size = world.domain.size();
        let mass = self.params.mass.unwrap_or_else(|| g.total_mass());
        let mut wall = Wall::fixed(ICE_WALL, DVec3::new(0.0, 0.0, -1.0), DVec3::new(0.0, 0.0, top), size.x * size.y);
        wall.motion = WallMotion::Dynamic { mass };
        world.walls.add(wall);
        Ok(())
    }
    fn end_stage(&mut self, world: &mut World) {
        self.stress_sum = 0.0;
        self.stress_steps = 0;
        if let Some(k) = world.walls.find(ICE_WALL) {
            world.walls.walls.remove(k);
        }
    }
    fn apply_forces(&mut self, world: &mut World) {
        let n = self.normal_stress_at(world.time);
        if let Some(k) = world.walls.find(ICE_WALL) {
            let w = &mut world.walls.walls[k];
            w.external_force = n * w.area;
            // The damper: −c·v_w (v_w > 0 moves the wall along its normal, into the
            // grains) while grains push on the wall. Skipped at c = 0, so the undamped
            // wall keeps its bits.
            if self.params.damping > 0.0 && w.grain_force > 0.0 {
                w.external_force -= self.params.damping * w.velocity;
            }
            // This step's grain forces on the wall are summed by now (contacts come first).
            if self.sampled.swap(false, Ordering::Relaxed) {
                self.stress_sum = 0.0;
                self.stress_steps = 0;
            }
            self.stress_sum += w.grain_stress();
            self.stress_steps += 1;
        }
    }
    fn save_state(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(17);
        b.extend_from_slice(&self.stress_sum.to_le_bytes());
        b.extend_from_slice(&self.stress_steps.to_le_bytes());
        b.push(self.sampled.load(Ordering::Relaxed) as u8);
        b
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), ModelError> {
        match bytes.len() {
            // A checkpoint from before `wall_stress_mean`: its first window starts here.
            0 => {
                self.stress_sum = 0.0;
                self.stress_steps = 0;
                self.sampled.store(false, Ordering::Relaxed);
            }
            17 => {
                self.stress_sum = f64::from_le_bytes(bytes[0..8].try_into().expect("8 bytes"));
                self.stress_steps = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
                self.sampled.store(bytes[16] != 0, Ordering::Relaxed);
            }
            n => return Err(ModelError::Checkpoint(format!("ice-wall state of {n} bytes (expected 17)"))),
        }
        Ok(())
    }
    fn observables(&self) -> Vec<ObservableInfo> {
        vec![
            ObservableInfo::new("wall_position", "m", "height z of the ice wall"),
            ObservableInfo::new("wall_velocity", "m/s", "vertical velocity of the ice wall (positive up)"),
            ObservableInfo::new("wall_stress", "Pa", "normal stress the grains put on the ice wall (this step)"),
            ObservableInfo::new(
                "wall_stress_mean",
                "Pa",
                "normal stress the grains put on the ice wall, averaged over the steps since the previous sample",
            ),
            ObservableInfo::new("wall_load", "Pa", "prescribed effective normal stress N(t)"),
        ]
    }
    fn sample(&self, world: &World, out: &mut Vec<f64>) {
        match world.walls.find(ICE_WALL) {
            Some(k) => {
                let w = &world.walls.walls[k];
                let mean = if self.stress_steps > 0 && !self.sampled.load(Ordering::Relaxed) {
                    self.stress_sum / self.stress_steps as f64
                } else {
                    w.grain_stress()
                };
                self.sampled.store(true, Ordering::Relaxed);
                out.extend_from_slice(&[-w.offset, -w.velocity, w.grain_stress(), mean, self.normal_stress_at(world.time)]);
            }
            None => out.extend_from_slice(&[f64::NAN; 5]),
        }
    }
}

/// Registers `ice-wall`.
pub struct IceWallPlugin;

impl Plugin for IceWallPlugin {
    fn build(&self, registry: &mut Registry) -> Result<(), RegistryError> {
        registry.register(TypedFactory::<IceWallParams>::new(
            "ice-wall",
            ModuleKind::Boundary,
            "dynamic frictionless top wall under effective normal stress N (optionally sinusoidal, optionally damped)",
            "normal_stress: Pa, N_0 ≥ 0 (10e3)\n\
             amplitude: Pa, N_a in N(t) = N_0 + N_a sin(2πft), ≤ N_0 (0)\n\
             frequency: Hz, f (0)\n\
             mass: kg, wall mass (None: total grain mass)\n\
             damping: N s/m, dashpot c on the wall, force −c·v_w while grains touch it (0: none, the paper's wall)",
        ))
    }
}
