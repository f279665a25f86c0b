//! The parameters of `darcy` ([`DarcyParams`]: fluid constants with their Table 1 values,
//! the porosity caps, the grid and the solver settings), the choice of the porosity-source
//! term of Eq 14 ([`Forcing`]), the checks a scenario's values get before a run, and the
//! build of the module from them.

use esker_core::error::{ModelError, ParamError};
use esker_core::plugin::{BuildContext, ModuleInstance, PluginConfig};
use serde::{Deserialize, Serialize};

use crate::Darcy;

/// Which porosity-source term Eq 14 gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Forcing {
    /// −1/(β_f φ (1−φ)) (∂φ/∂t + v̄·∇φ): fluid and solid mass balance (Goren et al. 2011)
    /// and the authors' code.
    Consistent,
    /// −1/(β_f (1−φ)) (∂φ/∂t + v̄·∇φ), as Eq 14 is printed.
    Printed,
    /// No porosity source (pure diffusion; for tests and comparisons).
    Off,
}

/// Parameters of `darcy`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DarcyParams {
    /// Dynamic viscosity μ_f, Pa s (Table 1, scaled model time: 1.797e-6).
    pub viscosity: f64,
    /// Adiabatic fluid compressibility β_f, 1/Pa (Table 1, scaled: 1.426e-8).
    pub compressibility: f64,
    /// Permeability prefactor k_c, m² (Table 1: 3.5e-13).
    pub permeability_prefactor: f64,
    /// Fluid density ρ_f, kg/m³ (buoyancy, Eq 12).
    pub density: f64,
    /// Upper porosity cap in the equations (paper: 0.9, so the channel stays porous).
    pub porosity_max: f64,
    /// Lower porosity cap (not in the paper; a guard for cells that the kernel overfills).
    pub porosity_min: f64,
    /// Fluid cell size, m (None: twice the default contact cell, 2 (2 r_max + 0.2 r̄), as
    /// the authors used). Each axis gets ⌊L / cell_size⌋ cells (at least one).
    pub cell_size: Option<f64>,
    /// Wall whose height the grid's top follows (None or absent wall: the box top).
    pub follow_wall: Option<String>,
    /// Grain steps per fluid step (1: every step; larger is cheaper and less accurate).
    pub step_interval: u32,
    /// Relative residual ‖b − A p‖₂/‖b‖₂ each fluid step must reach.
    pub tolerance: f64,
    /// Conjugate-gradient iterations after which a fluid step fails.
    pub max_iterations: u32,
    /// Porosity-source term of Eq 14.
    pub forcing: Forcing,
}

impl Default for DarcyParams {
    fn default() -> Self {
        Self {
            viscosity: 1.797e-6,
            compressibility: 1.426e-8,
            permeability_prefactor: 3.5e-13,
            density: 1000.0,
            porosity_max: 0.9,
            porosity_min: 0.1,
            cell_size: None,
            follow_wall: Some("ice".into()),
            step_interval: 1,
            tolerance: 1e-10,
            max_iterations: 2000,
            forcing: Forcing::Consistent,
        }
    }
}

impl PluginConfig for DarcyParams {
    fn validate(&self) -> Vec<ParamError> {
        let mut e = Vec::new();
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if !positive(self.viscosity) {
            e.push(ParamError::new("viscosity", format!("μ_f = {} Pa s must be positive", self.viscosity)));
        }
        if !positive(self.compressibility) {
            e.push(ParamError::new(
                "compressibility",
                format!("β_f = {} 1/Pa must be positive (an incompressible fluid makes Eq 14 singular)", self.compressibility),
            ));
        }
        if !positive(self.permeability_prefactor) {
            e.push(ParamError::new("permeability_prefactor", format!("k_c = {} m² must be positive", self.permeability_prefactor)));
        }
        if !(self.density >= 0.0 && self.density.is_finite()) {
            e.push(ParamError::new("density", format!("ρ_f = {} kg/m³ must be ≥ 0", self.density)));
        }
        if !(self.porosity_max > 0.0 && self.porosity_max < 1.0) {
            e.push(ParamError::new(
                "porosity_max",
                format!("{} must lie in (0, 1): at φ = 1 the permeability k_c φ³/(1−φ)² is infinite", self.porosity_max),
            ));
        }
        if !(self.porosity_min > 0.0 && self.porosity_min < self.porosity_max) {
            e.push(ParamError::new("porosity_min", format!("{} must lie in (0, porosity_max)", self.porosity_min)));
        }
        if let Some(h) = self.cell_size {
            if !positive(h) {
                e.push(ParamError::new("cell_size", format!("{h} m must be positive")));
            }
        }
        if self.step_interval == 0 {
            e.push(ParamError::new("step_interval", "must be ≥ 1 (grain steps per fluid step)"));
        }
        if !(self.tolerance > 0.0 && self.tolerance <= 1e-3) {
            e.push(ParamError::new("tolerance", format!("{} must lie in (0, 1e-3]", self.tolerance)));
        }
        if self.max_iterations == 0 {
            e.push(ParamError::new("max_iterations", "must be ≥ 1"));
        }
        e
    }
    fn build(&self, _ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        Ok(ModuleInstance::Fluid(Box::new(Darcy::new(self.clone()))))
    }
}
