//! A plugin's declared factory as a registry entry, and the configurations it parses.
//!
//! [`DynamicFactory`] is a [`PluginFactory`] like a built-in one: name, kind (contact),
//! summary and parameter docs come from the declaration; the defaults are asked of the
//! plugin. A module's `params` are kept as a plain-data tree ([`DynamicConfig`], so that
//! `--set` overrides work as for built-in modules) and as the RON text the plugin parses
//! (see `ron_text`); parsing asks the plugin to validate the text at once, so that a
//! syntax error is reported where the scenario is read, and `build` asks it for a law
//! instance, wrapped as a [`DynamicContactLaw`]. The factory keeps its function table
//! in the ABI version its library declared (`Decl`: version 1 or 2); the parameter
//! functions are the same in both.

use std::ffi::c_void;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, RwLock};

use esker_plugin_abi as abi;
use serde::Serialize;

use crate::error::{ModelError, ParamError};
use crate::plugin::{BuildContext, ModuleConfig, ModuleInstance, ModuleKind, PluginFactory};

use super::adapter::AbiMirror;
use super::law::DynamicContactLaw;
use super::messages::{join_messages, with_sink, Messages};
use super::ron_text::to_ron;

/// A factory's function table, of the ABI version its library declared.
#[derive(Clone, Copy)]
pub(super) enum Decl {
    /// Version 1: one record per grain and per pair, through the adapter.
    V1(abi::FactoryDecl),
    /// Version 2: the kernel's blocks, passed as they are.
    V2(abi::FactoryDeclV2),
}

impl Decl {
    fn validate(&self) -> abi::ValidateFn {
        match self {
            Decl::V1(d) => d.validate,
            Decl::V2(d) => d.validate,
        }
    }
    fn default_params(&self) -> abi::DefaultParamsFn {
        match self {
            Decl::V1(d) => d.default_params,
            Decl::V2(d) => d.default_params,
        }
    }
    fn create(&self) -> abi::CreateFn {
        match self {
            Decl::V1(d) => d.create,
            Decl::V2(d) => d.create,
        }
    }
    /// The function that frees an instance.
    pub(super) fn destroy(&self) -> abi::DestroyFn {
        match self {
            Decl::V1(d) => d.destroy,
            Decl::V2(d) => d.destroy,
        }
    }
}

/// What a dynamic factory and its configurations share.
pub struct FactoryCore {
    pub(super) name: String,
    pub(super) summary: String,
    pub(super) docs: String,
    pub(super) library: PathBuf,
    pub(super) decl: Decl,
}

impl FactoryCore {
    /// The ABI version of the library that declared the factory (1 or 2).
    pub fn abi_version(&self) -> u32 {
        match self.decl {
            Decl::V1(_) => abi::ABI_VERSION_V1,
            Decl::V2(_) => abi::ABI_VERSION,
        }
    }

    /// Asks the plugin to parse and validate RON parameters.
    fn validate_text(&self, ron_text: &str) -> (i32, Messages) {
        // SAFETY: a declared function of a checked library; the text outlives the call.
        with_sink(|sink| unsafe { (self.decl.validate())(abi::StrRef::new(ron_text), sink) })
    }

    fn default_text(&self) -> Result<String, String> {
        // SAFETY: as above.
        let (status, msgs) = with_sink(|sink| unsafe { (self.decl.default_params())(sink) });
        match (status, msgs.first()) {
            (abi::STATUS_OK, Some((_, text))) => Ok(text.clone()),
            _ => Err(join_messages(status, &msgs)),
        }
    }
}

/// A [`PluginFactory`] backed by a plugin library.
pub struct DynamicFactory {
    pub(super) core: Arc<FactoryCore>,
}

impl DynamicFactory {
    /// The library that declared it.
    pub fn library(&self) -> &Path {
        &self.core.library
    }

    /// The ABI version its library speaks (1: through the adapter; 2: direct).
    pub fn abi_version(&self) -> u32 {
        self.core.abi_version()
    }
}

impl PluginFactory for DynamicFactory {
    fn name(&self) -> &str {
        &self.core.name
    }
    fn kind(&self) -> ModuleKind {
        ModuleKind::Contact
    }
    fn summary(&self) -> &str {
        &self.core.summary
    }
    fn parameter_docs(&self) -> &str {
        &self.core.docs
    }
    fn default_params_ron(&self) -> String {
        self.core.default_text().unwrap_or_else(|e| format!("<cannot print defaults: {e}>"))
    }
    fn parse(&self, de: &mut dyn erased_serde::Deserializer<'_>) -> Result<Box<dyn ModuleConfig>, erased_serde::Error> {
        let value: ron::Value = erased_serde::deserialize(de)?;
        let text = to_ron(&value);
        let (status, msgs) = self.core.validate_text(&text);
        if status == abi::STATUS_PARSE_ERROR || status == abi::STATUS_PANIC {
            return Err(<erased_serde::Error as serde::de::Error>::custom(format!(
                "plugin `{}`: {}",
                self.core.name,
                join_messages(status, &msgs)
            )));
        }
        Ok(Box::new(DynamicConfig { factory: self.core.clone(), value, text }))
    }
    fn default_config(&self) -> Box<dyn ModuleConfig> {
        let text = self.core.default_text().unwrap_or_else(|_| "()".to_string());
        let value = ron::from_str::<ron::Value>(&text).unwrap_or(ron::Value::Unit);
        Box::new(DynamicConfig { factory: self.core.clone(), value, text })
    }
}

/// Parameters of a dynamic module: a plain-data tree (so `--set` overrides work as for
/// built-in modules) and its RON text, which the plugin parses.
#[derive(Clone)]
pub struct DynamicConfig {
    factory: Arc<FactoryCore>,
    value: ron::Value,
    text: String,
}

impl DynamicConfig {
    /// The RON text the plugin receives.
    pub fn ron(&self) -> &str {
        &self.text
    }
}

impl fmt::Debug for DynamicConfig {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{}", self.factory.name, self.text)
    }
}

impl Serialize for DynamicConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.value.serialize(s)
    }
}

impl ModuleConfig for DynamicConfig {
    fn validate(&self) -> Vec<ParamError> {
        let (status, msgs) = self.factory.validate_text(&self.text);
        if status == abi::STATUS_OK {
            return Vec::new();
        }
        if msgs.is_empty() {
            return vec![ParamError::new("", join_messages(status, &msgs))];
        }
        msgs.into_iter().map(|(field, message)| ParamError::new(field, message)).collect()
    }

    fn build(&self, _ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        let mut instance: *mut c_void = std::ptr::null_mut();
        // SAFETY: a declared function of a checked library; `instance` is written on success.
        let (status, msgs) =
            with_sink(|sink| unsafe { (self.factory.decl.create())(abi::StrRef::new(&self.text), &mut instance, sink) });
        if status != abi::STATUS_OK || instance.is_null() {
            return Err(ModelError::Module { module: self.factory.name.clone(), message: join_messages(status, &msgs) });
        }
        Ok(ModuleInstance::Contact(Box::new(DynamicContactLaw {
            mirror: RwLock::new(AbiMirror::default()),
            factory: self.factory.clone(),
            instance,
            failed: AtomicBool::new(false),
            error: Mutex::new(None),
        })))
    }

    fn clone_box(&self) -> Box<dyn ModuleConfig> {
        Box::new(self.clone())
    }
}
