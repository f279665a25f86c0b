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

pub mod grid;
pub mod solver;

use esker_core::error::{ModelError, ParamError};
use esker_core::fluid::FluidBoundary;
use esker_core::model::ObservableInfo;
use esker_core::plugin::{
    BuildContext, FluidCoupling, ModuleInstance, ModuleKind, Plugin, PluginConfig, Registry, RegistryError,
    TypedFactory, World,
};
use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use grid::Grid;
pub use solver::{FluidProperties, SolveReport, Solver};

/// Grains per deposit task. Fixed (not tied to the thread count), so the per-cell sums
/// are added in the same order whatever the number of threads.
pub const DEPOSIT_CHUNK: usize = 8192;

/// Which porosity-source term Eq 14 gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Forcing {
    /// −1/(β_f φ (1−φ)) (∂φ/∂t + v̄·∇φ): fluid and solid mass balance (Goren et al. 2011)
    /// and the authors' code.
    Consistent,
    /// −1/(β_f (1−φ)) (∂φ/∂t + v̄·∇φ), as Eq 14 is printed.
    Printed,
    /// No porosity source (pure diffusion; for tests and comparisons).
    Off,
}

/// Parameters of `darcy`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DarcyParams {
    /// Dynamic viscosity μ_f, Pa s (Table 1, scaled model time: 1.797e-6).
    pub viscosity: f64,
    /// Adiabatic fluid compressibility β_f, 1/Pa (Table 1, scaled: 1.426e-8).
    pub compressibility: f64,
    /// Permeability prefactor k_c, m² (Table 1: 3.5e-13).
    pub permeability_prefactor: f64,
    /// Fluid density ρ_f, kg/m³ (buoyancy, Eq 12).
    pub density: f64,
    /// Upper porosity cap in the equations (paper: 0.9, so the channel stays porous).
    pub porosity_max: f64,
    /// Lower porosity cap (not in the paper; a guard for cells that the kernel overfills).
    pub porosity_min: f64,
    /// Fluid cell size, m (None: twice the default contact cell, 2 (2 r_max + 0.2 r̄), as
    /// the authors used). Each axis gets ⌊L / cell_size⌋ cells (at least one).
    pub cell_size: Option<f64>,
    /// Wall whose height the grid's top follows (None or absent wall: the box top).
    pub follow_wall: Option<String>,
    /// Grain steps per fluid step (1: every step; larger is cheaper and less accurate).
    pub step_interval: u32,
    /// Relative residual ‖b − A p‖₂/‖b‖₂ each fluid step must reach.
    pub tolerance: f64,
    /// Conjugate-gradient iterations after which a fluid step fails.
    pub max_iterations: u32,
    /// Porosity-source term of Eq 14.
    pub forcing: Forcing,
}

impl Default for DarcyParams {
    fn default() -> Self {
        Self {
            viscosity: 1.797e-6,
            compressibility: 1.426e-8,
            permeability_prefactor: 3.5e-13,
            density: 1000.0,
            porosity_max: 0.9,
            porosity_min: 0.1,
            cell_size: None,
            follow_wall: Some("ice".into()),
            step_interval: 1,
            tolerance: 1e-10,
            max_iterations: 2000,
            forcing: Forcing::Consistent,
        }
    }
}

impl PluginConfig for DarcyParams {
    fn validate(&self) -> Vec<ParamError> {
        let mut e = Vec::new();
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if !positive(self.viscosity) {
            e.push(ParamError::new("viscosity", format!("μ_f = {} Pa s must be positive", self.viscosity)));
        }
        if !positive(self.compressibility) {
            e.push(ParamError::new(
                "compressibility",
                format!("β_f = {} 1/Pa must be positive (an incompressible fluid makes Eq 14 singular)", self.compressibility),
            ));
        }
        if !positive(self.permeability_prefactor) {
            e.push(ParamError::new("permeability_prefactor", format!("k_c = {} m² must be positive", self.permeability_prefactor)));
        }
        if !(self.density >= 0.0 && self.density.is_finite()) {
            e.push(ParamError::new("density", format!("ρ_f = {} kg/m³ must be ≥ 0", self.density)));
        }
        if !(self.porosity_max > 0.0 && self.porosity_max < 1.0) {
            e.push(ParamError::new(
                "porosity_max",
                format!("{} must lie in (0, 1): at φ = 1 the permeability k_c φ³/(1−φ)² is infinite", self.porosity_max),
            ));
        }
        if !(self.porosity_min > 0.0 && self.porosity_min < self.porosity_max) {
            e.push(ParamError::new("porosity_min", format!("{} must lie in (0, porosity_max)", self.porosity_min)));
        }
        if let Some(h) = self.cell_size {
            if !positive(h) {
                e.push(ParamError::new("cell_size", format!("{h} m must be positive")));
            }
        }
        if self.step_interval == 0 {
            e.push(ParamError::new("step_interval", "must be ≥ 1 (grain steps per fluid step)"));
        }
        if !(self.tolerance > 0.0 && self.tolerance <= 1e-3) {
            e.push(ParamError::new("tolerance", format!("{} must lie in (0, 1e-3]", self.tolerance)));
        }
        if self.max_iterations == 0 {
            e.push(ParamError::new("max_iterations", "must be ≥ 1"));
        }
        e
    }
    fn build(&self, _ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        Ok(ModuleInstance::Fluid(Box::new(Darcy::new(self.clone()))))
    }
}

/// The persistent state (checkpointed).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct State {
    initialized: bool,
    grid: Option<Grid>,
    /// p_f at cell centres, Pa.
    pressure: Vec<f64>,
    /// Capped porosity of the last deposit.
    porosity: Vec<f64>,
    /// Cell-centred ∇p_f, Pa/m.
    gradient: Vec<DVec3>,
    /// Grid top at the last fluid step, m.
    top: f64,
    /// Grain steps and time since the last fluid step.
    pending_steps: u32,
    pending_time: f64,
    /// Fluid steps and CG iterations since the module started.
    fluid_steps: u64,
    total_iterations: u64,
    last: SolveReport,
    /// Kernel stencils of the grains at the last deposit, for the grain order
    /// `stencil_ids` (the Eq 12 forces are evaluated there until the next fluid step).
    stencils: Vec<grid::Stencil>,
    stencil_ids: Vec<u32>,
}

/// The Darcy solver module.
pub struct Darcy {
    params: DarcyParams,
    props: FluidProperties,
    state: State,
    solver: Solver,
    chunk_buffers: Vec<Vec<[f64; 4]>>,
    links: Vec<[u32; 6]>,
    solid: Vec<f64>,
    velocity: Vec<DVec3>,
    porosity_prev: Vec<f64>,
    porosity_gradient: Vec<DVec3>,
    source: Vec<f64>,
    /// `state.gradient` as four lanes (x, y, z, 0) for the per-grain gather.
    gradient4: Vec<[f64; 4]>,
}

impl Darcy {
    /// A module with these parameters (the grid is built when its first stage begins).
    pub fn new(params: DarcyParams) -> Self {
        let props = FluidProperties {
            viscosity: params.viscosity,
            compressibility: params.compressibility,
            permeability_prefactor: params.permeability_prefactor,
        };
        Self {
            params,
            props,
            state: State::default(),
            solver: Solver::new(),
            chunk_buffers: Vec::new(),
            links: Vec::new(),
            solid: Vec::new(),
            velocity: Vec::new(),
            porosity_prev: Vec::new(),
            porosity_gradient: Vec::new(),
            source: Vec::new(),
            gradient4: Vec::new(),
        }
    }

    /// The fluid grid (after the first stage began).
    pub fn grid(&self) -> Option<&Grid> {
        self.state.grid.as_ref()
    }
    /// Cell pressures p_f, Pa.
    pub fn pressure(&self) -> &[f64] {
        &self.state.pressure
    }
    /// Capped cell porosities.
    pub fn porosity(&self) -> &[f64] {
        &self.state.porosity
    }
    /// Cell-centred pressure gradients, Pa/m.
    pub fn gradient(&self) -> &[DVec3] {
        &self.state.gradient
    }
    /// The last fluid step's solver report.
    pub fn last_report(&self) -> &SolveReport {
        &self.state.last
    }
    /// Fluid steps taken.
    pub fn fluid_steps(&self) -> u64 {
        self.state.fluid_steps
    }
    /// Fluid constants.
    pub fn properties(&self) -> &FluidProperties {
        &self.props
    }

    fn top(&self, world: &World) -> f64 {
        if let Some(name) = &self.params.follow_wall {
            if let Some(k) = world.walls.find(name) {
                let w = &world.walls.walls[k];
                if w.normal.z.abs() > 0.999 {
                    return w.offset / w.normal.z;
                }
            }
        }
        world.domain.hi.z
    }

    fn boundary(world: &World) -> FluidBoundary {
        world.fluid_boundary.clone().unwrap_or_default()
    }

    /// Spreads grain volumes and velocities onto the grid: fills `state.porosity`
    /// (capped) and `velocity`.
    fn deposit(&mut self, world: &World) {
        let grid = self.state.grid.as_ref().expect("grid built");
        let ncell = grid.len();
        let g = &world.grains;
        self.state.stencils.resize(g.len(), grid::Stencil::default());
        let nchunks = g.len().div_ceil(DEPOSIT_CHUNK);
        self.chunk_buffers.resize_with(nchunks, Vec::new);
        // One pass per fixed chunk of grains: the kernel stencil of each grain, then its
        // volume and momentum scattered into the chunk's own cell buffer.
        let avx2 = deposit_avx2_available();
        self.chunk_buffers.par_iter_mut().zip(self.state.stencils.par_chunks_mut(DEPOSIT_CHUNK)).enumerate().for_each(|(ci, (buf, sts))| {
            buf.clear();
            buf.resize(ncell, [0.0; 4]);
            let start = ci * DEPOSIT_CHUNK;
            let (x, r, u) = (&g.position[start..], &g.radius[start..], &g.velocity[start..]);
            if avx2 {
                // SAFETY: the CPU has AVX2 (checked above).
                #[cfg(target_arch = "x86_64")]
                unsafe {
                    deposit_chunk_avx2(grid, buf, sts, x, r, u)
                }
            } else {
                deposit_chunk(grid, buf, sts, x, r, u);
            }
        });
        self.state.stencil_ids.clear();
        self.state.stencil_ids.extend_from_slice(&g.id);
        let vol = grid.cell_volume();
        let (lo, hi) = (self.params.porosity_min, self.params.porosity_max);
        self.solid.resize(ncell, 0.0);
        self.velocity.resize(ncell, DVec3::ZERO);
        self.state.porosity.resize(ncell, 0.0);
        let bufs = &self.chunk_buffers;
        let reduce = |c: usize, s: &mut f64, u: &mut DVec3, phi: &mut f64| {
            let mut acc = [0.0; 4];
            for b in bufs {
                for k in 0..4 {
                    acc[k] += b[c][k];
                }
            }
            *s = acc[0];
            *u = if acc[0] > 0.0 { DVec3::new(acc[1], acc[2], acc[3]) / acc[0] } else { DVec3::ZERO };
            *phi = (1.0 - acc[0] / vol).clamp(lo, hi);
        };
        if ncell <= solver::CELL_CHUNK {
            for c in 0..ncell {
                reduce(c, &mut self.solid[c], &mut self.velocity[c], &mut self.state.porosity[c]);
            }
        } else {
            self.solid
                .par_iter_mut()
                .zip(self.velocity.par_iter_mut())
                .zip(self.state.porosity.par_iter_mut())
                .enumerate()
                .with_min_len(solver::CELL_CHUNK)
                .for_each(|(c, ((s, u), phi))| reduce(c, s, u, phi));
        }
    }

    fn initialize(&mut self, world: &World) -> Result<(), ModelError> {
        let d = world.domain;
        let top = self.top(world);
        if !(top > d.lo.z) {
            return Err(ModelError::Module {
                module: "darcy".into(),
                message: format!("the grid top z = {top:.4} m is not above the box floor z = {:.4} m", d.lo.z),
            });
        }
        let g = &world.grains;
        let cell = self.params.cell_size.unwrap_or_else(|| {
            let r_max = g.radius.iter().cloned().fold(0.0, f64::max);
            let r_mean = if g.is_empty() { 0.0 } else { g.radius.iter().sum::<f64>() / g.len() as f64 };
            2.0 * (2.0 * r_max + 0.2 * r_mean)
        });
        if !(cell > 0.0) {
            return Err(ModelError::Module { module: "darcy".into(), message: "no grains to size the fluid grid; set cell_size".into() });
        }
        let ext = DVec3::new(d.hi.x - d.lo.x, d.hi.y - d.lo.y, top - d.lo.z);
        let mut n = [1usize; 3];
        for a in 0..3 {
            n[a] = ((ext[a] / cell).floor() as usize).clamp(1, 1024);
        }
        if n[0] * n[1] * n[2] > 4_000_000 {
            return Err(ModelError::Module {
                module: "darcy".into(),
                message: format!("{}×{}×{} fluid cells is too many; raise cell_size", n[0], n[1], n[2]),
            });
        }
        let grid = Grid {
            n,
            lo: d.lo,
            h: DVec3::new(ext.x / n[0] as f64, ext.y / n[1] as f64, ext.z / n[2] as f64),
            periodic: d.periodic,
        };
        let bc = Self::boundary(world);
        self.state.pressure = (0..grid.len()).map(|c| bc.initial_at(grid.centre(grid.coords(c)))).collect();
        self.state.grid = Some(grid);
        self.state.top = top;
        self.deposit(world);
        self.update_gradient(&bc);
        self.state.initialized = true;
        Ok(())
    }

    /// A later stage began: when the grid's top moved discontinuously since the last
    /// fluid step (the ice wall is removed at a stage's end and placed again on the
    /// highest grain at the next one's start), the cells are re-sized to the new top and
    /// the porosity is deposited again on them, so that the next fluid step's ∂φ/∂t holds
    /// only what the grains do. Without this, the re-sizing would count as a porosity
    /// change of ΔH/H within one grain step, a spurious source of order
    /// V/(1−φ) · (1−φ) ΔH/(H Δt) per cell (m³/s for ΔH of a millimetre).
    fn rebase_top(&mut self, world: &World) {
        let top = self.top(world);
        if top == self.state.top {
            return;
        }
        let Some(grid) = self.state.grid.as_mut() else { return };
        if !(top > grid.lo.z) {
            return; // the next fluid step reports it
        }
        grid.h.z = (top - grid.lo.z) / grid.n[2] as f64;
        self.state.top = top;
        self.deposit(world);
        let bc = Self::boundary(world);
        self.update_gradient(&bc);
    }

    fn ensure_links(&mut self) {
        let grid = self.state.grid.as_ref().expect("grid built");
        if self.links.len() != grid.len() {
            self.links = grid.links();
        }
    }

    fn update_gradient(&mut self, bc: &FluidBoundary) {
        self.ensure_links();
        let grid = self.state.grid.as_ref().expect("grid built");
        solver::cell_gradient(
            grid,
            &self.links,
            &self.state.pressure,
            Some((bc, &self.props, &self.state.porosity)),
            &mut self.state.gradient,
        );
        self.refresh_gradient4();
    }

    fn refresh_gradient4(&mut self) {
        self.gradient4.clear();
        self.gradient4.extend(self.state.gradient.iter().map(|g| [g.x, g.y, g.z, 0.0]));
    }

    /// One fluid step of length `dt`.
    fn fluid_step(&mut self, world: &World, dt: f64) -> Result<(), ModelError> {
        let bc = Self::boundary(world);
        let top = self.top(world);
        {
            let grid = self.state.grid.as_mut().expect("grid built");
            let nz = grid.n[2] as f64;
            if !(top > grid.lo.z) {
                return Err(ModelError::Module {
                    module: "darcy".into(),
                    message: format!("the wall the grid follows fell to z = {top:.4} m, below the box floor"),
                });
            }
            grid.h.z = (top - grid.lo.z) / nz;
        }
        let top_velocity = (top - self.state.top) / dt;
        self.state.top = top;
        std::mem::swap(&mut self.porosity_prev, &mut self.state.porosity);
        self.deposit(world);
        self.ensure_links();
        let grid = self.state.grid.as_ref().expect("grid built");
        let n = grid.len();

        // Porosity source Q_i = −V/(1−φ) · f(φ) · (∂φ/∂t|_x + v̄·∇φ), m³/s, where
        // ∂φ/∂t|_x = ∂φ/∂t|_grid − w·∇φ with w the grid's velocity at the cell.
        self.source.resize(n, 0.0);
        if self.params.forcing == Forcing::Off {
            self.source.iter_mut().for_each(|q| *q = 0.0);
        } else {
            solver::cell_gradient(grid, &self.links, &self.state.porosity, None, &mut self.porosity_gradient);
            let vol = grid.cell_volume();
            let (z0, height) = (grid.lo.z, top - grid.lo.z);
            let printed = self.params.forcing == Forcing::Printed;
            for c in 0..n {
                let phi = self.state.porosity[c];
                let zc = grid.centre(grid.coords(c)).z;
                let w = DVec3::new(0.0, 0.0, top_velocity * (zc - z0) / height);
                let dphi = (phi - self.porosity_prev[c]) / dt + (self.velocity[c] - w).dot(self.porosity_gradient[c]);
                let factor = if printed { phi } else { 1.0 };
                self.source[c] = -vol / (1.0 - phi) * factor * dphi;
            }
        }
        let report = self.solver.step(
            grid,
            &self.props,
            &bc,
            &self.state.porosity,
            &self.source,
            dt,
            &mut self.state.pressure,
            self.params.tolerance,
            self.params.max_iterations,
        );
        self.state.last = report;
        self.state.fluid_steps += 1;
        self.state.total_iterations += report.iterations as u64;
        if !report.converged || !report.residual.is_finite() {
            return Err(ModelError::Module {
                module: "darcy".into(),
                message: format!(
                    "the pressure solve did not converge: relative residual {:.3e} after {} iterations (tolerance {:.1e}); raise max_iterations or tolerance, or lower step_interval",
                    report.residual, report.iterations, self.params.tolerance
                ),
            });
        }
        self.update_gradient(&bc);
        Ok(())
    }

    /// Writes the fluid grid as a VTK ImageData file (`.vti`, ParaView; binary data
    /// appended raw, [`esker_core::vtk::write_image`]): one value per cell of the pressure
    /// deviation p_f, the prescribed field of the boundary conditions at the cell centre,
    /// the capped porosity, the permeability k = k_c φ³/(1−φ)² and the cell-centred ∇p_f.
    /// The grid's z spacing is its current cell height (the grid follows the ice wall).
    pub fn write_vti(&self, w: &mut impl std::io::Write, grid: &Grid, bc: &FluidBoundary) -> std::io::Result<()> {
        use esker_core::vtk::{write_image, Array, Attributes, Image};
        let s = &self.state;
        let n = grid.len();
        let prescribed: Vec<f64> = (0..n).map(|c| bc.pressure.at(grid.centre(grid.coords(c)))).collect();
        let permeability: Vec<f64> = s.porosity.iter().map(|&phi| self.props.permeability(phi)).collect();
        // Cell index i + nx (j + ny k) is VTK's cell order (x fastest).
        let arrays = [
            Array::scalar("fluid_pressure", &s.pressure),
            Array::scalar("prescribed_pressure", &prescribed),
            Array::scalar("porosity", &s.porosity),
            Array::scalar("permeability", &permeability),
            Array::vector("pressure_gradient", &s.gradient),
        ];
        let image = Image { cells: grid.n, origin: grid.lo, spacing: grid.h };
        write_image(w, &image, &Attributes { scalars: Some("fluid_pressure"), vectors: Some("pressure_gradient"), arrays: &arrays })
    }

    /// The Eq 12 force on a grain of radius `r` at `x`, N.
    #[inline]
    fn grain_force(&self, grid: &Grid, gravity: DVec3, x: DVec3, r: f64) -> DVec3 {
        let v = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        let gp = grid.interpolate(&self.state.gradient, x);
        -v * gp - self.params.density * v * gravity
    }
}

/// Whether [`deposit_chunk`] may run its AVX2 build on this CPU.
fn deposit_avx2_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// One chunk of the deposit: each grain's kernel stencil into `sts`, its volume and
/// momentum scattered into the chunk's cell buffer (`x`, `r`, `u`: the chunk's
/// positions, radii and velocities, at least `sts.len()` each).
#[inline(always)]
fn deposit_chunk(grid: &Grid, buf: &mut [[f64; 4]], sts: &mut [grid::Stencil], x: &[DVec3], r: &[f64], u: &[DVec3]) {
    for (o, st) in sts.iter_mut().enumerate() {
        *st = grid.stencil(x[o]);
        let r = r[o];
        let v = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        let u = u[o];
        st.scatter4(buf, v, [1.0, u.x, u.y, u.z]);
    }
}

/// [`deposit_chunk`] built for AVX2 (a cell's four components in one register). The same
/// operations in the same order, and no fused multiply-add, so the same bits.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx")]
unsafe fn deposit_chunk_avx2(grid: &Grid, buf: &mut [[f64; 4]], sts: &mut [grid::Stencil], x: &[DVec3], r: &[f64], u: &[DVec3]) {
    deposit_chunk(grid, buf, sts, x, r, u)
}

/// What [`fluid_force_chunk`] needs besides the grains.
struct FluidForce<'a> {
    grid: &'a Grid,
    /// The pressure gradient per cell as four lanes (x, y, z, unused), Pa/m.
    gradient: &'a [[f64; 4]],
    /// Keep the stencils of the last deposit (the grains were not reordered since).
    reuse: bool,
    /// ρ_f, kg/m³.
    density: f64,
    /// g, m/s².
    gravity: DVec3,
}

/// Eq 12 onto one chunk of grains: f += −V ∇p(x) − ρ_f V g, with the stencils of the
/// last deposit or, when `c.reuse` is not set, new ones at the current positions.
#[inline(always)]
fn fluid_force_chunk(c: &FluidForce<'_>, f: &mut [DVec3], st: &mut [grid::Stencil], x: &[DVec3], r: &[f64]) {
    for (k, (f, st)) in f.iter_mut().zip(st.iter_mut()).enumerate() {
        if !c.reuse {
            *st = c.grid.stencil(x[k]);
        }
        let r = r[k];
        let v = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        *f += -v * st.gather4(c.gradient) - c.density * v * c.gravity;
    }
}

/// [`fluid_force_chunk`] built for AVX2: the same operations, so the same bits.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx")]
unsafe fn fluid_force_chunk_avx2(c: &FluidForce<'_>, f: &mut [DVec3], st: &mut [grid::Stencil], x: &[DVec3], r: &[f64]) {
    fluid_force_chunk(c, f, st, x, r)
}

impl FluidCoupling for Darcy {
    fn name(&self) -> &str {
        "darcy"
    }

    fn begin_stage(&mut self, world: &mut World) -> Result<(), ModelError> {
        // The fluid starts from its initial condition in the first stage it is active
        // in and carries its pressure over into later ones.
        if !self.state.initialized {
            self.initialize(world)?;
        } else {
            self.rebase_top(world);
        }
        Ok(())
    }

    fn step(&mut self, world: &World) -> Result<(), ModelError> {
        if !self.state.initialized {
            self.initialize(world)?;
        }
        self.state.pending_steps += 1;
        self.state.pending_time += world.dt;
        if self.state.pending_steps < self.params.step_interval {
            return Ok(());
        }
        let dt = self.state.pending_time;
        self.state.pending_steps = 0;
        self.state.pending_time = 0.0;
        self.fluid_step(world, dt)
    }

    fn apply_forces(&mut self, world: &mut World) {
        if self.gradient4.len() != self.state.gradient.len() {
            self.refresh_gradient4();
        }
        let Some(grid) = self.state.grid.as_ref() else { return };
        // The fluid is evaluated at fluid steps: the force uses the kernel stencils of the
        // last deposit (the grains' positions at the last fluid step; exactly the current
        // ones with step_interval 1), unless the grains were reordered since (a
        // neighbour-list rebuild): then the stencils are taken at the current positions
        // and kept. One pass: f += −V ∇p(x) − ρ_f V g.
        let reuse = self.state.stencil_ids == world.grains.id;
        let gravity = world.gravity;
        let rho = self.params.density;
        let grad = &self.gradient4;
        let g = &mut world.grains;
        self.state.stencils.resize(g.len(), grid::Stencil::default());
        let avx2 = deposit_avx2_available();
        let chunk = esker_core::dem::GRAIN_CHUNK;
        g.force
            .par_chunks_mut(chunk)
            .zip(self.state.stencils.par_chunks_mut(chunk))
            .zip(g.position.par_chunks(chunk).zip(g.radius.par_chunks(chunk)))
            .for_each(|((f, st), (x, r))| {
                let c = FluidForce { grid, gradient: grad, reuse, density: rho, gravity };
                if avx2 {
                    // SAFETY: the CPU has AVX2 (checked above).
                    #[cfg(target_arch = "x86_64")]
                    unsafe {
                        fluid_force_chunk_avx2(&c, f, st, x, r)
                    }
                } else {
                    fluid_force_chunk(&c, f, st, x, r);
                }
            });
        if !reuse {
            self.state.stencil_ids.clear();
            self.state.stencil_ids.extend_from_slice(&g.id);
        }
    }

    fn observables(&self) -> Vec<ObservableInfo> {
        vec![
            ObservableInfo::new("fluid_iterations", "1", "conjugate-gradient iterations of the last fluid step"),
            ObservableInfo::new("fluid_mean_iterations", "1", "mean conjugate-gradient iterations per fluid step so far"),
            ObservableInfo::new("fluid_residual", "1", "relative residual ‖b − A p‖/‖b‖ of the last fluid step"),
            ObservableInfo::new("fluid_mass_balance", "1", "relative fluid-volume imbalance of the last fluid step"),
            ObservableInfo::new("fluid_mean_pressure", "Pa", "volume mean of the pore-pressure deviation p_f"),
            ObservableInfo::new("fluid_max_pressure", "Pa", "largest cell pore-pressure deviation"),
            ObservableInfo::new("fluid_min_pressure", "Pa", "smallest cell pore-pressure deviation"),
            ObservableInfo::new("fluid_max_gradient", "Pa/m", "largest |∇p_f| over the cells"),
            ObservableInfo::new("fluid_mean_porosity", "1", "mean capped cell porosity"),
            ObservableInfo::new("fluid_explicit_ratio", "1", "fluid step over the explicit diffusion limit of the most diffusive cell"),
            ObservableInfo::new("fluid_steps", "1", "fluid steps so far"),
        ]
    }

    fn sample(&self, _world: &World, out: &mut Vec<f64>) {
        let s = &self.state;
        if s.grid.is_none() {
            out.extend_from_slice(&[f64::NAN; 11]);
            return;
        }
        let n = s.pressure.len().max(1) as f64;
        let mean_it = if s.fluid_steps > 0 { s.total_iterations as f64 / s.fluid_steps as f64 } else { 0.0 };
        let mean_p = s.pressure.iter().sum::<f64>() / n;
        let max_p = s.pressure.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let min_p = s.pressure.iter().cloned().fold(f64::INFINITY, f64::min);
        let max_g = s.gradient.iter().map(|g| g.length()).fold(0.0, f64::max);
        let mean_phi = s.porosity.iter().sum::<f64>() / n;
        out.extend_from_slice(&[
            s.last.iterations as f64,
            mean_it,
            s.last.residual,
            s.last.relative_imbalance,
            mean_p,
            max_p,
            min_p,
            max_g,
            mean_phi,
            s.last.explicit_ratio,
            s.fluid_steps as f64,
        ]);
    }

    fn grain_fields(&self, world: &World) -> Vec<(String, Vec<f64>)> {
        let Some(grid) = self.state.grid.as_ref() else { return Vec::new() };
        let g = &world.grains;
        let forces: Vec<DVec3> =
            (0..g.len()).map(|i| self.grain_force(grid, world.gravity, g.position[i], g.radius[i])).collect();
        vec![
            ("fluid_pressure".into(), g.position.iter().map(|x| grid.interpolate(&self.state.pressure, *x)).collect()),
            ("porosity".into(), g.position.iter().map(|x| grid.interpolate(&self.state.porosity, *x)).collect()),
            ("fluid_force_x".into(), forces.iter().map(|f| f.x).collect()),
            ("fluid_force_y".into(), forces.iter().map(|f| f.y).collect()),
            ("fluid_force_z".into(), forces.iter().map(|f| f.z).collect()),
        ]
    }

    fn write_fields(&self, world: &World, dir: &std::path::Path, frame: usize) -> Result<Vec<std::path::PathBuf>, ModelError> {
        let Some(grid) = self.state.grid.as_ref() else { return Ok(Vec::new()) };
        let rel = std::path::PathBuf::from("snapshots").join(format!("fluid_{frame:05}.vti"));
        let path = dir.join(&rel);
        let io = |source| ModelError::Io { path: path.clone(), source };
        std::fs::create_dir_all(path.parent().expect("has parent")).map_err(io)?;
        let file = std::fs::File::create(&path).map_err(io)?;
        let mut w = std::io::BufWriter::new(file);
        self.write_vti(&mut w, grid, &Self::boundary(world)).map_err(io)?;
        std::io::Write::flush(&mut w).map_err(io)?;
        Ok(vec![rel])
    }

    fn save_state(&self) -> Vec<u8> {
        postcard::to_allocvec(&self.state).unwrap_or_default()
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), ModelError> {
        if bytes.is_empty() {
            return Ok(());
        }
        self.state = postcard::from_bytes(bytes).map_err(|e| ModelError::Checkpoint(format!("darcy state: {e}")))?;
        self.refresh_gradient4();
        Ok(())
    }
}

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
