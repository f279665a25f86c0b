//! Registers every built-in esker plugin.
//!
//! ```
//! let registry = esker_plugins::builtin_registry();
//! assert!(registry.get("hookean-coulomb").is_some());
//! ```

use esker_core::plugin::{Plugin, Registry, RegistryError};

/// All built-in plugins, in registration order.
pub fn builtin_plugins() -> Vec<Box<dyn Plugin>> {
    vec![
        Box::new(esker_hookean_coulomb::HookeanCoulombPlugin),
        Box::new(esker_boundaries::BoundariesPlugin),
        Box::new(esker_ice_wall::IceWallPlugin),
        Box::new(esker_darcy::DarcyPlugin),
        Box::new(esker_channel_bc::ChannelBcPlugin),
        Box::new(esker_channel_width::ChannelWidthPlugin),
        Box::new(esker_continuum_channel::ContinuumChannelPlugin),
    ]
}

/// Adds the built-in plugins to `registry`.
pub fn register_builtin(registry: &mut Registry) -> Result<(), RegistryError> {
    for p in builtin_plugins() {
        registry.add_plugin(&*p)?;
    }
    Ok(())
}

/// A registry holding the built-in plugins.
pub fn builtin_registry() -> Registry {
    let mut r = Registry::new();
    register_builtin(&mut r).expect("built-in plugin names are unique");
    r
}
