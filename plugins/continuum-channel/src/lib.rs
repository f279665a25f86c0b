//! # esker-continuum-channel
//!
//! The 1D continuum model of a soft-bed subglacial channel of Damsgaard et al. (2017),
//! §2.1 and §3 (Eqs 1–6, 15, 16, Fig 12), as an esker model plugin named
//! `continuum-channel`.
//!
//! Along the channel coordinate s (head at s = 0, terminus at s = L, water flowing to +s):
//!
//! - water flux Q from Eq 6, ∂Q/∂s = ṁ;
//! - channel effective pressure P_c = P_i − P_w from the turbulent friction balance
//!   ∂P_c/∂s = F Q|Q|/S^(8/3) − ψ (Eq 5 with the sign derived from P_c = P_i − P_w; the
//!   printed sign is available as [`params::PressureGradient::AsPrinted`]), P_c(L) = 0,
//!   with F = ρ_w g n'² [2(π+2)²/π]^(2/3) (the paper prints n'; only n'² balances units);
//! - cross-section S from the Exner equation (Eq 1) with Meyer-Peter–Müller bedload
//!   (Eq 2) and Darcy–Weisbach shear stress, limited to [S_min, S_max] where S_max comes
//!   from the sediment closure law ([`closure::SedimentClosure`]): the paper's plastic
//!   limit (Eqs 15–16) or a viscous-creep closure (Walder & Fowler 1994, Ng 2000 style).
//!
//! The melt input may vary in time and the bed and ice may come from CSV ([`forcing`]);
//! runs outside the model's stated range raise warnings ([`model::Warnings`]); [`season`]
//! draws space-time diagrams of a run. The numerics (implicit, second order in space,
//! bounded, adaptive) are described in [`solver`]; the science and the defaults in
//! `docs/continuum.md`.

pub mod closure;
pub mod forcing;
pub mod model;
pub mod output;
pub mod params;
pub mod physics;
pub mod season;
pub mod solver;

use esker_core::error::{ModelError, ParamError};
use esker_core::plugin::{BuildContext, ModuleInstance, ModuleKind, Plugin, PluginConfig, Registry, RegistryError, TypedFactory};

pub use model::ContinuumChannelModel;
pub use params::ContinuumChannelParams;
pub use solver::ChannelSolver;

impl PluginConfig for ContinuumChannelParams {
    fn validate(&self) -> Vec<ParamError> {
        self.check()
    }
    fn build(&self, ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        Ok(ModuleInstance::Model(Box::new(ContinuumChannelModel::new(self, &ctx.scenario_dir)?)))
    }
}

/// Registers the `continuum-channel` model factory.
pub struct ContinuumChannelPlugin;

impl Plugin for ContinuumChannelPlugin {
    fn build(&self, registry: &mut Registry) -> Result<(), RegistryError> {
        registry.register(TypedFactory::<ContinuumChannelParams>::new(
            model::KIND,
            ModuleKind::Model,
            "1D soft-bed subglacial channel (Damsgaard et al. 2017, Eqs 1-6, 15-16): Q, P_c and S along s, plastic or viscous till closure",
            params::PARAMETER_DOCS,
        ))
    }
}
