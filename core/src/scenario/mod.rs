//! Scenario files: the RON schema, loading with precise errors, `--set` overrides and
//! up-front validation.
//!
//! A scenario names its grains (generated or loaded), its box, the modules it needs with
//! their parameters, its stages and its outputs:
//!
//! ```ron
//! (
//!     name: "settled-box-quick",
//!     description: "A box of grains settled under the ice wall at N = 10 kPa",
//!     seed: 1,
//!     grains: Some(Lattice((lo: (0.0, 0.0, 0.0), counts: (10, 4, 12), spacing: 0.026,
//!                           radius: (0.008, 0.012), density: 2600.0, jitter: 0.2))),
//!     domain: Some((lo: (0.0, 0.0, 0.0), hi: (0.26, 0.104, 0.6), periodic: (false, true, false))),
//!     integration: (safety_factor: 0.07),
//!     modules: [
//!         (plugin: "hookean-coulomb", params: (youngs_modulus: 7e8, friction: 0.5)),
//!         (plugin: "gravity"),
//!         (plugin: "lateral-walls"),
//!         (plugin: "ice-wall", stages: Some(["load"]), params: (normal_stress: 10e3)),
//!     ],
//!     stages: [(name: "settle", duration: 0.3), (name: "load", duration: 0.5)],
//!     output: (interval: 0.005, fields_interval: Some(0.1)),
//!     expect: [Final(observable: "wall_stress", min: 9.5e3, max: 10.5e3)],
//! )
//! ```
//!
//! Every struct refuses unknown fields. Errors name the file, the line:column and the
//! field path (`modules[3].params.normal_stress`); an unknown plugin lists the registered
//! ones; unphysical values are refused by [`LoadedScenario::validate`] before anything runs.
//!
//! Module parameters are parsed by the factory the module names, found in the
//! [`Registry`](crate::plugin::Registry) that [`load_str`] makes current for the duration of the parse.
//!
//! The parts, one file each:
//! - `schema.rs`: the types of the file and their defaults;
//! - `load.rs`: reading and parsing (the registry-seeded deserializer), with the errors;
//! - `overrides.rs`: `--set` assignments and which of them a run's key leaves out;
//! - `validate.rs`: the checks before anything runs.
//!
//! The scenario layer sits above the plugin registry and below everything that builds or
//! runs a scene; it may import the modules below it (the foundations, `neighbors` for the
//! cell order, `plugin`), nothing above. It
//! loads no shared library: [`listed_libraries`] reads which ones a scenario lists, and a
//! front end registers them (`crate::dynamic`) before it parses the scenario.

mod load;
mod overrides;
mod schema;
mod validate;

pub use load::{listed_libraries, load, load_str, parse_ron_text, read_text, ListedLibrary, LoadedScenario, MAX_SCENARIO_BYTES};
pub(crate) use load::line_col_of;
pub use overrides::{is_checkpoint_setting, is_stop_rule, without_checkpoint_settings};
pub use schema::*;
pub use validate::{random_fraction, MAX_RANDOM_FRACTION};
