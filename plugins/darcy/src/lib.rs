//! # `darcy`: pore-water pressure two-way coupled to the grains (paper Eqs 12 and 14)
//!
//! A regular grid over the grain domain (x and y: the box; z: from the box floor to the
//! ice wall, so the grid stretches and shrinks with it) carries the pore-pressure
//! deviation from hydrostatic p_f at cell centres. Every `step_interval` grain steps:
//!
//! 1. **Grains → grid.** Each grain's volume and velocity are spread over the eight
//!    nearest cell centres with the cloud-in-cell (trilinear tent) kernel, giving the
//!    solid volume per cell, the porosity φ = 1 − V_s/V_cell (capped to
//!    [`porosity_min`, `porosity_max`] = [0.1, 0.9]) and the volume-weighted mean grain
//!    velocity v̄. The kernel is continuous in the grain positions, so φ and ∂φ/∂t have
//!    no jumps when a grain crosses a cell face (point binning would make ∂φ/∂t spike).
//! 2. **Eq 14, implicitly.** k = k_c φ³/(1−φ)², harmonic means of k on faces, backward
//!    Euler, Jacobi-preconditioned CG to a stated relative residual ([`solver`]). The
//!    porosity source is −1/(β_f φ (1−φ)) (∂φ/∂t + v̄·∇φ), with ∂φ/∂t the change of a
//!    cell's φ over the fluid step corrected for the grid's own vertical motion. (The
//!    paper prints 1/(β_f (1−φ)); the mass balance and the authors' code have the extra
//!    1/φ: `forcing: Printed` selects the printed form, `Off` drops the term.)
//! 3. **Grid → grains** (every grain step): f = −V ∇p_f − ρ_f V g (Eq 12), with the
//!    cell-centred gradient interpolated at the grain by the same kernel (right after a
//!    fluid step the deposit's stencils are reused) and g = `world.gravity`.
//!
//! Boundary conditions come from [`esker_core::plugin::World::fluid_boundary`] (the
//! `channel-bc` module); without one the top is drained (p = 0) and the other faces are
//! closed. A scene without this module has no fluid grid and pays nothing for it.
//!
//! The crate's files, one concept each: `params.rs` (the parameters and their checks),
//! `module.rs` (the module [`Darcy`], its checkpointed state and the `.vti` output),
//! `step.rs` (grid set-up and the fluid step), `exchange.rs` (grains ↔ grid: the deposit
//! and the Eq 12 force), `coupling.rs` (the engine's interface), `points.rs` (grain
//! positions and velocities from the view or straight from the kernel's arrays),
//! [`grid`] (the grid and its kernel) and [`solver`] (the implicit solve).
//!
//! Each grain step the engine hands the module the kernel's own position and velocity
//! arrays (`FluidCoupling::reads_kernel_motion`) and adds the module's Eq 12 force field
//! to each grain after its wall contacts (`FluidCoupling::prepare_grain_forces`), so
//! nothing is copied into or cleared in the engine's grain view per step; the result
//! is the same bits as the general way (`tests/engine_paths.rs`).

pub mod grid;
pub mod solver;

mod coupling;
mod exchange;
mod module;
mod params;
mod points;
mod step;
#[cfg(target_arch = "x86_64")]
mod stencil_avx2;

use esker_core::plugin::{ModuleKind, Plugin, Registry, RegistryError, TypedFactory};

pub use exchange::DEPOSIT_CHUNK;
pub use grid::Grid;
pub use module::Darcy;
pub use params::{DarcyParams, Forcing};
pub use solver::{FluidProperties, SolveReport, Solver};

/// Registers `darcy`.
pub struct DarcyPlugin;

impl Plugin for DarcyPlugin {
    fn build(&self, registry: &mut Registry) -> Result<(), RegistryError> {
        registry.register(TypedFactory::<DarcyParams>::new(
            "darcy",
            ModuleKind::Fluid,
            "implicit Darcy pore-pressure solver (Eq 14) on a grid that follows the ice wall, with the fluid force on the grains (Eq 12)",
            "viscosity: Pa s, μ_f in scaled model time (1.797e-6)\n\
             compressibility: 1/Pa, β_f in scaled model time (1.426e-8)\n\
             permeability_prefactor: m², k_c in k = k_c φ³/(1−φ)² (3.5e-13)\n\
             density: kg/m³, ρ_f for buoyancy (1000)\n\
             porosity_max: 1, cap on φ in the equations (0.9)\n\
             porosity_min: 1, floor on φ (0.1)\n\
             cell_size: m, fluid cell size (None: 2 (2 r_max + 0.2 r̄), twice the contact cell)\n\
             follow_wall: name of the wall the grid top follows (\"ice\"; None: box top)\n\
             step_interval: grain steps per fluid step (1)\n\
             tolerance: 1, relative residual of each implicit solve (1e-10)\n\
             max_iterations: CG iterations before a fluid step fails (2000)\n\
             forcing: Consistent, Printed or Off, the porosity source of Eq 14 (Consistent)",
        ))
    }
}
