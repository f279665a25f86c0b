//! # Gravity, lateral walls and frozen layers
//!
//! - `gravity`: body force m g on every grain (sets `world.gravity`; the core applies it
//!   in its integration sweep, without a pass of its own).
//! - `lateral-walls`: static frictionless planes on chosen faces of the box (the paper's
//!   frictionless lateral boundaries, Fig 3, and the bed floor).
//! - `frozen-layers`: the authors' frozen bed base and till frozen to the ice (DESIGN §3):
//!   grains with z below a height, and grains within a distance of the ice wall, move
//!   only vertically and do not rotate.
//! - `pour`: grains poured into the running scene in a box at a rate, without overlap,
//!   from a seed (LAMMPS `fix pour`; [`pour`]).

use esker_core::error::{ModelError, ParamError};
use esker_core::geometry::Wall;
use esker_core::grains::GrainFlags;
use esker_core::model::ObservableInfo;
use esker_core::plugin::{
    BoundaryCondition, BuildContext, ModuleInstance, ModuleKind, Plugin, PluginConfig, Registry, RegistryError,
    TypedFactory, World,
};
use glam::DVec3;
use serde::{Deserialize, Serialize};

pub mod pour;
pub use pour::{Pour, PourParams, PourRegion};

/// Parameters of `gravity`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GravityParams {
    /// Gravitational acceleration g, m/s² (Table 1: (0, 0, −9.81)).
    pub acceleration: DVec3,
}

impl Default for GravityParams {
    fn default() -> Self {
        Self { acceleration: DVec3::new(0.0, 0.0, -9.81) }
    }
}

impl PluginConfig for GravityParams {
    fn validate(&self) -> Vec<ParamError> {
        if self.acceleration.is_finite() {
            Vec::new()
        } else {
            vec![ParamError::new("acceleration", "must be finite")]
        }
    }
    fn build(&self, _ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        Ok(ModuleInstance::Boundary(Box::new(Gravity { g: self.acceleration })))
    }
}

/// Body force m g.
pub struct Gravity {
    g: DVec3,
}

impl BoundaryCondition for Gravity {
    fn touches_grains_each_step(&self) -> bool {
        false
    }
    fn name(&self) -> &str {
        "gravity"
    }
    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError> {
        world.gravity = self.g;
        Ok(())
    }
    fn end_stage(&mut self, world: &mut World) {
        world.gravity = DVec3::ZERO;
    }
    // No apply_forces: the core applies m·world.gravity in its integration sweep.
}

/// Parameters of `lateral-walls`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LateralWallsParams {
    /// Faces of the box that get a static wall (frictionless unless the contact law gives
    /// it friction, e.g. hookean-coulomb `wall_friction`): any of `x-`, `x+`, `y-`,
    /// `y+`, `z-`, `z+`. Periodic axes must not get walls.
    pub faces: Vec<String>,
}

impl Default for LateralWallsParams {
    fn default() -> Self {
        Self { faces: ["x-", "x+", "y-", "y+", "z-"].iter().map(|s| s.to_string()).collect() }
    }
}

const FACES: [&str; 6] = ["x-", "x+", "y-", "y+", "z-", "z+"];

impl PluginConfig for LateralWallsParams {
    fn validate(&self) -> Vec<ParamError> {
        let mut e = Vec::new();
        for (k, f) in self.faces.iter().enumerate() {
            if !FACES.contains(&f.as_str()) {
                e.push(ParamError::new(format!("faces[{k}]"), format!("unknown face `{f}`; faces are {}", FACES.join(", "))));
            }
            if self.faces[..k].contains(f) {
                e.push(ParamError::new(format!("faces[{k}]"), format!("face `{f}` listed twice")));
            }
        }
        e
    }
    fn build(&self, _ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        Ok(ModuleInstance::Boundary(Box::new(LateralWalls { faces: self.faces.clone(), placed: false })))
    }
}

/// Static frictionless walls on faces of the box.
pub struct LateralWalls {
    faces: Vec<String>,
    placed: bool,
}

impl BoundaryCondition for LateralWalls {
    fn touches_grains_each_step(&self) -> bool {
        false
    }
    fn name(&self) -> &str {
        "lateral-walls"
    }
    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError> {
        if self.placed || self.faces.iter().all(|f| world.walls.find(f).is_some()) {
            self.placed = true;
            return Ok(());
        }
        let d = world.domain;
        let size = d.size();
        for f in &self.faces {
            let axis = match &f[..1] {
                "x" => 0,
                "y" => 1,
                _ => 2,
            };
            if d.periodic[axis] {
                return Err(ModelError::Setup(format!("lateral-walls: face `{f}` lies on a periodic axis")));
            }
            let upper = f.ends_with('+');
            let mut normal = DVec3::ZERO;
            normal[axis] = if upper { -1.0 } else { 1.0 };
            let point = if upper { d.hi } else { d.lo };
            let area = (size.x * size.y * size.z) / size[axis];
            world.walls.add(Wall::fixed(f, normal, point, area));
        }
        self.placed = true;
        Ok(())
    }
    fn observables(&self) -> Vec<ObservableInfo> {
        self.faces
            .iter()
            .map(|f| ObservableInfo::new(format!("stress_{}", f.replace('-', "lo").replace('+', "hi")), "Pa", "normal stress of the grains on a lateral wall"))
            .collect()
    }
    fn sample(&self, world: &World, out: &mut Vec<f64>) {
        for f in &self.faces {
            out.push(world.walls.find(f).map(|k| world.walls.walls[k].grain_stress()).unwrap_or(f64::NAN));
        }
    }
}

/// Parameters of `frozen-layers`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FrozenLayersParams {
    /// Grains with centre below `z_lo + bottom · r̄` are frozen (DESIGN §3: 1.5).
    pub bottom: f64,
    /// Grains with centre within `top · d_max` of the ice wall are frozen (DESIGN §3: 4);
    /// 0 disables the top layer.
    pub top: f64,
    /// Name of the wall the top layer follows.
    pub wall: String,
}

impl Default for FrozenLayersParams {
    fn default() -> Self {
        Self { bottom: 1.5, top: 4.0, wall: "ice".into() }
    }
}

impl PluginConfig for FrozenLayersParams {
    fn validate(&self) -> Vec<ParamError> {
        let mut e = Vec::new();
        if !(self.bottom >= 0.0) {
            e.push(ParamError::new("bottom", "must be ≥ 0 (multiples of the mean radius)"));
        }
        if !(self.top >= 0.0) {
            e.push(ParamError::new("top", "must be ≥ 0 (multiples of the largest diameter)"));
        }
        e
    }
    fn build(&self, _ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        Ok(ModuleInstance::Boundary(Box::new(FrozenLayers { params: self.clone() })))
    }
}

/// Marks the frozen layers at the start of each stage it is active in.
pub struct FrozenLayers {
    params: FrozenLayersParams,
}

impl BoundaryCondition for FrozenLayers {
    fn touches_grains_each_step(&self) -> bool {
        false
    }
    fn name(&self) -> &str {
        "frozen-layers"
    }
    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError> {
        let g = &mut world.grains;
        let n = g.len().max(1) as f64;
        let r_mean = g.radius.iter().sum::<f64>() / n;
        let d_max = 2.0 * g.radius.iter().cloned().fold(0.0, f64::max);
        let z_bottom = world.domain.lo.z + self.params.bottom * r_mean;
        let top = if self.params.top > 0.0 {
            match world.walls.find(&self.params.wall) {
                Some(k) => {
                    let w = &world.walls.walls[k];
                    Some((w.clone(), self.params.top * d_max))
                }
                None => {
                    return Err(ModelError::Setup(format!(
                        "frozen-layers: no wall `{}` to freeze the top layer to; list the ice-wall module before frozen-layers, or set top: 0",
                        self.params.wall
                    )))
                }
            }
        } else {
            None
        };
        for i in 0..g.len() {
            g.flags[i].clear(GrainFlags::VERTICAL_ONLY);
            let x = g.position[i];
            let frozen = x.z < z_bottom || top.as_ref().is_some_and(|(w, dist)| w.distance(x) < *dist);
            if frozen {
                g.flags[i].set(GrainFlags::VERTICAL_ONLY);
                g.velocity[i].x = 0.0;
                g.velocity[i].y = 0.0;
                g.angular_velocity[i] = DVec3::ZERO;
            }
        }
        Ok(())
    }
    fn end_stage(&mut self, world: &mut World) {
        for f in world.grains.flags.iter_mut() {
            f.clear(GrainFlags::VERTICAL_ONLY);
        }
    }
    fn observables(&self) -> Vec<ObservableInfo> {
        vec![ObservableInfo::new("frozen_grains", "1", "grains in the frozen layers")]
    }
    /// Counted from the grains' flags, so a resumed run (whose module state is not in
    /// the checkpoint) reports the same count.
    fn sample(&self, world: &World, out: &mut Vec<f64>) {
        out.push(world.grains.flags.iter().filter(|f| f.has(GrainFlags::VERTICAL_ONLY)).count() as f64);
    }
}

/// Parameters of `plane-wall`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PlaneWallParams {
    /// Name of the wall (unique among the scene's walls).
    pub name: String,
    /// A point on the plane, m.
    pub point: DVec3,
    /// Normal pointing into the grains (normalised).
    pub normal: DVec3,
}

impl Default for PlaneWallParams {
    fn default() -> Self {
        Self { name: "plane".into(), point: DVec3::ZERO, normal: DVec3::Z }
    }
}

impl PluginConfig for PlaneWallParams {
    fn validate(&self) -> Vec<ParamError> {
        let mut e = Vec::new();
        if !(self.normal.is_finite() && self.normal.length() > 0.0) {
            e.push(ParamError::new("normal", "the normal must be a non-zero vector"));
        }
        if !self.point.is_finite() {
            e.push(ParamError::new("point", "must be finite"));
        }
        if self.name.is_empty() {
            e.push(ParamError::new("name", "must not be empty"));
        }
        e
    }
    fn build(&self, _ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        Ok(ModuleInstance::Boundary(Box::new(PlaneWall { params: self.clone() })))
    }
}

/// A static frictionless plane anywhere in the box, removed when its last stage ends
/// (e.g. a temporary support of a flank face during relaxation).
pub struct PlaneWall {
    params: PlaneWallParams,
}

impl BoundaryCondition for PlaneWall {
    fn touches_grains_each_step(&self) -> bool {
        false
    }
    fn name(&self) -> &str {
        "plane-wall"
    }
    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError> {
        if world.walls.find(&self.params.name).is_none() {
            let size = world.domain.size();
            let area = size.x * size.y * size.z / size.max_element();
            world.walls.add(Wall::fixed(&self.params.name, self.params.normal, self.params.point, area));
        }
        Ok(())
    }
    fn end_stage(&mut self, world: &mut World) {
        if let Some(k) = world.walls.find(&self.params.name) {
            world.walls.walls.remove(k);
        }
    }
}

/// Registers `gravity`, `lateral-walls`, `plane-wall`, `frozen-layers` and `pour`.
pub struct BoundariesPlugin;

impl Plugin for BoundariesPlugin {
    fn build(&self, registry: &mut Registry) -> Result<(), RegistryError> {
        registry.register(TypedFactory::<GravityParams>::new(
            "gravity",
            ModuleKind::Boundary,
            "body force m g on every grain",
            "acceleration: m/s², g vector (Table 1: (0, 0, -9.81))",
        ))?;
        registry.register(TypedFactory::<LateralWallsParams>::new(
            "lateral-walls",
            ModuleKind::Boundary,
            "static frictionless walls on faces of the box",
            "faces: list of x-, x+, y-, y+, z-, z+ (default: all but z+)",
        ))?;
        registry.register(TypedFactory::<PlaneWallParams>::new(
            "plane-wall",
            ModuleKind::Boundary,
            "a static frictionless plane anywhere (removed when its stages end)",
            "name: wall name (\"plane\")\n\
             point: m, a point on the plane\n\
             normal: unit normal pointing into the grains",
        ))?;
        registry.register(TypedFactory::<FrozenLayersParams>::new(
            "frozen-layers",
            ModuleKind::Boundary,
            "bed base and till frozen to the ice move only vertically (DESIGN §3)",
            "bottom: multiples of the mean radius above the box floor (1.5)\n\
             top: multiples of the largest diameter below the ice wall (4; 0 = none)\n\
             wall: name of the wall the top layer follows (\"ice\")",
        ))?;
        registry.register(TypedFactory::<PourParams>::new(
            "pour",
            ModuleKind::Boundary,
            "grains poured into the running scene in a box at a rate, without overlap (LAMMPS fix pour)",
            "region: (lo: m, hi: m), the box every poured grain lies inside\n\
             rate: grains/s (mean; batches of about rate · interval)\n\
             count: grains to pour in all\n\
             radius: (min, max) m, uniform\n\
             density: kg/m³ (2600)\n\
             velocity: m/s, of every new grain ((0, 0, 0))\n\
             interval: s between batches (0.01)\n\
             attempts: centres tried per grain before it is not placed (100)\n\
             seed: Some(u64), or None for the scenario's seed",
        ))
    }
}
