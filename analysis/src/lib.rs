//! # esker-analysis
//!
//! What esker's runs leave behind, read back and reduced, with no simulation in it: usable
//! from the `esker` binary, from tests and from other programs.
//!
//! - [`frames`]: the grains' field frames (`snapshots/grains_NNNNN.vtu`) and their times
//!   (`series.pvd`).
//! - [`fluid_grid`]: the darcy module's cell grids (`snapshots/fluid_NNNNN.vti`).
//! - [`units`]: the units of the observables and frame fields, for axis labels.
//! - [`table`]: CSV tables (`observables.csv`, `profiles.csv`) read with the `csv` crate.
//! - [`run_folder`]: a run's output folder (`esker run --out DIR`): its summary, its
//!   observables over the last stage, the files a new run would replace.
//! - [`fit`]: ordinary least squares with standard deviations.
//! - [`sweep`]: sweep files (`*.sweep.ron`), their run folders and the `sweep.csv` table.
//! - [`study`]: accuracy-study files (`*.study.ron`), errors against the reference run,
//!   the `accuracy.csv` and `accuracy.md` tables.
//!
//! Running the scenarios, drawing figures and printing belong to the binary.

pub mod fit;
pub mod fluid_grid;
pub mod frames;
pub mod run_folder;
pub mod study;
pub mod sweep;
pub mod table;
pub mod units;

pub use fit::{linear_fit, LinearFit};
pub use run_folder::RunFolder;
