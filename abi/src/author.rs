//! The plugin author's side: safe views of the host's data and the traits to implement.
//!
//! A plugin implements [`ContactPlugin`] (its name, its parameters as a serde type with a
//! `Default`, their checks, the build) and [`ContactLaw`] (the batch kernels: the largest
//! stiffness, the forces of a chunk of pairs, the grain-wall forces), and never touches a
//! raw pointer: the generated functions (see `export`) hand it slices over the host's
//! arrays ([`Grains`]), the box with the host's minimum-image convention ([`Domain`],
//! the same arithmetic as esker-core's, so results match bit for bit) and the time step
//! ([`Context`]). Parameters arrive as RON text and are parsed as esker parses its own
//! ([`parse_params`], implicit `Some`).

use glam::DVec3;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::types::{DomainC, GrainArrays, PairC, PairForceC, WallContactC};

/// The grains, as slices.
#[derive(Debug, Clone, Copy)]
pub struct Grains<'a> {
    /// Centres, m.
    pub position: &'a [DVec3],
    /// Velocities, m/s.
    pub velocity: &'a [DVec3],
    /// Angular velocities, rad/s.
    pub angular_velocity: &'a [DVec3],
    /// Radii, m.
    pub radius: &'a [f64],
    /// Masses, kg.
    pub mass: &'a [f64],
}

pub(crate) unsafe fn slice<'a, T>(ptr: *const T, len: usize) -> &'a [T] {
    if len == 0 || ptr.is_null() {
        &[]
    } else {
        std::slice::from_raw_parts(ptr, len)
    }
}

pub(crate) unsafe fn slice_mut<'a, T>(ptr: *mut T, len: usize) -> &'a mut [T] {
    if len == 0 || ptr.is_null() {
        &mut []
    } else {
        std::slice::from_raw_parts_mut(ptr, len)
    }
}

impl Grains<'_> {
    /// Slices over the host's arrays.
    ///
    /// # Safety
    /// Every pointer must point to `count` valid elements that outlive the view.
    pub unsafe fn from_raw(g: &GrainArrays) -> Self {
        let n = g.count;
        Grains {
            position: slice(g.position, n),
            velocity: slice(g.velocity, n),
            angular_velocity: slice(g.angular_velocity, n),
            radius: slice(g.radius, n),
            mass: slice(g.mass, n),
        }
    }

    /// Number of grains.
    pub fn len(&self) -> usize {
        self.radius.len()
    }

    /// Whether there are no grains.
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }
}

/// The box, with the host's minimum-image convention.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Domain {
    /// Lower corner, m.
    pub lo: DVec3,
    /// Upper corner, m.
    pub hi: DVec3,
    /// Periodic axes.
    pub periodic: [bool; 3],
}

impl Domain {
    /// From the C struct.
    pub fn from_c(d: &DomainC) -> Self {
        Domain { lo: d.lo, hi: d.hi, periodic: [d.periodic & 1 != 0, d.periodic & 2 != 0, d.periodic & 4 != 0] }
    }

    /// The C struct.
    pub fn to_c(&self) -> DomainC {
        let p = self.periodic;
        DomainC { lo: self.lo, hi: self.hi, periodic: p[0] as u32 | (p[1] as u32) << 1 | (p[2] as u32) << 2 }
    }

    /// Shortest image of a separation along periodic axes (the same arithmetic as
    /// esker-core's `Domain::min_image`, so results match bit for bit).
    #[inline]
    pub fn min_image(&self, mut d: DVec3) -> DVec3 {
        let l = self.hi - self.lo;
        if self.periodic[0] {
            d.x -= l.x * (d.x / l.x).round();
        }
        if self.periodic[1] {
            d.y -= l.y * (d.y / l.y).round();
        }
        if self.periodic[2] {
            d.z -= l.z * (d.z / l.z).round();
        }
        d
    }
}

/// Read-only inputs of a contact-law call.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    /// The grains.
    pub grains: Grains<'a>,
    /// The box.
    pub domain: Domain,
    /// Time step, s.
    pub dt: f64,
}

/// A grain-grain and grain-wall contact law inside a plugin, called on batches (the
/// same contract as esker-core's `ContactLaw`). Called from several host threads at
/// once on disjoint chunks: use no interior mutability without synchronisation, and no
/// thread pools of your own.
pub trait ContactLaw: Send + Sync + 'static {
    /// Largest contact stiffness among the grains, N/m (sets Δt = ε / sqrt(max k / min m)).
    fn max_stiffness(&self, grains: &Grains<'_>) -> f64;
    /// Forces of a chunk of pairs: `out[k]` is the result of `pairs[k]`; `history[k]` is
    /// its tangential spring, m, updated in place.
    fn pair_forces(&self, ctx: &Context<'_>, pairs: &[PairC], history: &mut [DVec3], out: &mut [PairForceC]);
    /// Normal forces of grain-wall contacts (walls are frictionless): write `force`.
    fn wall_forces(&self, ctx: &Context<'_>, contacts: &mut [WallContactC]);
}

/// A named factory of contact laws: parameters, their checks, and the build.
pub trait ContactPlugin: 'static {
    /// The name scenarios use; must not clash with any other plugin.
    const NAME: &'static str;
    /// One-line description.
    const SUMMARY: &'static str;
    /// One line per parameter: `name: unit, meaning`.
    const PARAMETER_DOCS: &'static str;
    /// The parameters, parsed from the module's `params` (RON, with implicit `Some`).
    /// Its `Default` is what a module without `params` gets.
    type Params: Serialize + DeserializeOwned + Default;
    /// The law it builds.
    type Law: ContactLaw;
    /// Physical and consistency checks: `(field, message)` per problem.
    fn validate(_params: &Self::Params) -> Vec<(String, String)> {
        Vec::new()
    }
    /// Builds the law from validated parameters.
    fn build(params: &Self::Params) -> Result<Self::Law, String>;
}

/// Parses RON parameters the way esker passes them (implicit `Some`).
pub fn parse_params<T: DeserializeOwned>(text: &str) -> Result<T, String> {
    ron::Options::default()
        .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
        .from_str(text)
        .map_err(|e| e.to_string())
}

/// The text of a panic payload.
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(a panic without a message)".to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domain_round_trips_and_wraps() {
        let d = Domain { lo: DVec3::ZERO, hi: DVec3::new(1.0, 2.0, 3.0), periodic: [true, false, true] };
        assert_eq!(Domain::from_c(&d.to_c()), d);
        let m = d.min_image(DVec3::new(0.9, 1.5, -2.0));
        assert!((m.x + 0.1).abs() < 1e-12 && m.y == 1.5 && (m.z - 1.0).abs() < 1e-12);
    }

    #[test]
    fn implicit_some_params() {
        #[derive(serde::Deserialize, Debug)]
        struct P {
            a: Option<f64>,
            b: u32,
        }
        let p: P = parse_params("(a: 2.5, b: 3)").unwrap();
        assert_eq!((p.a, p.b), (Some(2.5), 3));
        assert!(parse_params::<P>("(a: 1.0)").unwrap_err().contains("b"));
    }
}
