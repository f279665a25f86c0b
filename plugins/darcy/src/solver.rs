//! The implicit pressure step of Eq 14 on the fluid grid.
//!
//! Multiplying Eq 14 by β_f φ V (V the cell volume) gives its conservative form for cell i,
//! discretised with backward Euler (fully implicit, θ = 1):
//!
//! ```text
//! S_i (p_i − p_i⁰)/Δt = Σ_faces C_f (p_j − p_i) + Σ_boundary faces (C_b (p_b − p_i) or q A) + Q_i
//! ```
//!
//! with the storage S_i = β_f φ_i V, the face conductance C_f = k_f A_f/(h μ_f) built from
//! the harmonic mean k_f = 2 k_i k_j/(k_i + k_j), a held face's C_b = k_i A_f/(h/2 · μ_f) to
//! the face pressure p_b half a cell away, and the porosity source Q_i (m³/s) computed by
//! the caller. The matrix is symmetric positive definite (an M-matrix), so the step is
//! solved with Jacobi-preconditioned conjugate gradients to a relative residual
//! ‖b − A p‖₂ ≤ tol ‖b‖₂, warm-started from p⁰. It is unconditionally stable and keeps
//! the discrete maximum principle for any Δt; the explicit limit Δt ≤ 1/(D Σ 2/h²) with
//! D = k/(β_f φ μ_f) is only reported ([`SolveReport::explicit_ratio`]).
//!
//! Every reduction sums fixed chunks of cells in a fixed order, so the result does not
//! depend on the number of threads.

use esker_core::fluid::{Face, FaceCondition, FluidBoundary};
use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::grid::{Grid, CLOSED, NONE};

/// Restarts of CG from the true residual when the recursive one met the tolerance but
/// the true one did not.
const MAX_RESTARTS: u32 = 4;

/// Cells per parallel task (fixed, so sums do not depend on the thread count).
pub const CELL_CHUNK: usize = 2048;

/// Fluid and permeability constants (paper Table 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FluidProperties {
    /// Dynamic viscosity μ_f, Pa s (scaled model time).
    pub viscosity: f64,
    /// Adiabatic compressibility β_f, 1/Pa (scaled model time).
    pub compressibility: f64,
    /// Permeability prefactor k_c, m² (k = k_c φ³/(1 − φ)²).
    pub permeability_prefactor: f64,
}

impl FluidProperties {
    /// Table 1 values.
    pub const PAPER: FluidProperties =
        FluidProperties { viscosity: 1.797e-6, compressibility: 1.426e-8, permeability_prefactor: 3.5e-13 };

    /// k(φ) = k_c φ³/(1 − φ)², m².
    #[inline]
    pub fn permeability(&self, phi: f64) -> f64 {
        self.permeability_prefactor * phi * phi * phi / ((1.0 - phi) * (1.0 - phi))
    }

    /// Pressure diffusivity D = k/(β_f φ μ_f) of Eq 14, m²/s (Terzaghi's c_v).
    #[inline]
    pub fn diffusivity(&self, phi: f64) -> f64 {
        self.permeability(phi) / (self.compressibility * phi * self.viscosity)
    }
}

/// What one implicit step did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SolveReport {
    /// Conjugate-gradient iterations.
    pub iterations: u32,
    /// Final relative residual ‖b − A p‖₂/‖b‖₂ (0 when b = 0).
    pub residual: f64,
    /// ‖b‖₂ of the step, m³/s (the residual's scale).
    pub rhs_norm: f64,
    /// Whether the residual reached the tolerance.
    pub converged: bool,
    /// Rate of change of stored fluid volume Σ S_i (p_i − p_i⁰)/Δt, m³/s.
    pub storage_rate: f64,
    /// Net inflow through the boundary faces, m³/s.
    pub boundary_inflow: f64,
    /// Net porosity source Σ Q_i, m³/s.
    pub source_rate: f64,
    /// storage − inflow − source, m³/s (zero for an exactly solved conservative step).
    pub imbalance: f64,
    /// |imbalance| over the sum of the magnitudes of the three terms (0 when all vanish).
    pub relative_imbalance: f64,
    /// Δt over the explicit diffusion limit of the most diffusive cell.
    pub explicit_ratio: f64,
}

/// Work arrays of the implicit step (reused between steps).
#[derive(Debug, Default, Clone)]
pub struct Solver {
    links: Vec<[u32; 6]>,
    nbr: Vec<[u32; 6]>,
    cond: Vec<[f64; 6]>,
    diag: Vec<f64>,
    inv_diag: Vec<f64>,
    rhs: Vec<f64>,
    old: Vec<f64>,
    r: Vec<f64>,
    d: Vec<f64>,
    q: Vec<f64>,
    /// Neighbour table belongs to this grid shape.
    shape: Option<([usize; 3], [bool; 3])>,
}

/// Deterministic chunked sum of `f(i)` over `0..n`.
fn chunked_sum(n: usize, f: impl Fn(usize) -> f64 + Sync) -> f64 {
    if n <= CELL_CHUNK {
        return (0..n).map(f).sum();
    }
    let parts: Vec<f64> = (0..n.div_ceil(CELL_CHUNK))
        .into_par_iter()
        .map(|c| (c * CELL_CHUNK..((c + 1) * CELL_CHUNK).min(n)).map(&f).sum::<f64>())
        .collect();
    parts.iter().sum()
}

/// The point at the centre of a cell's boundary face.
#[inline]
pub fn face_point(grid: &Grid, c: [usize; 3], axis: usize, upper: bool) -> DVec3 {
    let mut x = grid.centre(c);
    x[axis] += if upper { 0.5 } else { -0.5 } * grid.h[axis];
    x
}

/// The grid's constant factors of a step's conductances.
struct CellGeometry {
    /// Cell volume V, m³.
    volume: f64,
    /// Face area A_f normal to each axis, m².
    area: [f64; 3],
    /// A_f/(h μ_f) along each axis, m/(Pa s): a face's conductance per unit permeability.
    geo: [f64; 3],
    /// Σ 2/h² over the axes, 1/m² (the explicit diffusion limit's factor).
    explicit: f64,
}

impl CellGeometry {
    /// The factors of `grid` for a fluid of viscosity μ_f in `props`.
    fn of(grid: &Grid, props: &FluidProperties) -> Self {
        let volume = grid.cell_volume();
        let mu = props.viscosity;
        let area = [grid.face_area(0), grid.face_area(1), grid.face_area(2)];
        let inv_h = [1.0 / grid.h.x, 1.0 / grid.h.y, 1.0 / grid.h.z];
        let geo = [area[0] * inv_h[0] / mu, area[1] * inv_h[1] / mu, area[2] * inv_h[2] / mu];
        let explicit = inv_h.iter().map(|x| 2.0 * x * x).sum::<f64>();
        Self { volume, area, geo, explicit }
    }
}

/// The inputs of one implicit step, with the grid's factors.
struct StepInputs<'a> {
    grid: &'a Grid,
    props: &'a FluidProperties,
    bc: &'a FluidBoundary,
    /// The (capped) cell porosity φ_i.
    porosity: &'a [f64],
    /// The porosity source Q_i, m³/s.
    source: &'a [f64],
    /// Step length Δt, s.
    dt: f64,
    cells: CellGeometry,
}

impl StepInputs<'_> {
    /// Adds a boundary face's terms to cell `c`'s diagonal (m³/(Pa s)) and right-hand
    /// side (m³/s): the inflow q A of an inflow face, or the conductance
    /// C_b = 2 k A_f/(h μ_f) to the face pressure p_b of a held face (`k` the cell's
    /// permeability, m²).
    fn boundary_face(&self, c: usize, axis: usize, upper: bool, k: f64, diag: &mut f64, rhs: &mut f64) {
        let (grid, bc) = (self.grid, self.bc);
        match bc.face(Face::of(axis, upper)) {
            FaceCondition::NoFlow => {}
            FaceCondition::Inflow(qn) => {
                *rhs += qn * self.cells.area[axis];
            }
            cond_kind @ (FaceCondition::Pressure | FaceCondition::FixedPressure(_)) => {
                let cb = 2.0 * k * self.cells.geo[axis];
                let pb = match cond_kind {
                    FaceCondition::FixedPressure(v) => v,
                    _ => bc.pressure.at(face_point(grid, grid.coords(c), axis, upper)),
                };
                *diag += cb;
                *rhs += cb * pb;
            }
        }
    }

    /// The inflow into cell `c` through its boundary faces at pressure `p` (Pa), m³/s;
    /// `links` are the cell's face links.
    fn boundary_inflow(&self, c: usize, links: &[u32; 6], p: &[f64]) -> f64 {
        let (grid, bc, area, geo) = (self.grid, self.bc, self.cells.area, self.cells.geo);
        let k = self.props.permeability(self.porosity[c]);
        let mut s = 0.0;
        for d in 0..6 {
            let (axis, upper) = (d / 2, d % 2 == 1);
            if links[d] != CLOSED {
                continue;
            }
            let cc = grid.coords(c);
            match bc.face(Face::of(axis, upper)) {
                FaceCondition::NoFlow => {}
                FaceCondition::Inflow(qn) => s += qn * area[axis],
                FaceCondition::FixedPressure(v) => s += 2.0 * k * geo[axis] * (v - p[c]),
                FaceCondition::Pressure => {
                    s += 2.0 * k * geo[axis] * (bc.pressure.at(face_point(grid, cc, axis, upper)) - p[c])
                }
            }
        }
        s
    }
}

impl Solver {
    /// A solver with empty work arrays.
    pub fn new() -> Self {
        Self::default()
    }

    /// The face links of the grid of the last step ([`Grid::links`]).
    pub fn links(&self) -> &[[u32; 6]] {
        &self.links
    }

    /// Sizes the work arrays to the grid, and builds its face links and neighbour table
    /// anew when the grid's shape or periodicity changed.
    fn prepare(&mut self, grid: &Grid) {
        let n = grid.len();
        if self.shape != Some((grid.n, grid.periodic)) {
            self.links = grid.links();
            self.nbr = self
                .links
                .iter()
                .enumerate()
                .map(|(c, l)| l.map(|x| if x == CLOSED || x == NONE { c as u32 } else { x }))
                .collect();
            self.shape = Some((grid.n, grid.periodic));
        }
        for v in [&mut self.diag, &mut self.inv_diag, &mut self.rhs, &mut self.old, &mut self.r, &mut self.d, &mut self.q] {
            v.resize(n, 0.0);
        }
        self.cond.resize(n, [0.0; 6]);
    }

    /// One implicit step of length `dt` (s). `porosity` is the (capped) cell porosity,
    /// `source` the porosity source Q_i in m³/s, `p` the pressure (in: p⁰, out: the new
    /// pressure). Stops at relative residual `tol` or after `max_iterations`.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        grid: &Grid,
        props: &FluidProperties,
        bc: &FluidBoundary,
        porosity: &[f64],
        source: &[f64],
        dt: f64,
        p: &mut [f64],
        tol: f64,
        max_iterations: u32,
    ) -> SolveReport {
        let n = grid.len();
        assert!(porosity.len() == n && source.len() == n && p.len() == n, "field sizes match the grid");
        self.prepare(grid);
        let inputs = StepInputs { grid, props, bc, porosity, source, dt, cells: CellGeometry::of(grid, props) };
        let max_d = self.assemble(&inputs, p);
        self.old.copy_from_slice(p);

        let b_norm = chunked_sum(n, |i| self.rhs[i] * self.rhs[i]).sqrt();
        let mut report = SolveReport { explicit_ratio: dt * max_d * inputs.cells.explicit, rhs_norm: b_norm, ..Default::default() };
        if b_norm == 0.0 {
            p.iter_mut().for_each(|x| *x = 0.0);
            report.converged = true;
        } else {
            let (it, r_norm) = self.conjugate_gradients(p, b_norm, tol, max_iterations);
            report.iterations = it;
            report.residual = r_norm / b_norm;
            report.converged = report.residual <= tol;
        }
        self.volume_balance(&inputs, p, &mut report);
        report
    }

    /// Assembles the step's system: the face conductances C_f (m³/(Pa s)), the diagonal
    /// S_i/Δt + Σ C, and the right-hand side S_i p_i⁰/Δt + Q_i + boundary terms (m³/s).
    /// Returns the largest pressure diffusivity D of a cell, m²/s.
    fn assemble(&mut self, inputs: &StepInputs, p: &[f64]) -> f64 {
        let (props, porosity, source, dt) = (inputs.props, inputs.porosity, inputs.source, inputs.dt);
        let mut max_d = 0.0f64;
        for c in 0..inputs.grid.len() {
            let phi = porosity[c];
            let k = props.permeability(phi);
            max_d = max_d.max(props.diffusivity(phi));
            let storage = props.compressibility * phi * inputs.cells.volume / dt;
            let mut diag = storage;
            let mut rhs = storage * p[c] + source[c];
            for d in 0..6 {
                let (axis, upper) = (d / 2, d % 2 == 1);
                let link = self.links[c][d];
                let cond = if link == NONE {
                    0.0
                } else if link != CLOSED {
                    let kn = props.permeability(porosity[link as usize]);
                    let kf = if k + kn > 0.0 { 2.0 * k * kn / (k + kn) } else { 0.0 };
                    kf * inputs.cells.geo[axis]
                } else {
                    inputs.boundary_face(c, axis, upper, k, &mut diag, &mut rhs);
                    0.0
                };
                self.cond[c][d] = cond;
                diag += cond;
            }
            self.diag[c] = diag;
            self.inv_diag[c] = 1.0 / diag;
            self.rhs[c] = rhs;
        }
        max_d
    }

    /// Jacobi-preconditioned conjugate gradients on the assembled system, warm-started
    /// from `p` (in: p⁰, out: the solution), to ‖r‖₂ ≤ `tol` ‖b‖₂ (`b_norm` = ‖b‖₂, m³/s)
    /// or `max_iterations`. Returns the iterations and the final true ‖r‖₂ (m³/s).
    fn conjugate_gradients(&mut self, p: &mut [f64], b_norm: f64, tol: f64, max_iterations: u32) -> (u32, f64) {
        let n = p.len();
        self.residual_into(p);
        let mut r_norm = chunked_sum(n, |i| self.r[i] * self.r[i]).sqrt();
        for i in 0..n {
            self.d[i] = self.r[i] * self.inv_diag[i];
        }
        let mut rz = chunked_sum(n, |i| self.r[i] * self.d[i]);
        let mut it = 0;
        // CG's recursively updated residual drifts from the true one by rounding; near
        // a tight tolerance the true residual can end just above it. Then CG restarts
        // from the true residual (residual replacement), at most a few times.
        let mut restarts = 0;
        loop {
            while r_norm > tol * b_norm && it < max_iterations {
                self.apply();
                let dq = chunked_sum(n, |i| self.d[i] * self.q[i]);
                if dq <= 0.0 {
                    break;
                }
                let alpha = rz / dq;
                for i in 0..n {
                    p[i] += alpha * self.d[i];
                    self.r[i] -= alpha * self.q[i];
                }
                let rz_new = chunked_sum(n, |i| self.r[i] * self.r[i] * self.inv_diag[i]);
                r_norm = chunked_sum(n, |i| self.r[i] * self.r[i]).sqrt();
                let beta = rz_new / rz;
                rz = rz_new;
                for i in 0..n {
                    self.d[i] = self.r[i] * self.inv_diag[i] + beta * self.d[i];
                }
                it += 1;
            }
            // The true residual (not the recursively updated one).
            self.residual_into(p);
            r_norm = chunked_sum(n, |i| self.r[i] * self.r[i]).sqrt();
            if r_norm <= tol * b_norm || it >= max_iterations || restarts >= MAX_RESTARTS {
                break;
            }
            restarts += 1;
            for i in 0..n {
                self.d[i] = self.r[i] * self.inv_diag[i];
            }
            rz = chunked_sum(n, |i| self.r[i] * self.d[i]);
        }
        (it, r_norm)
    }

    /// The fluid volume balance of the step from its definitions (storage rate, boundary
    /// inflow, porosity source and their imbalance, m³/s), written into `report`.
    fn volume_balance(&self, inputs: &StepInputs, p: &[f64], report: &mut SolveReport) {
        let n = inputs.grid.len();
        let (props, porosity, source, vol, dt) = (inputs.props, inputs.porosity, inputs.source, inputs.cells.volume, inputs.dt);
        let storage_rate = chunked_sum(n, |c| props.compressibility * porosity[c] * vol / dt * (p[c] - self.old[c]));
        let source_rate = chunked_sum(n, |c| source[c]);
        let links = &self.links;
        let boundary_inflow = chunked_sum(n, |c| inputs.boundary_inflow(c, &links[c], p));
        let imbalance = storage_rate - boundary_inflow - source_rate;
        let scale = storage_rate.abs() + boundary_inflow.abs() + source_rate.abs();
        report.storage_rate = storage_rate;
        report.boundary_inflow = boundary_inflow;
        report.source_rate = source_rate;
        report.imbalance = imbalance;
        report.relative_imbalance = if scale > 0.0 { imbalance.abs() / scale } else { 0.0 };
    }

    /// q = A d, in parallel chunks of cells.
    fn apply(&mut self) {
        let (nbr, cond, diag, d) = (&self.nbr, &self.cond, &self.diag, &self.d);
        let kernel = |c0: usize, out: &mut [f64]| {
            for (o, y) in out.iter_mut().enumerate() {
                let c = c0 + o;
                let nb = &nbr[c];
                let k = &cond[c];
                let mut s = diag[c] * d[c];
                for e in 0..6 {
                    s -= k[e] * d[nb[e] as usize];
                }
                *y = s;
            }
        };
        if self.q.len() <= CELL_CHUNK {
            kernel(0, &mut self.q);
        } else {
            self.q.par_chunks_mut(CELL_CHUNK).enumerate().for_each(|(ci, out)| kernel(ci * CELL_CHUNK, out));
        }
    }

    /// r = b − A p.
    fn residual_into(&mut self, p: &[f64]) {
        for (i, dst) in self.d.iter_mut().enumerate() {
            *dst = p[i];
        }
        self.apply();
        for i in 0..self.r.len() {
            self.r[i] = self.rhs[i] - self.q[i];
        }
    }
}

/// Cell-centred gradient of a cell field: along each axis, the mean of the gradients
/// across the cell's two faces; a boundary face contributes the gradient that its
/// condition imposes when `bc` is given (held face: (p − p_b)/(h/2); no flow: 0; inflow
/// q: −q μ/k), and 0 otherwise (used for the porosity). Exact for a linear field that
/// satisfies the conditions.
pub fn cell_gradient(
    grid: &Grid,
    links: &[[u32; 6]],
    field: &[f64],
    bc: Option<(&FluidBoundary, &FluidProperties, &[f64])>,
    out: &mut Vec<DVec3>,
) {
    let n = grid.len();
    out.resize(n, DVec3::ZERO);
    let body = |c: usize| {
        let mut g = DVec3::ZERO;
        for axis in 0..3 {
            let h = grid.h[axis];
            let mut sum = 0.0;
            for upper in [false, true] {
                let sign = if upper { 1.0 } else { -1.0 };
                let link = links[c][2 * axis + upper as usize];
                sum += match link {
                    NONE => 0.0,
                    CLOSED => match bc {
                        None => 0.0,
                        Some((bc, props, porosity)) => match bc.face(Face::of(axis, upper)) {
                            FaceCondition::NoFlow => 0.0,
                            FaceCondition::Inflow(q) => {
                                // Inflow q through the lower face is +q along the axis:
                                // u = −(k/μ) ∂p/∂x ⇒ ∂p/∂x = −q μ/k (and +q μ/k at the upper face).
                                let k = props.permeability(porosity[c]);
                                if k > 0.0 {
                                    sign * q * props.viscosity / k
                                } else {
                                    0.0
                                }
                            }
                            FaceCondition::FixedPressure(v) => sign * (v - field[c]) / (0.5 * h),
                            FaceCondition::Pressure => {
                                let pb = bc.pressure.at(face_point(grid, grid.coords(c), axis, upper));
                                sign * (pb - field[c]) / (0.5 * h)
                            }
                        },
                    },
                    nb => sign * (field[nb as usize] - field[c]) / h,
                };
            }
            g[axis] = 0.5 * sum;
        }
        g
    };
    if n <= CELL_CHUNK {
        for (c, o) in out.iter_mut().enumerate() {
            *o = body(c);
        }
    } else {
        out.par_iter_mut().enumerate().with_min_len(CELL_CHUNK).for_each(|(c, o)| *o = body(c));
    }
}
