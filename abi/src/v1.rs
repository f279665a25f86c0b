//! ABI version 1, the author's side: one record per grain and per pair.
//!
//! A version-1 plugin implements this module's [`ContactPlugin`] and [`ContactLaw`]
//! (`pair_forces` gets a chunk of [`PairC`] records, their springs as `DVec3` and one
//! [`PairForceC`] slot per pair; [`Grains`] has one `DVec3` per grain) and declares
//! itself with [`declare_plugin_v1!`](crate::declare_plugin_v1). esker still loads such
//! libraries, through an adapter that copies the grain state into records once per step
//! and each block's pairs, springs and results in and out: slower than version 2, with
//! the same results. New plugins use version 2 (the crate root).

use std::ffi::c_void;

use glam::DVec3;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::author::{slice, slice_mut, Domain};
use crate::export::{factory_fns, guard, Factory};
use crate::types::{
    ContactCall, FactoryDecl, GrainArrays, MessageSink, PairC, PairForceC, PluginDeclaration, StrRef, WallCall,
    WallContactC, KIND_CONTACT, STATUS_OK,
};
use crate::version::BLOCK_V1;

/// The grains, one `DVec3` record per grain.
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

/// Read-only inputs of a version-1 contact-law call.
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


/// [`Factory`] of a version-1 plugin.
pub(crate) struct V1<P>(std::marker::PhantomData<P>);

impl<P: ContactPlugin> Factory for V1<P> {
    type Params = P::Params;
    type Law = P::Law;
    fn validate(p: &P::Params) -> Vec<(String, String)> {
        P::validate(p)
    }
    fn build(p: &P::Params) -> Result<P::Law, String> {
        P::build(p)
    }
}

unsafe extern "C" fn ffi_max_stiffness<P: ContactPlugin>(
    instance: *const c_void,
    grains: *const GrainArrays,
    out: *mut f64,
    sink: *const MessageSink,
) -> i32 {
    guard(sink, || {
        // SAFETY: the host passes an instance made by `create` and valid grain arrays.
        unsafe {
            let law = &*(instance as *const P::Law);
            let g = Grains::from_raw(&*grains);
            *out = law.max_stiffness(&g);
        }
        STATUS_OK
    })
}

unsafe extern "C" fn ffi_pair_forces<P: ContactPlugin>(
    instance: *const c_void,
    call: *const ContactCall,
    sink: *const MessageSink,
) -> i32 {
    guard(sink, || {
        // SAFETY: the host's call covers `count` pairs, springs and results it owns.
        unsafe {
            let law = &*(instance as *const P::Law);
            let c = &*call;
            let ctx = Context { grains: Grains::from_raw(&c.grains), domain: Domain::from_c(&c.domain), dt: c.dt };
            let pairs = slice(c.pairs, c.count);
            let history = slice_mut(c.history, c.count);
            let out = slice_mut(c.out, c.count);
            law.pair_forces(&ctx, pairs, history, out);
        }
        STATUS_OK
    })
}

unsafe extern "C" fn ffi_wall_forces<P: ContactPlugin>(
    instance: *const c_void,
    call: *const WallCall,
    sink: *const MessageSink,
) -> i32 {
    guard(sink, || {
        // SAFETY: as in `ffi_pair_forces`.
        unsafe {
            let law = &*(instance as *const P::Law);
            let c = &*call;
            let ctx = Context { grains: Grains::from_raw(&c.grains), domain: Domain::from_c(&c.domain), dt: c.dt };
            let contacts = slice_mut(c.contacts, c.count);
            law.wall_forces(&ctx, contacts);
        }
        STATUS_OK
    })
}

/// The version-1 declaration of a [`ContactPlugin`] (used by
/// [`declare_plugin_v1!`](crate::declare_plugin_v1)).
pub const fn contact_factory<P: ContactPlugin>() -> FactoryDecl {
    let f = factory_fns::<V1<P>>();
    FactoryDecl {
        name: StrRef::from_static(P::NAME),
        kind: KIND_CONTACT,
        summary: StrRef::from_static(P::SUMMARY),
        parameter_docs: StrRef::from_static(P::PARAMETER_DOCS),
        default_params: f.0,
        validate: f.1,
        create: f.2,
        destroy: f.3,
        max_stiffness: ffi_max_stiffness::<P>,
        pair_forces: ffi_pair_forces::<P>,
        wall_forces: ffi_wall_forces::<P>,
    }
}

/// A version-1 plugin declaration over static factories (used by
/// [`declare_plugin_v1!`](crate::declare_plugin_v1)).
pub const fn declaration(name: &'static str, version: &'static str, factories: &'static [FactoryDecl]) -> PluginDeclaration {
    PluginDeclaration {
        abi: BLOCK_V1,
        name: StrRef::from_static(name),
        version: StrRef::from_static(version),
        factory_count: factories.len(),
        factories: factories.as_ptr(),
    }
}
