//! The fluid step (paper Eq 14): the grid built at the first stage the module is active
//! in (sized from the grains, its top on the followed wall, the pressure at its initial
//! condition), re-sized when a later stage moves the top discontinuously, and every
//! `step_interval` grain steps one implicit pressure step with the porosity source
//! −V/(1−φ) · f(φ) · (∂φ/∂t + v̄·∇φ) (m³/s per cell), followed by the cell-centred
//! ∇p_f (Pa/m) that the grain force reads.

use esker_core::error::ModelError;
use esker_core::fluid::FluidBoundary;
use esker_core::plugin::World;
use glam::DVec3;

use crate::grid::Grid;
use crate::params::Forcing;
use crate::points::{PackedPoints, Points};
use crate::solver;
use crate::Darcy;

impl Darcy {
    pub(crate) fn initialize(&mut self, world: &World) -> Result<(), ModelError> {
        let g = &world.grains;
        self.initialize_from(world, PackedPoints(&g.position), PackedPoints(&g.velocity))
    }

    /// [`Darcy::initialize`] with the grains' positions (m) and velocities (m/s) from
    /// `xs` and `us`.
    pub(crate) fn initialize_from<P: Points>(&mut self, world: &World, xs: P, us: P) -> Result<(), ModelError> {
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
        self.deposit_from(world, xs, us);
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
    pub(crate) fn rebase_top(&mut self, world: &World) {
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

    pub(crate) fn ensure_links(&mut self) {
        let grid = self.state.grid.as_ref().expect("grid built");
        if self.links.len() != grid.len() {
            self.links = grid.links();
        }
    }

    pub(crate) fn update_gradient(&mut self, bc: &FluidBoundary) {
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

    pub(crate) fn refresh_gradient4(&mut self) {
        self.gradient4.clear();
        self.gradient4.extend(self.state.gradient.iter().map(|g| [g.x, g.y, g.z, 0.0]));
    }

    /// One fluid step of length `dt`, the grains' positions and velocities from the view.
    pub(crate) fn fluid_step(&mut self, world: &World, dt: f64) -> Result<(), ModelError> {
        let g = &world.grains;
        self.fluid_step_from(world, dt, PackedPoints(&g.position), PackedPoints(&g.velocity))
    }

    /// One fluid step of length `dt`, with the grains' positions (m) and velocities
    /// (m/s) read from `xs` and `us`.
    pub(crate) fn fluid_step_from<P: Points>(&mut self, world: &World, dt: f64, xs: P, us: P) -> Result<(), ModelError> {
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
        self.deposit_from(world, xs, us);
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
}
