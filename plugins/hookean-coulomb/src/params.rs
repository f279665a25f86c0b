//! The parameters of `hookean-coulomb` ([`HookeanCoulombParams`], defaults: the paper's
//! Table 1) with their checks, and how a Young's modulus becomes a stiffness
//! ([`ModulusConvention`]). The crate's overview says what each setting means for a user
//! of LAMMPS or LIGGGHTS.

use std::collections::BTreeMap;

use esker_core::error::{ModelError, ParamError};
use esker_core::plugin::{BuildContext, ModuleInstance, PluginConfig};
use serde::{Deserialize, Serialize};

use super::{HookeanCoulomb, MIN_RESTITUTION};

/// How a Young's modulus E becomes a contact stiffness.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
pub enum ModulusConvention {
    /// k = π E (r_i + r_j) / 4, wall π E r_i / 2: the authors' code (DESIGN §3), the
    /// default. Also written `Authors`.
    #[default]
    #[serde(alias = "Authors")]
    QuarterSum,
    /// k = π E (r_i + r_j) / 2, wall π E r_i: twice the stiffness for the same E.
    HalfSum,
}

/// Parameters of the Hookean-Coulomb law (defaults: the paper's Table 1).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HookeanCoulombParams {
    /// Young's modulus E, Pa (Table 1: 7e8); the stiffness follows from it by
    /// `modulus_convention` unless `normal_stiffness` is given.
    pub youngs_modulus: f64,
    /// How E becomes a stiffness ([`ModulusConvention`]; default `QuarterSum`, the
    /// authors' π E (r_i + r_j) / 4).
    pub modulus_convention: ModulusConvention,
    /// A constant normal stiffness k_n, N/m, for every grain pair and grain-wall contact
    /// (LAMMPS `gran/hooke/history` `kn` in `units si`, LIGGGHTS `hooke/stiffness`),
    /// instead of the one derived from `youngs_modulus`. None: derived.
    pub normal_stiffness: Option<f64>,
    /// A constant tangential stiffness k_t, N/m, for the spring of every grain pair (LAMMPS
    /// `gran/hooke/history` `kt`; `kt NULL` there means 2/7 k_n). None: k_t = k_n of
    /// each pair. On walls with friction it is also the grain-wall tangential stiffness
    /// (None there: k_t = the contact's k_n).
    pub tangential_stiffness: Option<f64>,
    /// Coulomb friction coefficient μ (Table 1: 0.5).
    pub friction: f64,
    /// Normal viscous damping γ_n, N s/m (0 in the paper), for every contact kind that
    /// has no coefficient of restitution.
    pub normal_damping: f64,
    /// Coefficient of restitution e of grain pairs, in [0.14, 1]: mass-scaled normal
    /// damping γ_n = 2 ζ(e) √(k_n m_eff) instead of `normal_damping` (module docs).
    /// None: `normal_damping`.
    pub restitution: Option<f64>,
    /// Coefficient of restitution of grain-wall contacts (m_eff = the grain's mass).
    /// None: `restitution` if given, else `normal_damping`.
    pub wall_restitution: Option<f64>,
    /// Tangential viscous damping γ_t, N s/m (0 in the paper), of pairs and of contacts
    /// on walls with friction.
    pub tangential_damping: f64,
    /// Mass-scaled normal damping as LAMMPS `gran/hooke` `gamma_n`, 1/s: the dashpot of
    /// each contact is γ_n = rate · m_eff, N s/m (a wall: the grain's mass), instead of
    /// `normal_damping`. None: `normal_damping` (or `restitution`, which takes
    /// precedence on the contacts it covers).
    pub normal_damping_rate: Option<f64>,
    /// Mass-scaled tangential damping as LAMMPS `gamma_t`, 1/s: γ_t = rate · m_eff
    /// instead of `tangential_damping`. None: `tangential_damping`.
    pub tangential_damping_rate: Option<f64>,
    /// Coulomb friction coefficient μ_w of grain-wall contacts on every wall (LAMMPS
    /// `fix wall/gran` `xmu`): a tangential spring with history on each contact, capped at
    /// μ_w times its normal force, as between grains. 0 (the default, the paper's walls):
    /// frictionless, no tangential force.
    pub wall_friction: f64,
    /// μ_w of single walls by name, over `wall_friction`: `{"z-": 0.5, "ice": 0.3}`. The
    /// names are the walls' (`x-` ... `z+` of `lateral-walls`, `ice` of the ice wall, a
    /// `plane-wall`'s `name`); a name no wall of the running stage has changes nothing.
    pub wall_friction_by_name: BTreeMap<String, f64>,
}

impl Default for HookeanCoulombParams {
    fn default() -> Self {
        Self {
            youngs_modulus: 7.0e8,
            modulus_convention: ModulusConvention::QuarterSum,
            normal_stiffness: None,
            tangential_stiffness: None,
            friction: 0.5,
            normal_damping: 0.0,
            restitution: None,
            wall_restitution: None,
            tangential_damping: 0.0,
            wall_friction: 0.0,
            wall_friction_by_name: BTreeMap::new(),
            normal_damping_rate: None,
            tangential_damping_rate: None,
        }
    }
}

impl PluginConfig for HookeanCoulombParams {
    fn validate(&self) -> Vec<ParamError> {
        let mut e = Vec::new();
        if !(self.youngs_modulus > 0.0 && self.youngs_modulus.is_finite()) {
            e.push(ParamError::new("youngs_modulus", format!("Young's modulus {} Pa must be positive", self.youngs_modulus)));
        }
        if let Some(k) = self.normal_stiffness {
            if !(k > 0.0 && k.is_finite()) {
                e.push(ParamError::new("normal_stiffness", format!("normal stiffness {k} N/m must be positive")));
            }
        }
        if let Some(kt) = self.tangential_stiffness {
            if !(kt > 0.0 && kt.is_finite()) {
                e.push(ParamError::new("tangential_stiffness", format!("tangential stiffness {kt} N/m must be positive")));
            }
        }
        if !(self.friction >= 0.0 && self.friction.is_finite()) {
            e.push(ParamError::new("friction", format!("friction coefficient {} must be ≥ 0", self.friction)));
        }
        if !(self.normal_damping >= 0.0) {
            e.push(ParamError::new("normal_damping", format!("damping {} N s/m must be ≥ 0", self.normal_damping)));
        }
        for (field, e_value) in [("restitution", self.restitution), ("wall_restitution", self.wall_restitution)] {
            if let Some(e_value) = e_value {
                if !(MIN_RESTITUTION..=1.0).contains(&e_value) {
                    e.push(ParamError::new(
                        field,
                        format!(
                            "coefficient of restitution {e_value} must lie in [{MIN_RESTITUTION}, 1]: a repulsive-only linear contact bounces back with at least e^-2 ≈ 0.135 while it is under-damped"
                        ),
                    ));
                }
            }
        }
        if self.restitution.is_some() && self.normal_damping != 0.0 {
            e.push(ParamError::new(
                "normal_damping",
                format!(
                    "normal_damping {} N s/m and restitution {} both set the grain pairs' normal dashpot: give one of them",
                    self.normal_damping,
                    self.restitution.unwrap_or_default()
                ),
            ));
        }
        if !(self.tangential_damping >= 0.0) {
            e.push(ParamError::new("tangential_damping", format!("damping {} N s/m must be ≥ 0", self.tangential_damping)));
        }
        for (field, rate, absolute, name) in [
            ("normal_damping_rate", self.normal_damping_rate, self.normal_damping, "normal_damping"),
            ("tangential_damping_rate", self.tangential_damping_rate, self.tangential_damping, "tangential_damping"),
        ] {
            if let Some(rate) = rate {
                if !(rate >= 0.0 && rate.is_finite()) {
                    e.push(ParamError::new(field, format!("damping rate {rate} 1/s must be ≥ 0")));
                } else if absolute != 0.0 {
                    e.push(ParamError::new(
                        field,
                        format!("{field} {rate} 1/s and {name} {absolute} N s/m both set the dashpot: give one of them"),
                    ));
                }
            }
        }
        if self.normal_damping_rate.is_some() && self.restitution.is_some() {
            e.push(ParamError::new(
                "normal_damping_rate",
                "restitution sets the normal dashpot of pairs and (without wall_restitution of its own) walls: normal_damping_rate would not be used; give one of them",
            ));
        }
        if !(self.wall_friction >= 0.0 && self.wall_friction.is_finite()) {
            e.push(ParamError::new("wall_friction", format!("wall friction coefficient {} must be ≥ 0", self.wall_friction)));
        }
        for (name, mu) in &self.wall_friction_by_name {
            if !(*mu >= 0.0 && mu.is_finite()) {
                e.push(ParamError::new(
                    "wall_friction_by_name",
                    format!("friction coefficient {mu} of wall `{name}` must be ≥ 0"),
                ));
            }
        }
        e
    }
    fn build(&self, _ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        Ok(ModuleInstance::Contact(Box::new(HookeanCoulomb::new(self.clone()))))
    }
}

