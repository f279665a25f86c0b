//! Shared types of the pore-fluid boundary conditions.
//!
//! A boundary-condition module (the `channel-bc` plugin) writes a [`FluidBoundary`] into
//! [`crate::plugin::World::fluid_boundary`] when its stage begins; a fluid solver (the
//! `darcy` plugin) reads it every fluid step. The spec names, for each of the six faces
//! of the fluid grid's box, whether the pressure is held there or water may not pass
//! (or enters at a given rate), and the prescribed pressure field the held faces and the
//! initial state take their values from. Pressures are deviations from hydrostatic, Pa
//! (paper Eq 14: `p_f`).
//!
//! The z faces are those of the fluid grid, whose top follows the ice wall: a held top
//! face is the ice-bed interface and the channel roof.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// A face of the fluid grid's box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Face {
    /// x = x_lo.
    XLo,
    /// x = x_hi.
    XHi,
    /// y = y_lo.
    YLo,
    /// y = y_hi.
    YHi,
    /// The bottom, z = z_lo.
    ZLo,
    /// The top (follows the ice wall when the grid does).
    ZHi,
}

impl Face {
    /// All faces, in the order of [`FluidBoundary::faces`].
    pub const ALL: [Face; 6] = [Face::XLo, Face::XHi, Face::YLo, Face::YHi, Face::ZLo, Face::ZHi];

    /// Position in [`Face::ALL`].
    #[inline]
    pub fn index(self) -> usize {
        self as usize
    }

    /// Axis normal to the face (0 = x, 1 = y, 2 = z).
    #[inline]
    pub fn axis(self) -> usize {
        self.index() / 2
    }

    /// Whether the face is the upper one of its axis.
    #[inline]
    pub fn upper(self) -> bool {
        self.index() % 2 == 1
    }

    /// The face of an axis.
    #[inline]
    pub fn of(axis: usize, upper: bool) -> Face {
        Face::ALL[2 * axis + upper as usize]
    }

    /// Short name, as `lateral-walls` spells faces: `x-`, `x+`, ..., `z+`.
    pub fn name(self) -> &'static str {
        ["x-", "x+", "y-", "y+", "z-", "z+"][self.index()]
    }
}

/// What holds on one face.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum FaceCondition {
    /// Fixed pressure (Dirichlet): the prescribed field [`FluidBoundary::pressure`]
    /// evaluated on the face.
    Pressure,
    /// Fixed pressure (Dirichlet) of this value, Pa.
    FixedPressure(f64),
    /// No flow through the face (zero normal Darcy flux).
    NoFlow,
    /// Prescribed Darcy flux into the domain through the face, m/s (negative: out).
    Inflow(f64),
}

impl FaceCondition {
    /// Whether the face holds the pressure.
    #[inline]
    pub fn is_pressure(self) -> bool {
        matches!(self, FaceCondition::Pressure | FaceCondition::FixedPressure(_))
    }
}

/// A linear pressure field p(x) = `value` + `gradient` · (x − `origin`), Pa.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LinearPressure {
    /// Pressure at `origin`, Pa.
    pub value: f64,
    /// Gradient, Pa/m (the wet channel runs: (dp/dx, 0, 0)).
    pub gradient: DVec3,
    /// Reference point, m.
    pub origin: DVec3,
}

impl LinearPressure {
    /// The field at `x`, Pa.
    #[inline]
    pub fn at(&self, x: DVec3) -> f64 {
        self.value + self.gradient.dot(x - self.origin)
    }
}

impl Default for LinearPressure {
    fn default() -> Self {
        Self { value: 0.0, gradient: DVec3::ZERO, origin: DVec3::ZERO }
    }
}

/// The pressure the fluid starts from when its stage begins.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum InitialPressure {
    /// The prescribed field [`FluidBoundary::pressure`] (the wet runs: linear in x).
    Prescribed,
    /// Hydrostatic everywhere (deviation 0).
    Hydrostatic,
    /// A uniform deviation, Pa (e.g. a suddenly applied load: Terzaghi consolidation).
    Uniform(f64),
}

/// The fluid boundary conditions of a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FluidBoundary {
    /// Condition of each face, in [`Face::ALL`] order.
    pub faces: [FaceCondition; 6],
    /// The prescribed field that [`FaceCondition::Pressure`] faces hold and
    /// [`InitialPressure::Prescribed`] starts from.
    pub pressure: LinearPressure,
    /// The initial state.
    pub initial: InitialPressure,
}

impl FluidBoundary {
    /// A drained top (p = 0 at the top face), no flow through the other faces, starting
    /// hydrostatic: what a fluid solver assumes when the scene declares no conditions.
    pub fn drained_top() -> Self {
        let mut faces = [FaceCondition::NoFlow; 6];
        faces[Face::ZHi.index()] = FaceCondition::Pressure;
        Self { faces, pressure: LinearPressure::default(), initial: InitialPressure::Hydrostatic }
    }

    /// The condition on `face`.
    #[inline]
    pub fn face(&self, face: Face) -> FaceCondition {
        self.faces[face.index()]
    }

    /// The pressure held at point `x` of `face`, if the face holds the pressure, Pa.
    #[inline]
    pub fn face_pressure(&self, face: Face, x: DVec3) -> Option<f64> {
        match self.face(face) {
            FaceCondition::Pressure => Some(self.pressure.at(x)),
            FaceCondition::FixedPressure(p) => Some(p),
            _ => None,
        }
    }

    /// The initial pressure at `x`, Pa.
    #[inline]
    pub fn initial_at(&self, x: DVec3) -> f64 {
        match self.initial {
            InitialPressure::Prescribed => self.pressure.at(x),
            InitialPressure::Hydrostatic => 0.0,
            InitialPressure::Uniform(p) => p,
        }
    }

    /// Whether some face holds the pressure (otherwise the pressure level floats).
    pub fn has_pressure_face(&self) -> bool {
        self.faces.iter().any(|f| f.is_pressure())
    }
}

impl Default for FluidBoundary {
    fn default() -> Self {
        Self::drained_top()
    }
}
