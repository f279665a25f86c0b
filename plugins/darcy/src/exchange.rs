//! Grains ↔ grid (steps 1 and 3 of the crate overview): the deposit spreads each grain's
//! volume (m³) and momentum over the eight nearest cell centres with the cloud-in-cell
//! kernel, giving the capped porosity and the mean grain velocity (m/s) per cell; the
//! Eq 12 force f = −V ∇p_f − ρ_f V g (N) is gathered back at each grain with the same
//! kernel. Both run over fixed chunks of grains in parallel, with an AVX2 build of the
//! per-chunk loop that does the same operations in the same order (the same bits).

use esker_core::plugin::World;
use glam::DVec3;
use rayon::prelude::*;

use crate::grid::{self, Grid};
use crate::points::{PackedPoints, Points};
use crate::solver;
use crate::Darcy;

/// One cell of a deposit buffer (solid volume and momentum, m³ and m⁴/s), aligned to its
/// 32 bytes: the scatter's four-lane loads and stores of a cell then never straddle two
/// cache lines, and the load of a cell that the grain before just stored is forwarded
/// from the store (a straddling one waits for the store to reach the cache): 1.06× on
/// the wet paper scene. (The same alignment for the gradient the Eq 12 force reads
/// measured no gain.)
#[repr(C, align(32))]
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Cell4(pub [f64; 4]);

/// Grains per deposit task. Fixed (not tied to the thread count), so the per-cell sums
/// are added in the same order whatever the number of threads.
pub const DEPOSIT_CHUNK: usize = 8192;

impl Darcy {
    /// Spreads grain volumes and velocities onto the grid: fills `state.porosity`
    /// (capped) and `velocity`.
    pub(crate) fn deposit(&mut self, world: &World) {
        let g = &world.grains;
        self.deposit_from(world, PackedPoints(&g.position), PackedPoints(&g.velocity));
    }

    /// [`Darcy::deposit`] with the positions `xs` (m) and velocities `us` (m/s) read
    /// from `xs` and `us` (the view's or the kernel's arrays; `world.grains` gives the
    /// radii and ids).
    pub(crate) fn deposit_from<P: Points>(&mut self, world: &World, xs: P, us: P) {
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
            buf.resize(ncell, Cell4::default());
            // SAFETY: `Cell4` is a `repr(C)` `[f64; 4]` (the same size; a larger alignment).
            let buf: &mut [[f64; 4]] = unsafe { std::slice::from_raw_parts_mut(buf.as_mut_ptr().cast(), buf.len()) };
            let start = ci * DEPOSIT_CHUNK;
            let (x, r, u) = (xs.from(start), &g.radius[start..], us.from(start));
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
                    acc[k] += b[c].0[k];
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

    /// Adds the Eq 12 force of the fluid to every grain's force (N); see
    /// [`FluidCoupling::apply_forces`](esker_core::plugin::FluidCoupling::apply_forces).
    pub(crate) fn apply_fluid_forces(&mut self, world: &mut World) {
        let mut force = std::mem::take(&mut world.grains.force);
        self.add_fluid_forces(world, PackedPoints(&world.grains.position), &mut force);
        world.grains.force = force;
    }

    /// This step's Eq 12 force on each grain into `force_field` (N; see
    /// [`FluidCoupling::prepare_grain_forces`](esker_core::plugin::FluidCoupling::prepare_grain_forces)):
    /// what [`Darcy::apply_fluid_forces`] adds onto zeroed accumulators, the same bits.
    /// The positions (m) come from `xs`.
    pub(crate) fn fill_force_field<P: Points>(&mut self, world: &World, xs: P) {
        let mut field = std::mem::take(&mut self.force_field);
        field.clear();
        field.resize(world.grains.len(), DVec3::ZERO);
        self.add_fluid_forces(world, xs, &mut field);
        self.force_field = field;
    }

    /// Adds the Eq 12 force on each grain of `world.grains` to `force` (N, one per
    /// grain), with the positions (m) from `xs` where the stencils are taken anew.
    fn add_fluid_forces<P: Points>(&mut self, world: &World, xs: P, force: &mut [DVec3]) {
        if self.gradient4.len() != self.state.gradient.len() {
            self.refresh_gradient4();
        }
        let Some(grid) = self.state.grid.as_ref() else { return };
        // The fluid is evaluated at fluid steps: the force uses the kernel stencils of the
        // last deposit (the grains' positions at the last fluid step; exactly the current
        // ones with step_interval 1), unless the grains were reordered since (a
        // neighbour-list rebuild): then the stencils are taken at the current positions
        // and kept. One pass: f += −V ∇p(x) − ρ_f V g.
        let g = &world.grains;
        let reuse = self.state.stencil_ids == g.id;
        let gravity = world.gravity;
        let rho = self.params.density;
        let grad = &self.gradient4;
        self.state.stencils.resize(g.len(), grid::Stencil::default());
        let avx2 = deposit_avx2_available();
        let chunk = esker_core::dem::GRAIN_CHUNK;
        assert!(xs.len() >= force.len(), "fewer positions than grains");
        force
            .par_chunks_mut(chunk)
            .zip(self.state.stencils.par_chunks_mut(chunk))
            .zip(g.radius.par_chunks(chunk))
            .enumerate()
            .for_each(|(ci, ((f, st), r))| {
                let x = xs.from(ci * chunk);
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

    /// The Eq 12 force on a grain of radius `r` at `x`, N.
    #[inline]
    pub(crate) fn grain_force(&self, grid: &Grid, gravity: DVec3, x: DVec3, r: f64) -> DVec3 {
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
fn deposit_chunk<P: Points>(grid: &Grid, buf: &mut [[f64; 4]], sts: &mut [grid::Stencil], x: P, r: &[f64], u: P) {
    for (o, st) in sts.iter_mut().enumerate() {
        *st = grid.stencil(x.at(o));
        let r = r[o];
        let v = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        let u = u.at(o);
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
unsafe fn deposit_chunk_avx2<P: Points>(grid: &Grid, buf: &mut [[f64; 4]], sts: &mut [grid::Stencil], x: P, r: &[f64], u: P) {
    // The stencils four grains at a time (the same bits as `Grid::stencil`), then the
    // scatter grain by grain in the same order as the scalar loop.
    // SAFETY: the caller's contract (AVX2).
    unsafe { crate::stencil_avx2::stencils(grid, x, sts) };
    for (o, st) in sts.iter().enumerate() {
        let r = r[o];
        let v = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        let u = u.at(o);
        st.scatter4(buf, v, [1.0, u.x, u.y, u.z]);
    }
}

/// What [`fluid_force_chunk`] needs besides the grains.
#[derive(Clone, Copy)]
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
fn fluid_force_chunk<P: Points>(c: &FluidForce<'_>, f: &mut [DVec3], st: &mut [grid::Stencil], x: P, r: &[f64]) {
    for (k, (f, st)) in f.iter_mut().zip(st.iter_mut()).enumerate() {
        if !c.reuse {
            *st = c.grid.stencil(x.at(k));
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
unsafe fn fluid_force_chunk_avx2<P: Points>(c: &FluidForce<'_>, f: &mut [DVec3], st: &mut [grid::Stencil], x: P, r: &[f64]) {
    if c.reuse {
        fluid_force_chunk(c, f, st, x, r)
    } else {
        // New stencils four at a time (the same bits), then the force with them.
        let n = f.len().min(st.len());
        // SAFETY: the caller's contract (AVX2).
        unsafe { crate::stencil_avx2::stencils(c.grid, x, &mut st[..n]) };
        fluid_force_chunk(&FluidForce { reuse: true, ..*c }, f, st, x, r)
    }
}
