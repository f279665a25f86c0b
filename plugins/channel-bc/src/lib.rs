//! # `channel-bc`: pore-pressure boundary conditions of the wet channel runs
//!
//! Paper §2.3 and Fig 4, DESIGN §4: the water pressure is held at the far lateral
//! boundary (x = 0) and at the top (the ice-bed interface and the channel), water cannot
//! pass the channel's symmetry plane (+x), the bottom or the y faces, and the pressure
//! starts linear in x with the prescribed gradient dp/dx. Pressures are deviations from
//! hydrostatic (Eq 14's p_f); buoyancy is the fluid solver's separate term.
//!
//! The module only *declares* the conditions: when its stage begins it writes a
//! [`FluidBoundary`] into [`World::fluid_boundary`], which the fluid solver (`darcy`)
//! reads every fluid step; when the stage ends it removes it. Every face's kind is a
//! parameter, so another layout (a drained bottom, an inflow through a face, a fixed
//! pressure on one face) is one scenario file away:
//!
//! ```ron
//! (plugin: "channel-bc", params: (
//!     gradient: (-1000.0, 0.0, 0.0),      // dp/dx = -1 kPa/m: water flows towards +x
//!     faces: (x_lo: Pressure, x_hi: NoFlow, y_lo: NoFlow, y_hi: NoFlow,
//!             z_lo: NoFlow, z_hi: Pressure),
//!     initial: Prescribed,
//! ))
//! ```
//!
//! The prescribed field is p(x) = `reference_pressure` + `gradient` · (x − x_ref) with
//! x_ref = `reference_point`, by default the domain's upper corner: with an x gradient
//! the pressure is `reference_pressure` on the channel's symmetry plane x = x_hi and
//! −dp/dx · L_x at x = 0, as in the authors' setup (p = dpdx·(L − x)). A `Pressure` face
//! holds that field's value at each face point (the top face: linear in x along the
//! ice-bed interface and over the channel); `FixedPressure(p)` holds a constant.

use esker_core::error::{ModelError, ParamError};
use esker_core::fluid::{Face, FaceCondition, FluidBoundary, InitialPressure, LinearPressure};
use esker_core::plugin::{
    BoundaryCondition, BuildContext, ModuleInstance, ModuleKind, Plugin, PluginConfig, Registry, RegistryError,
    TypedFactory, World,
};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// The condition of each face of the fluid grid's box.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Faces {
    /// x = 0: the far lateral boundary (paper: fixed pressure).
    pub x_lo: FaceCondition,
    /// x = L_x: the channel's symmetry plane (paper: no flow).
    pub x_hi: FaceCondition,
    /// y = 0 (paper: no flow).
    pub y_lo: FaceCondition,
    /// y = L_y (paper: no flow).
    pub y_hi: FaceCondition,
    /// The bottom (paper: no flow).
    pub z_lo: FaceCondition,
    /// The top: the ice-bed interface and the channel roof (paper: fixed pressure).
    pub z_hi: FaceCondition,
}

impl Default for Faces {
    fn default() -> Self {
        Self {
            x_lo: FaceCondition::Pressure,
            x_hi: FaceCondition::NoFlow,
            y_lo: FaceCondition::NoFlow,
            y_hi: FaceCondition::NoFlow,
            z_lo: FaceCondition::NoFlow,
            z_hi: FaceCondition::Pressure,
        }
    }
}

impl Faces {
    /// The faces in [`Face::ALL`] order.
    pub fn to_array(&self) -> [FaceCondition; 6] {
        [self.x_lo, self.x_hi, self.y_lo, self.y_hi, self.z_lo, self.z_hi]
    }
}

/// Parameters of `channel-bc`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ChannelBcParams {
    /// Gradient of the prescribed pressure field, Pa/m. The wet runs sweep dp/dx =
    /// −0.1e3, −1e3, −10e3 Pa/m along x (negative: pressure falls towards the channel).
    pub gradient: DVec3,
    /// Point where the prescribed field equals `reference_pressure`, m (None: the
    /// domain's upper corner, so the field is `reference_pressure` at x = x_hi).
    pub reference_point: Option<DVec3>,
    /// Prescribed pressure deviation at `reference_point`, Pa.
    pub reference_pressure: f64,
    /// Condition of each face.
    pub faces: Faces,
    /// Initial pressure: `Prescribed` (the linear field), `Hydrostatic` or `Uniform(p)`.
    pub initial: InitialPressure,
}

impl Default for ChannelBcParams {
    fn default() -> Self {
        Self {
            gradient: DVec3::new(-1.0e3, 0.0, 0.0),
            reference_point: None,
            reference_pressure: 0.0,
            faces: Faces::default(),
            initial: InitialPressure::Prescribed,
        }
    }
}

impl PluginConfig for ChannelBcParams {
    fn validate(&self) -> Vec<ParamError> {
        let mut e = Vec::new();
        if !self.gradient.is_finite() {
            e.push(ParamError::new("gradient", "must be finite (Pa/m)"));
        }
        if let Some(p) = self.reference_point {
            if !p.is_finite() {
                e.push(ParamError::new("reference_point", "must be finite (m)"));
            }
        }
        if !self.reference_pressure.is_finite() {
            e.push(ParamError::new("reference_pressure", "must be finite (Pa)"));
        }
        for (face, c) in Face::ALL.iter().zip(self.faces.to_array()) {
            let field = format!("faces.{}", ["x_lo", "x_hi", "y_lo", "y_hi", "z_lo", "z_hi"][face.index()]);
            match c {
                FaceCondition::FixedPressure(p) if !p.is_finite() => {
                    e.push(ParamError::new(field, format!("fixed pressure {p} Pa must be finite")))
                }
                FaceCondition::Inflow(q) if !q.is_finite() => {
                    e.push(ParamError::new(field, format!("inflow {q} m/s must be finite")))
                }
                _ => {}
            }
        }
        if let InitialPressure::Uniform(p) = self.initial {
            if !p.is_finite() {
                e.push(ParamError::new("initial", format!("uniform initial pressure {p} Pa must be finite")));
            }
        }
        e
    }
    fn build(&self, _ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        Ok(ModuleInstance::Boundary(Box::new(ChannelBc { params: self.clone() })))
    }
}

/// Declares the fluid boundary conditions for the stages it is active in.
pub struct ChannelBc {
    params: ChannelBcParams,
}

impl ChannelBc {
    /// The spec this module writes for a scene with `world`'s box.
    pub fn spec(&self, world: &World) -> FluidBoundary {
        let p = &self.params;
        FluidBoundary {
            faces: p.faces.to_array(),
            pressure: LinearPressure {
                value: p.reference_pressure,
                gradient: p.gradient,
                origin: p.reference_point.unwrap_or(world.domain.hi),
            },
            initial: p.initial,
        }
    }
}

impl BoundaryCondition for ChannelBc {
    fn touches_grains_each_step(&self) -> bool {
        false
    }
    fn name(&self) -> &str {
        "channel-bc"
    }
    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError> {
        world.fluid_boundary = Some(self.spec(world));
        Ok(())
    }
    fn end_stage(&mut self, world: &mut World) {
        world.fluid_boundary = None;
    }
}

/// Registers `channel-bc`.
pub struct ChannelBcPlugin;

impl Plugin for ChannelBcPlugin {
    fn build(&self, registry: &mut Registry) -> Result<(), RegistryError> {
        registry.register(TypedFactory::<ChannelBcParams>::new(
            "channel-bc",
            ModuleKind::Boundary,
            "pore-pressure boundary conditions per face (fixed pressure / no flow / inflow) and the initial linear pressure of the wet channel runs",
            "gradient: Pa/m, gradient of the prescribed field p(x) = reference_pressure + gradient·(x − reference_point) ((-1e3, 0, 0))\n\
             reference_point: m, where the field is reference_pressure (None: the domain's upper corner, i.e. the channel plane x = x_hi)\n\
             reference_pressure: Pa, deviation from hydrostatic there (0)\n\
             faces: (x_lo, x_hi, y_lo, y_hi, z_lo, z_hi), each Pressure (hold the field), FixedPressure(Pa), NoFlow or Inflow(m/s) ((Pressure, NoFlow, NoFlow, NoFlow, NoFlow, Pressure))\n\
             initial: Prescribed (the field), Hydrostatic or Uniform(Pa) (Prescribed)",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_the_paper_layout_and_field_is_zero_at_the_channel_plane() {
        let m = ChannelBc { params: ChannelBcParams::default() };
        let mut w = World::default();
        w.domain.lo = DVec3::ZERO;
        w.domain.hi = DVec3::new(3.0, 0.15, 0.9);
        let s = m.spec(&w);
        assert!(s.face(Face::XLo).is_pressure() && s.face(Face::ZHi).is_pressure());
        for f in [Face::XHi, Face::YLo, Face::YHi, Face::ZLo] {
            assert_eq!(s.face(f), FaceCondition::NoFlow);
        }
        // p = dpdx (x - L): 3 kPa at x = 0, 0 on the channel plane.
        assert!((s.pressure.at(DVec3::new(0.0, 0.1, 0.4)) - 3.0e3).abs() < 1e-9);
        assert!(s.pressure.at(DVec3::new(3.0, 0.0, 0.0)).abs() < 1e-12);
        assert_eq!(s.initial_at(DVec3::new(1.0, 0.0, 0.0)), s.pressure.at(DVec3::new(1.0, 0.0, 0.0)));
    }

    #[test]
    fn faces_parse_from_ron_and_bad_values_are_refused() {
        let p: ChannelBcParams =
            ron::from_str("(gradient: (0.0, 0.0, 0.0), faces: (z_lo: Inflow(1e-6), x_hi: FixedPressure(5.0)), initial: Uniform(2.0))")
                .unwrap();
        assert_eq!(p.faces.z_lo, FaceCondition::Inflow(1e-6));
        assert_eq!(p.faces.x_hi, FaceCondition::FixedPressure(5.0));
        assert_eq!(p.faces.x_lo, FaceCondition::Pressure);
        assert!(p.validate().is_empty());
        let bad = ChannelBcParams { gradient: DVec3::new(f64::NAN, 0.0, 0.0), ..Default::default() };
        assert_eq!(bad.validate()[0].field, "gradient");
        assert!(ron::from_str::<ChannelBcParams>("(facez: ())").is_err());
    }
}
