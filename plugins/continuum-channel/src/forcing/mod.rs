//! Forcing from data and built-in cycles (issue 17): the melt input of Eq 6 in time, and
//! bed and ice profiles along a flowline.
//!
//! - [`MeltForcing`]: ṁ(s, t) = ṁ(s) f(t) and Q(0, t) = Q_h f(t), with
//!   f(t) = seasonal(t) × diurnal(t) × melt_factor(t) from built-in cycles
//!   ([`Seasonal`], [`Diurnal`]) and a CSV hydrograph ([`Hydrograph`]); a hydrograph column
//!   `head_discharge [m3/s]` gives Q(0, t) directly instead.
//! - [`Profile`]: b(s) and H(s) from a CSV along the channel, linearly interpolated onto
//!   the grid.
//!
//! CSV files: comma-separated, `#` starts a comment line, the first other line is the
//! header, each column named with its unit in brackets (`time [d]`). A malformed file is
//! refused with its path, line, column and field ([`CsvError`]); nothing here panics on
//! user input.
//!
//! By concept, one file each:
//!
//! - [`table`]: the CSV reader ([`Table`]) and its errors ([`CsvError`]), with the units a
//!   time or length column may have;
//! - [`cycles`]: the built-in seasonal and diurnal cycles;
//! - [`hydrograph`]: the melt factor and Q(0) in time from CSV;
//! - [`field`]: ṁ(s, t) from CSV ([`MeltField`]);
//! - [`schedule`]: the scenario's `forcing` section ([`MeltForcing`]) and the schedule
//!   built from it ([`MeltSchedule`]), which evaluates f(t) and Q(0, t);
//! - [`profile`]: b(s) and H(s) from CSV.
//!
//! Every public item is re-exported here, so `forcing::X` names it wherever it lives.

pub mod cycles;
pub mod field;
pub mod hydrograph;
pub mod profile;
pub mod schedule;
pub mod table;

pub use cycles::{Diurnal, Seasonal};
pub use field::MeltField;
pub use hydrograph::Hydrograph;
pub use profile::Profile;
pub use schedule::{MeltForcing, MeltSchedule};
pub use table::{CsvError, Table};

/// Linear interpolation in a table (x strictly increasing), held constant beyond the ends.
pub fn interpolate_table(x: &[f64], y: &[f64], at: f64) -> f64 {
    crate::solver::interpolate(x, y, at)
}

#[cfg(test)]
mod tests;
