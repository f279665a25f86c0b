//! The `darcy` module itself ([`Darcy`]): its checkpointed state (the grid, the cell
//! pressures, porosities and gradients, the last solve and the deposit's kernel stencils),
//! the scratch buffers of a fluid step, read access for tests and tools, and the fluid grid
//! written as VTK ImageData. What it does lives beside it: `step.rs` (grid set-up and the
//! fluid step of Eq 14), `exchange.rs` (grains → grid and the Eq 12 force grid → grains)
//! and `coupling.rs` (the interface the engine calls).

use esker_core::fluid::FluidBoundary;
use esker_core::plugin::World;
use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::grid::{self, Grid};
use crate::params::DarcyParams;
use crate::solver::{FluidProperties, SolveReport, Solver};

/// The persistent state (checkpointed).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub(crate) struct State {
    pub(crate) initialized: bool,
    pub(crate) grid: Option<Grid>,
    /// p_f at cell centres, Pa.
    pub(crate) pressure: Vec<f64>,
    /// Capped porosity of the last deposit.
    pub(crate) porosity: Vec<f64>,
    /// Cell-centred ∇p_f, Pa/m.
    pub(crate) gradient: Vec<DVec3>,
    /// Grid top at the last fluid step, m.
    pub(crate) top: f64,
    /// Grain steps and time since the last fluid step.
    pub(crate) pending_steps: u32,
    pub(crate) pending_time: f64,
    /// Fluid steps and CG iterations since the module started.
    pub(crate) fluid_steps: u64,
    pub(crate) total_iterations: u64,
    pub(crate) last: SolveReport,
    /// Kernel stencils of the grains at the last deposit, for the grain order
    /// `stencil_ids` (the Eq 12 forces are evaluated there until the next fluid step).
    pub(crate) stencils: Vec<grid::Stencil>,
    pub(crate) stencil_ids: Vec<u32>,
}

/// The Darcy solver module.
pub struct Darcy {
    pub(crate) params: DarcyParams,
    pub(crate) props: FluidProperties,
    pub(crate) state: State,
    pub(crate) solver: Solver,
    pub(crate) chunk_buffers: Vec<Vec<crate::exchange::Cell4>>,
    pub(crate) links: Vec<[u32; 6]>,
    pub(crate) solid: Vec<f64>,
    pub(crate) velocity: Vec<DVec3>,
    pub(crate) porosity_prev: Vec<f64>,
    pub(crate) porosity_gradient: Vec<DVec3>,
    pub(crate) source: Vec<f64>,
    /// `state.gradient` as four lanes (x, y, z, 0) for the per-grain gather.
    pub(crate) gradient4: Vec<[f64; 4]>,
    /// This step's Eq 12 force per grain, N (the field the kernel adds).
    pub(crate) force_field: Vec<DVec3>,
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
            force_field: Vec::new(),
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

    pub(crate) fn top(&self, world: &World) -> f64 {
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

    pub(crate) fn boundary(world: &World) -> FluidBoundary {
        world.fluid_boundary.clone().unwrap_or_default()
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
}
