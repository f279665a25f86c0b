//! Scenario parameters of the `continuum-channel` model, with defaults and their sources.
//!
//! Every constant the paper does not give is a parameter here; `docs/continuum.md` lists
//! each default with its source. Units are SI throughout, except the plastic-limit slope
//! `a`, which keeps the paper's m/kPa, and `repose_angle` in degrees.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::forcing::MeltForcing;
use crate::closure::{Overpressure, PlasticLimit, SedimentClosure, ViscousCreep, WidthFit};
use crate::physics::CrossSection;

mod check;

/// Ice thickness H(s) along the channel (s = 0 at the head, s = L at the terminus).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum IceGeometry {
    /// SHMIP-like square-root profile H = scale (√(x + offset) − √offset) + terminus_thickness
    /// with x = L − s the distance from the terminus (m). Defaults give the paper's Fig 12
    /// ice, H = 6(√(x+5000) − √5000) + 1 m.
    SquareRoot {
        /// Prefactor, m^(1/2) (default 6).
        #[serde(default = "default_sqrt_scale")]
        scale: f64,
        /// Offset, m (default 5000).
        #[serde(default = "default_sqrt_offset")]
        offset: f64,
        /// Thickness at the terminus, m (default 1).
        #[serde(default = "default_terminus_thickness")]
        terminus_thickness: f64,
    },
    /// Thickness varying linearly from `head_thickness` at s = 0 to `terminus_thickness`
    /// at s = L (m): a constant ψ, used by the analytic tests.
    Linear {
        /// H at the head, m.
        head_thickness: f64,
        /// H at the terminus, m.
        terminus_thickness: f64,
    },
}

fn default_sqrt_scale() -> f64 {
    6.0
}
fn default_sqrt_offset() -> f64 {
    5000.0
}
fn default_terminus_thickness() -> f64 {
    1.0
}

impl Default for IceGeometry {
    fn default() -> Self {
        IceGeometry::SquareRoot { scale: 6.0, offset: 5000.0, terminus_thickness: 1.0 }
    }
}

impl IceGeometry {
    /// Ice thickness H (m) and its along-channel derivative ∂H/∂s (m/m) at s (m) on a
    /// channel of length L (m).
    pub fn thickness_and_slope(&self, s: f64, length: f64) -> (f64, f64) {
        match *self {
            IceGeometry::SquareRoot { scale, offset, terminus_thickness } => {
                let x = (length - s).max(0.0);
                let r = (x + offset).sqrt();
                let h = scale * (r - offset.sqrt()) + terminus_thickness;
                // dH/ds = −dH/dx = −scale / (2√(x + offset)).
                let dh = if r > 0.0 { -scale / (2.0 * r) } else { 0.0 };
                (h, dh)
            }
            IceGeometry::Linear { head_thickness, terminus_thickness } => {
                let slope = (terminus_thickness - head_thickness) / length;
                (head_thickness + slope * s, slope)
            }
        }
    }
}

/// Bed elevation b(s), linear between the head and the terminus (m). Default flat, b = 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct BedGeometry {
    /// b at the head, m.
    pub head_elevation: f64,
    /// b at the terminus, m.
    pub terminus_elevation: f64,
}

/// Melt-water input ṁ(s) (Eq 6), m²/s (m³/s per metre of channel), linear from the head
/// to the terminus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeltInput {
    /// ṁ at the head (s = 0), m²/s.
    pub head: f64,
    /// ṁ at the terminus (s = L), m²/s.
    pub terminus: f64,
}

impl Default for MeltInput {
    fn default() -> Self {
        // Linear from 0 to 1e-5 m²/s: Q(L) = 5e-3 m³/s after 1 km (see docs/continuum.md).
        MeltInput { head: 0.0, terminus: 1.0e-5 }
    }
}

/// Which sign of the friction balance (Eq 5) to integrate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum PressureGradient {
    /// ∂P_c/∂s = F Q|Q|/S^(8/3) − ψ, derived from P_c = P_i − P_w and the turbulent flow
    /// law with s downstream (the default; see docs/continuum.md).
    #[default]
    Derived,
    /// ∂P_c/∂s = ψ − F Q|Q|/S^(8/3), Eq 5 as printed (for comparison only: with
    /// P_c(L) = 0 it gives P_w = P_i + ψ(L − s) > P_i under a wide-open channel).
    AsPrinted,
}

/// The sediment closure law, with its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Closure {
    /// The paper's plastic limit (Eqs 15–16): S ≤ S_max(N) = (aN + b)² tanθ / 4.
    Plastic {
        /// a, m/kPa (≤ 0). Default −0.118 (paper, Fig 7).
        #[serde(default = "default_a")]
        a: f64,
        /// b, m (> 0). Default 4.60 (paper, Fig 7).
        #[serde(default = "default_b")]
        b: f64,
        /// A dry sweep's `fit.json` (`{"a": m/kPa, "b": m, "a_std", "b_std"}`), relative to
        /// the scenario folder; when given, its a and b replace the two above.
        #[serde(default)]
        fit_file: Option<String>,
        /// What to do for N ≤ 0 (default `Clamp`).
        #[serde(default)]
        overpressure: Overpressure,
    },
    /// Viscous till creep closure (Walder & Fowler 1994, Ng 2000 style):
    /// dS/dt|creep = −S (N/η) (|N|/N₀)^(n−1), no yield strength.
    Viscous {
        /// Effective till viscosity η, Pa s (default 1e10).
        #[serde(default = "default_viscosity")]
        viscosity: f64,
        /// Stress exponent n ≥ 1 (default 1).
        #[serde(default = "default_exponent")]
        exponent: f64,
        /// Reference stress N₀ for n ≠ 1, Pa (default 1e4).
        #[serde(default = "default_reference_stress")]
        reference_stress: f64,
        /// Geometric guard on S, m² (default 10): the viscous bed has no size limit of its own.
        #[serde(default = "default_viscous_max_area")]
        max_area: f64,
    },
}

fn default_a() -> f64 {
    -0.118
}
fn default_b() -> f64 {
    4.60
}
fn default_viscosity() -> f64 {
    1e10
}
fn default_exponent() -> f64 {
    1.0
}
fn default_reference_stress() -> f64 {
    1e4
}
fn default_viscous_max_area() -> f64 {
    10.0
}

impl Default for Closure {
    fn default() -> Self {
        Closure::Plastic { a: default_a(), b: default_b(), fit_file: None, overpressure: Overpressure::Clamp }
    }
}

/// How the bedload flux Q_s (Eq 2) is carried to the control-volume faces in the Exner
/// update (Eq 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum FluxScheme {
    /// Second-order upwind (linear upwind, κ = −1): the node fluxes f_i = Q_s(Q_i, S_i) are
    /// extrapolated from upstream to the face, F_{i+½} = max(0, 3/2 f_i − 1/2 f_{i−1})
    /// (first order, F = f_i, at a node with no upstream neighbour or at a flow divide).
    /// Consistent: f is evaluated with the Q and S of the same node. The default.
    #[default]
    SecondOrderUpwind,
    /// The scheme before issue 17: F_{i+½} = Q_s(Q_{i+½}, S_i), the discharge of the face
    /// with the area of the upstream node. First order, and it shifts S about half a cell
    /// downstream; kept for comparison.
    FirstOrderFace,
}

/// Time stepping and solver tolerances.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Numerics {
    /// Largest accepted relative change of S in one step (accuracy control), measured
    /// volume-weighted, Σ V_i |ΔS_i| / Σ V_i S_i, over the nodes not held on a bound; any
    /// single node may change by up to 4 × this.
    pub max_relative_change: f64,
    /// First time step, s.
    pub initial_time_step: f64,
    /// Largest time step, s.
    pub max_time_step: f64,
    /// Smallest time step, s: a step this short is accepted even if not converged (and
    /// counted in `unconverged_steps`), so a run always ends.
    pub min_time_step: f64,
    /// Relative tolerance of the fixed-point (Picard) iteration that couples S, P_c and the
    /// closure's bounds within a step, on the volume-weighted change of S between two
    /// iterates, Σ V_i |ΔS_i| / Σ V_i S_i.
    pub picard_tolerance: f64,
    /// Most Picard iterations per step before the step is retried with half the Δt.
    pub max_picard_iterations: u32,
    /// Face flux of the bedload in the Exner update (Eq 1).
    pub flux_scheme: FluxScheme,
    /// Relative tolerance of the per-node Newton solves of the implicit Exner update.
    pub newton_tolerance: f64,
}

impl Default for Numerics {
    fn default() -> Self {
        Numerics {
            max_relative_change: 0.25,
            initial_time_step: 60.0,
            max_time_step: 21600.0,
            min_time_step: 1e-3,
            picard_tolerance: 1e-6,
            max_picard_iterations: 12,
            flux_scheme: FluxScheme::SecondOrderUpwind,
            newton_tolerance: 1e-12,
        }
    }
}

/// The end-of-run figure (Fig 12 layout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Figure {
    /// Write the PNG at the end of the run.
    pub enabled: bool,
    /// File name inside the output folder.
    pub file: String,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Also draw S(s, t) and P_c(s, t) as space-time diagrams with the channel volume and
    /// the sediment export against time, into this file (at the output samples; None: no).
    pub space_time: Option<String>,
}

impl Default for Figure {
    fn default() -> Self {
        Figure { enabled: true, file: "profiles.png".into(), width: 900, height: 1100, space_time: None }
    }
}

/// Parameters of the `continuum-channel` model (scenario `params`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContinuumChannelParams {
    /// Grid nodes along s, head (s = 0) to terminus (s = L), ≥ 3.
    pub nodes: usize,
    /// Channel length L, m.
    pub length: f64,
    /// Ice thickness H(s).
    pub ice: IceGeometry,
    /// Bed elevation b(s).
    pub bed: BedGeometry,
    /// Melt input ṁ(s), m²/s (its shape along s; `forcing` scales it in time).
    pub melt: MeltInput,
    /// Time dependence of the melt input and of `head_discharge`: built-in seasonal and
    /// diurnal cycles and a CSV hydrograph (constant when empty).
    pub forcing: MeltForcing,
    /// Bed and ice profile from a CSV (`s [m], bed [m], thickness [m]` or
    /// `surface [m]`), relative to the scenario folder; replaces `ice` and `bed`.
    pub profile: Option<String>,
    /// Water discharge entering at the head, Q(0), m³/s (0: the channel starts there).
    pub head_discharge: f64,
    /// Bedload entering at the head with that water, m³/s of solids.
    pub head_sediment_flux: f64,
    /// Initial cross-section S(t = 0), m² (then limited to [S_min, S_max]).
    pub initial_area: f64,
    /// S_min, m² (paper: 0.01 m², "for numerical considerations").
    pub min_area: f64,
    /// Sign convention of Eq 5.
    pub pressure_gradient: PressureGradient,
    /// Sediment closure law.
    pub closure: Closure,
    /// Cross-section shape for W(S).
    pub cross_section: CrossSection,
    /// Sediment angle of repose θ, degrees (Eq 16 and the triangular shape).
    pub repose_angle: f64,
    /// Manning roughness n', s m^(-1/3).
    pub manning: f64,
    /// Darcy–Weisbach friction factor f', dimensionless.
    pub darcy_weisbach: f64,
    /// Critical Shields number τ*_c, dimensionless.
    pub critical_shields: f64,
    /// Grain diameter D, m.
    pub grain_diameter: f64,
    /// Bed porosity Φ, dimensionless.
    pub porosity: f64,
    /// Ice density ρ_i, kg/m³.
    pub ice_density: f64,
    /// Water density ρ_w, kg/m³.
    pub water_density: f64,
    /// Grain density ρ_s (the paper's ρ_g), kg/m³.
    pub sediment_density: f64,
    /// Gravitational acceleration g, m/s².
    pub gravity: f64,
    /// Evolve S with the Exner equation (false: S stays at its initial value, so Eqs 5–6
    /// can be checked alone).
    pub evolve_area: bool,
    /// A channel "exists" at a node where S ≥ this factor × S_min (for `channel_length`
    /// and `channel_start`).
    pub existence_factor: f64,
    /// Time stepping and tolerances.
    pub numerics: Numerics,
    /// The end-of-run figure.
    pub figure: Figure,
}

impl Default for ContinuumChannelParams {
    fn default() -> Self {
        ContinuumChannelParams {
            nodes: 1000,
            length: 1000.0,
            ice: IceGeometry::default(),
            bed: BedGeometry::default(),
            melt: MeltInput::default(),
            forcing: MeltForcing::default(),
            profile: None,
            head_discharge: 0.0,
            head_sediment_flux: 0.0,
            initial_area: 1.0,
            min_area: 0.01,
            pressure_gradient: PressureGradient::Derived,
            closure: Closure::default(),
            cross_section: CrossSection::Triangular,
            repose_angle: 30.0,
            manning: 0.1,
            darcy_weisbach: 0.1,
            critical_shields: 0.047,
            grain_diameter: 1e-4,
            porosity: 0.3,
            ice_density: 917.0,
            water_density: 1000.0,
            sediment_density: 2600.0,
            gravity: 9.81,
            evolve_area: true,
            existence_factor: 2.0,
            numerics: Numerics::default(),
            figure: Figure::default(),
        }
    }
}

/// One line per parameter (`name: unit, meaning`) for `esker plugins`.
pub const PARAMETER_DOCS: &str = "\
nodes: 1, grid nodes from the head (s = 0) to the terminus (s = L) [1000]
length: m, channel length L [1000]
ice: SquareRoot(scale: m^1/2, offset: m, terminus_thickness: m) | Linear(head_thickness: m, terminus_thickness: m) [SquareRoot(6, 5000, 1)]
bed: (head_elevation: m, terminus_elevation: m), linear bed b(s) [flat, 0]
melt: (head: m2/s, terminus: m2/s), melt input, linear in s (Eq 6) [(0, 1e-5)]
forcing: (seasonal: Some((start_day: d, length_days: d, base: 1)), diurnal: Some((amplitude: 1, peak_hour: h)), hydrograph: Some(\"melt.csv\"), field: Some(\"melt-field.csv\")), melt and head_discharge times f(t); field: melt per s and time from CSV (time, s [m], melt [m2/s]) [constant]
profile: Some(\"profile.csv\"), bed and ice along s from CSV (s [m], bed [m], thickness [m] | surface [m]); replaces ice and bed [None]
head_discharge: m3/s, Q(0) [0]
head_sediment_flux: m3/s, bedload entering at the head [0]
initial_area: m2, S(t = 0), limited to [S_min, S_max] [1.0]
min_area: m2, S_min (paper 0.01) [0.01]
pressure_gradient: Derived | AsPrinted, sign of Eq 5 [Derived: dP_c/ds = F Q|Q|/S^(8/3) - psi]
closure: Plastic(a: m/kPa, b: m, fit_file: Some(\"fit.json\"), overpressure: Clamp|Extrapolate) | Viscous(viscosity: Pa s, exponent: 1, reference_stress: Pa, max_area: m2) [Plastic(-0.118, 4.60)]
cross_section: Triangular | Semicircle, shape behind W(S) [Triangular, flanks at the repose angle]
repose_angle: degrees, sediment angle of repose theta (Eq 16) [30]
manning: s m^-1/3, Manning roughness n' [0.1]
darcy_weisbach: 1, friction factor f' [0.1]
critical_shields: 1, tau*_c [0.047]
grain_diameter: m, D [1e-4]
porosity: 1, bed porosity Phi [0.3]
ice_density, water_density, sediment_density: kg/m3 [917, 1000, 2600]
gravity: m/s2 [9.81]
evolve_area: bool, integrate Exner (false: S fixed) [true]
existence_factor: 1, channel exists where S >= factor * S_min [2]
numerics: (max_relative_change: 1, initial_time_step: s, max_time_step: s, min_time_step: s, picard_tolerance: 1, max_picard_iterations, newton_tolerance: 1, flux_scheme: SecondOrderUpwind|FirstOrderFace)
figure: (enabled: bool, file: name, width: px, height: px, space_time: Some(\"season.png\")) [profiles.png, no space-time figure]";

impl ContinuumChannelParams {
    /// The overpressure rule of a plastic closure (None for the viscous one).
    pub fn closure_overpressure(&self) -> Option<Overpressure> {
        match &self.closure {
            Closure::Plastic { overpressure, .. } => Some(*overpressure),
            Closure::Viscous { .. } => None,
        }
    }

    /// Builds the closure law, reading `fit_file` against `scenario_dir`.
    pub fn closure_law(&self, scenario_dir: &Path) -> Result<Box<dyn SedimentClosure>, String> {
        let tan_repose = self.repose_angle.to_radians().tan();
        Ok(match &self.closure {
            Closure::Plastic { a, b, fit_file, overpressure } => {
                let (a, b) = match fit_file {
                    Some(f) => {
                        let p = scenario_dir.join(f);
                        let fit = WidthFit::load(&p).map_err(|e| format!("closure.fit_file: {e}"))?;
                        if let Some(w) = fit.partial_warning(&p) {
                            warn_once(&p, &w);
                        }
                        (fit.a, fit.b)
                    }
                    None => (*a, *b),
                };
                Box::new(PlasticLimit { a, b, tan_repose, overpressure: *overpressure })
            }
            Closure::Viscous { viscosity, exponent, reference_stress, max_area } => Box::new(ViscousCreep {
                viscosity: *viscosity,
                exponent: *exponent,
                reference_stress: *reference_stress,
                max_area: *max_area,
            }),
        })
    }
}

/// Prints `message` the first time `path` asks for it in this process: a scenario's
/// closure is built when it is admitted and again when it runs, and a sweep builds it
/// once a run, but one warning of a partial fit file is enough.
fn warn_once(path: &Path, message: &str) {
    static WARNED: std::sync::Mutex<Vec<std::path::PathBuf>> = std::sync::Mutex::new(Vec::new());
    let mut warned = WARNED.lock().unwrap_or_else(|e| e.into_inner());
    if !warned.iter().any(|p| p == path) {
        warned.push(path.to_path_buf());
        esker_core::log::message(message);
    }
}
