//! What a factory builds and from what: a [`ModuleInstance`] of a [`ModuleKind`], built
//! with a [`BuildContext`] from a module's typed, validated parameters ([`ModuleConfig`];
//! a built-in plugin implements the simpler [`PluginConfig`] and gets [`ModuleConfig`]
//! from a blanket implementation).

use std::fmt::Debug;
use std::path::PathBuf;

use serde::de::DeserializeOwned;
use serde::Serialize;

use super::{BoundaryCondition, ContactLaw, FluidCoupling};
use crate::error::{ModelError, ParamError};
use crate::model::Model;

/// What a module factory builds.
pub enum ModuleInstance {
    /// A contact law.
    Contact(Box<dyn ContactLaw>),
    /// A boundary condition / body force / constraint.
    Boundary(Box<dyn BoundaryCondition>),
    /// A fluid coupling.
    Fluid(Box<dyn FluidCoupling>),
    /// A whole model (replaces the grain scene).
    Model(Box<dyn Model>),
}

/// The kind of module a factory builds (for listings and schedule checks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModuleKind {
    /// [`ContactLaw`].
    Contact,
    /// [`BoundaryCondition`].
    Boundary,
    /// [`FluidCoupling`].
    Fluid,
    /// [`Model`].
    Model,
}

impl std::fmt::Display for ModuleKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ModuleKind::Contact => "contact law",
            ModuleKind::Boundary => "boundary condition",
            ModuleKind::Fluid => "fluid coupling",
            ModuleKind::Model => "model",
        })
    }
}

/// What a factory gets when it builds a module.
#[derive(Debug, Clone)]
pub struct BuildContext {
    /// Folder of the scenario file (relative paths in parameters resolve against it).
    pub scenario_dir: PathBuf,
    /// The scenario's random seed.
    pub seed: u64,
    /// The scenario's stages (models that run their own stages read them).
    pub stage_names: Vec<String>,
}

/// A module's typed, validated parameters, able to build the module.
pub trait ModuleConfig: erased_serde::Serialize + Debug + Send + Sync {
    /// Physical and consistency checks; each error names the field.
    fn validate(&self) -> Vec<ParamError>;
    /// Builds the module.
    fn build(&self, ctx: &BuildContext) -> Result<ModuleInstance, ModelError>;
    /// A boxed copy.
    fn clone_box(&self) -> Box<dyn ModuleConfig>;
}

erased_serde::serialize_trait_object!(ModuleConfig);

impl Clone for Box<dyn ModuleConfig> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// The typed parameter struct of a built-in plugin. Implement this and wrap it in a
/// [`TypedFactory`]; the struct's `Default` is what a scenario gets when it omits
/// `params`, and what `esker plugins` prints.
pub trait PluginConfig: Serialize + DeserializeOwned + Default + Debug + Clone + Send + Sync + 'static {
    /// Physical and consistency checks; each error names the field.
    fn validate(&self) -> Vec<ParamError>;
    /// Builds the module.
    fn build(&self, ctx: &BuildContext) -> Result<ModuleInstance, ModelError>;
}

impl<C: PluginConfig> ModuleConfig for C {
    fn validate(&self) -> Vec<ParamError> {
        PluginConfig::validate(self)
    }
    fn build(&self, ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        PluginConfig::build(self, ctx)
    }
    fn clone_box(&self) -> Box<dyn ModuleConfig> {
        Box::new(self.clone())
    }
}
