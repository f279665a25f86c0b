//! Units of what esker writes, for axis labels: the observables of the built-in modules
//! (`observables.csv` columns; each module declares them with its
//! `esker_core::model::ObservableInfo`, but a run folder does not record them) and the
//! grain fields of the frames (`snapshots/grains_NNNNN.vtu`).
//!
//! The tables are checked against the modules' own declarations by the tui's tests
//! (`units_match_the_modules_declarations`), so a module that changes a unit fails there.
//! A name not in a table (a plugin library's observable) has no unit: its label is the
//! bare name.

/// SI units of the built-in observables: (name, unit), `1` for dimensionless.
pub const OBSERVABLE_UNITS: &[(&str, &str)] = &[
    // The DEM core.
    ("step", "1"),
    ("time_step", "s"),
    ("kinetic_energy", "J"),
    ("mean_displacement", "m"),
    ("max_displacement", "m"),
    ("max_overlap", "1"),
    ("contacts", "1"),
    ("neighbor_rebuilds", "1"),
    // The DEM core, in scenes whose grains come and go (open faces, a pour).
    ("grains", "1"),
    ("grains_lost", "1"),
    // lateral-walls (one per face) and frozen-layers.
    ("stress_xlo", "Pa"),
    ("stress_xhi", "Pa"),
    ("stress_ylo", "Pa"),
    ("stress_yhi", "Pa"),
    ("stress_zlo", "Pa"),
    ("stress_zhi", "Pa"),
    ("frozen_grains", "1"),
    // pour.
    ("grains_poured", "1"),
    ("grains_not_placed", "1"),
    // ice-wall.
    ("wall_position", "m"),
    ("wall_velocity", "m/s"),
    ("wall_stress", "Pa"),
    ("wall_stress_mean", "Pa"),
    ("wall_load", "Pa"),
    // channel-width.
    ("channel_width", "m"),
    ("channel_depth", "m"),
    ("channel_area", "m2"),
    ("channel_closed", "1"),
    // darcy.
    ("fluid_iterations", "1"),
    ("fluid_mean_iterations", "1"),
    ("fluid_residual", "1"),
    ("fluid_mass_balance", "1"),
    ("fluid_mean_pressure", "Pa"),
    ("fluid_max_pressure", "Pa"),
    ("fluid_min_pressure", "Pa"),
    ("fluid_max_gradient", "Pa/m"),
    ("fluid_mean_porosity", "1"),
    ("fluid_explicit_ratio", "1"),
    ("fluid_steps", "1"),
    // The continuum channel model.
    ("channel_volume", "m3"),
    ("channel_length", "m"),
    ("channel_start", "m"),
    ("max_area", "m2"),
    ("terminus_area", "m2"),
    ("min_effective_pressure", "Pa"),
    ("max_effective_pressure", "Pa"),
    ("terminus_discharge", "m3/s"),
    ("sediment_export_rate", "m3/s"),
    ("sediment_exported", "m3"),
    ("flank_collapse", "m3"),
    ("floor_fill", "m3"),
    ("creep_inflow", "m3"),
    ("sediment_budget_error", "m3"),
    ("bound_violation", "1"),
    ("steps", "1"),
    ("rejected_steps", "1"),
    ("unconverged_steps", "1"),
    ("picard_iterations", "1"),
    ("picard_residual", "1"),
    ("newton_iterations", "1"),
    ("max_shields", "1"),
    ("eq15_extrapolated_length", "m"),
    ("discharge_speed", "m/s"),
    ("warnings", "1"),
];

/// SI units of the grain fields of the frames (`core/src/dem.rs` and the darcy module's
/// per-grain fields).
pub const FIELD_UNITS: &[(&str, &str)] = &[
    ("radius", "m"),
    ("id", "1"),
    ("vertical_displacement", "m"),
    ("contact_pressure", "Pa"),
    ("velocity", "m/s"),
    ("displacement", "m"),
    ("angular_velocity", "rad/s"),
    ("fluid_pressure", "Pa"),
    ("porosity", "1"),
    ("fluid_force_x", "N"),
    ("fluid_force_y", "N"),
    ("fluid_force_z", "N"),
];

/// SI units of the columns of the continuum model's `profiles.csv` (docs/continuum.md §9).
pub const PROFILE_UNITS: &[(&str, &str)] = &[
    ("time", "s"),
    ("s", "m"),
    ("Q", "m3/s"),
    ("P_c", "Pa"),
    ("P_i", "Pa"),
    ("P_w", "Pa"),
    ("Q_s", "m3/s"),
    ("S", "m2"),
    ("S_max", "m2"),
    ("dS_dt", "m2/s"),
];

fn find(table: &[(&str, &'static str)], name: &str) -> Option<&'static str> {
    table.iter().find(|(n, _)| *n == name).map(|(_, u)| *u)
}

/// The unit of observable `name` (None: not a built-in observable).
pub fn observable_unit(name: &str) -> Option<&'static str> {
    find(OBSERVABLE_UNITS, name)
}

/// The unit of frame field `name` (None: not a known field).
pub fn field_unit(name: &str) -> Option<&'static str> {
    find(FIELD_UNITS, name)
}

/// The unit of profiles.csv column `name` (None: not a known column).
pub fn profile_unit(name: &str) -> Option<&'static str> {
    find(PROFILE_UNITS, name)
}

/// An axis label: `name [unit]`, with `m2` written `m²` and so on, `[–]` for a
/// dimensionless quantity and the bare name when the unit is not known.
pub fn axis_label(name: &str, unit: Option<&str>) -> String {
    match unit {
        None | Some("") => name.to_string(),
        Some("1") => format!("{name} [–]"),
        Some(u) => format!("{name} [{}]", u.replace("m2", "m²").replace("m3", "m³")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_carry_the_unit_or_the_bare_name() {
        assert_eq!(axis_label("channel_width", observable_unit("channel_width")), "channel_width [m]");
        assert_eq!(axis_label("channel_area", observable_unit("channel_area")), "channel_area [m²]");
        assert_eq!(axis_label("terminus_discharge", observable_unit("terminus_discharge")), "terminus_discharge [m³/s]");
        assert_eq!(axis_label("contacts", observable_unit("contacts")), "contacts [–]");
        assert_eq!(axis_label("my_plugin_value", observable_unit("my_plugin_value")), "my_plugin_value");
        assert_eq!(axis_label("vertical_displacement", field_unit("vertical_displacement")), "vertical_displacement [m]");
        assert_eq!(axis_label("dS_dt", profile_unit("dS_dt")), "dS_dt [m²/s]");
        // No name twice with different units.
        for (k, (n, u)) in OBSERVABLE_UNITS.iter().enumerate() {
            assert!(OBSERVABLE_UNITS[k + 1..].iter().all(|(m, v)| m != n || v == u), "{n} twice");
        }
    }
}
