//! `esker plugins [--load LIB.so]...`: the registered plugins, their parameters and
//! defaults, or what a plugin library provides.

use std::path::PathBuf;

use anyhow::anyhow;

use super::registry;
use crate::CmdResult;

fn print_factory(f: &dyn esker_core::plugin::PluginFactory) {
    println!("{} ({})\n    {}", f.name(), f.kind(), f.summary());
    println!("    parameters:");
    for line in f.parameter_docs().lines() {
        println!("      {line}");
    }
    println!("    defaults: {}", f.default_params_ron().replace('\n', "\n    "));
    println!();
}

/// `esker plugins [--load LIBRARY]...`: the built-in plugins, or what each library
/// provides (its names are checked against the built-in ones, as a scenario would).
pub fn plugins(load: &[PathBuf]) -> CmdResult {
    if !load.is_empty() {
        let mut r = registry();
        for path in load {
            let lib = esker_core::dynamic::register_library(&mut r, path).map_err(|e| anyhow!("{e}"))?;
            println!(
                "{}: library `{}` {} (esker plugin ABI {}), {} plugin(s)\n",
                lib.path.display(),
                lib.name,
                lib.version,
                lib.abi_version,
                lib.factories.len()
            );
            for f in &lib.factories {
                print_factory(&**f);
            }
        }
        return Ok(0);
    }
    let r = registry();
    for f in r.iter() {
        print_factory(&**f);
    }
    Ok(0)
}

