//! The registry of named factories (bevy's `App` and `Plugin`): a [`Plugin`] registers
//! [`PluginFactory`]s into a [`Registry`] from [`Plugin::build`]; a scenario module
//! `(plugin: "ice-wall", params: (...))` is parsed by the factory of that name.
//! [`TypedFactory`] is the factory of a built-in plugin's [`PluginConfig`] type. Names are
//! unique ([`RegistryError::NameClash`]).

use std::collections::BTreeMap;
use std::sync::Arc;

use super::{ModuleConfig, ModuleKind, PluginConfig};

/// A named factory: parses a module's `params` and builds it.
pub trait PluginFactory: Send + Sync {
    /// The unique name scenarios refer to, e.g. `hookean-coulomb`.
    fn name(&self) -> &str;
    /// What it builds.
    fn kind(&self) -> ModuleKind;
    /// One-line description.
    fn summary(&self) -> &str;
    /// Parameter documentation: one line per parameter (`name: unit, meaning`).
    fn parameter_docs(&self) -> &str;
    /// The default parameters as RON text.
    fn default_params_ron(&self) -> String;
    /// Parses `params` from any serde deserializer (RON text or an override tree).
    fn parse(&self, de: &mut dyn erased_serde::Deserializer<'_>) -> Result<Box<dyn ModuleConfig>, erased_serde::Error>;
    /// The configuration used when a module omits `params`.
    fn default_config(&self) -> Box<dyn ModuleConfig>;
}

/// [`PluginFactory`] for a [`PluginConfig`] type.
pub struct TypedFactory<C> {
    name: String,
    kind: ModuleKind,
    summary: String,
    docs: String,
    _config: std::marker::PhantomData<fn() -> C>,
}

impl<C: PluginConfig> TypedFactory<C> {
    /// A factory named `name` that builds modules of `kind` from `C`.
    pub fn new(name: &str, kind: ModuleKind, summary: &str, docs: &str) -> Self {
        Self {
            name: name.to_string(),
            kind,
            summary: summary.to_string(),
            docs: docs.to_string(),
            _config: std::marker::PhantomData,
        }
    }
}

impl<C: PluginConfig> PluginFactory for TypedFactory<C> {
    fn name(&self) -> &str {
        &self.name
    }
    fn kind(&self) -> ModuleKind {
        self.kind
    }
    fn summary(&self) -> &str {
        &self.summary
    }
    fn parameter_docs(&self) -> &str {
        &self.docs
    }
    fn default_params_ron(&self) -> String {
        ron::ser::to_string_pretty(&C::default(), ron::ser::PrettyConfig::default().struct_names(false))
            .unwrap_or_else(|e| format!("<cannot print defaults: {e}>"))
    }
    fn parse(&self, de: &mut dyn erased_serde::Deserializer<'_>) -> Result<Box<dyn ModuleConfig>, erased_serde::Error> {
        let c: C = erased_serde::deserialize(de)?;
        Ok(Box::new(c))
    }
    fn default_config(&self) -> Box<dyn ModuleConfig> {
        Box::new(C::default())
    }
}

/// Registration failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RegistryError {
    /// A factory with this name exists already.
    #[error("plugin name `{0}` is already registered; plugin names must be unique")]
    NameClash(String),
}

/// Something that adds factories to a registry (bevy's `Plugin`).
pub trait Plugin {
    /// Registers this plugin's factories.
    fn build(&self, registry: &mut Registry) -> Result<(), RegistryError>;
}

/// Named module factories that scenarios refer to.
#[derive(Default, Clone)]
pub struct Registry {
    factories: BTreeMap<String, Arc<dyn PluginFactory>>,
}

impl std::fmt::Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Registry").field("plugins", &self.names()).finish()
    }
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// Registers a factory; names must be unique.
    pub fn register(&mut self, factory: impl PluginFactory + 'static) -> Result<(), RegistryError> {
        self.register_arc(Arc::new(factory))
    }

    /// Registers a shared factory; names must be unique.
    pub fn register_arc(&mut self, factory: Arc<dyn PluginFactory>) -> Result<(), RegistryError> {
        let name = factory.name().to_string();
        if self.factories.contains_key(&name) {
            return Err(RegistryError::NameClash(name));
        }
        self.factories.insert(name, factory);
        Ok(())
    }

    /// Adds a plugin (calls its `build`).
    pub fn add_plugin(&mut self, plugin: &dyn Plugin) -> Result<(), RegistryError> {
        plugin.build(self)
    }

    /// The factory of this name.
    pub fn get(&self, name: &str) -> Option<&Arc<dyn PluginFactory>> {
        self.factories.get(name)
    }

    /// All factories, sorted by name.
    pub fn iter(&self) -> impl Iterator<Item = &Arc<dyn PluginFactory>> {
        self.factories.values()
    }

    /// Registered names, comma-separated (for error messages).
    pub fn names(&self) -> String {
        self.factories.keys().cloned().collect::<Vec<_>>().join(", ")
    }
}
