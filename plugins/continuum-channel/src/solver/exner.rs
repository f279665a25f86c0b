//! Eq 1, the Exner equation: one implicit sweep over the nodes in flow order.
//!
//! Finite volumes, (1 − Φ) V_i (S_i − S_i^old)/Δt = F_{i−½} − F_{i+½} − creep, backward
//! Euler. The face fluxes come from upstream only (see `flow`), so when the nodes are
//! visited in flow order every incoming flux is final and each node is one scalar
//! equation g(S_i) = α S_i + β − Σ_out F(S_i) = 0, increasing in S_i (∂F/∂S_i ≤ 0 for
//! the outgoing fluxes): bracketed on [S_min, max(S_min, S_max,i)] and solved by
//! safeguarded Newton ([`newton`]); past the threshold area of the bedload law there is no
//! transport and the root is explicit. The triangular system is thereby solved exactly in
//! one sweep.
//!
//! The root is projected onto its bounds; the volume the projection adds or removes is
//! booked (floor fill at S_min, flank collapse at S_max), as are the Newton residual and
//! the creep inflow, so the sediment budget closes ([`SweepResult`]). Creep closes the
//! channel above the floor implicitly and opens it (overpressure) explicitly. The root a
//! node would have without its upper bound is kept too: the limiter (see `limits`) may
//! let the node rise to it when its bound moves up.

use super::flow::NONE;
use super::{ChannelSolver, SedimentBudget};

/// One outgoing face of a node: (|Q| used with S_i, c1, c0, face index), its flux
/// F = max(0, c1 Q_s(q, S_i) − c0).
type Outgoing = (f64, f64, f64, usize);

/// Result of one sweep of the implicit Exner update.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct SweepResult {
    pub(super) budget: SedimentBudget,
    pub(super) newton_iterations: u64,
}

impl ChannelSolver {
    /// One backward-Euler sweep of the Exner equation over Δt = `dt` from `self.old`, with
    /// bounds `caps` and creep rates `creep`, writing S into `out` and, into `unlimited`, the
    /// root the node would have without its upper bound (what the limiter may let it rise
    /// to when the bound moves up). Nodes are visited in flow order, so each node's
    /// upstream neighbours are final when it is solved.
    pub(super) fn sweep(&self, dt: f64, caps: &[f64], creep: &[f64], out: &mut [f64], unlimited: &mut [f64], flux: &mut [f64]) -> SweepResult {
        let n = out.len();
        let mut res = SweepResult::default();
        let law = &self.bedload;
        let creeps = self.closure.creeps();
        let faces = &self.faces;
        for (k, f) in faces.iter().enumerate() {
            if f.up == NONE {
                flux[k] = f.fixed;
            }
        }
        for &iu in &self.order {
            let i = iu as usize;
            // Faces i (upstream side, the head face for i = 0) and i + 1 (downstream side,
            // the terminus face for i = n − 1). Incoming faces are final (their upstream
            // nodes come earlier in flow order); outgoing ones depend on S_i through
            // F = max(0, c1 Q_s(q, S_i) − c0).
            let mut inflow = 0.0;
            let mut outs = [(0.0f64, 0.0f64, 0.0f64, 0usize); 2];
            let mut n_out = 0;
            for k in [i, i + 1] {
                let f = &faces[k];
                if f.up == iu {
                    let c0 = if f.upup == NONE { 0.0 } else { (f.c1 - 1.0) * law.flux(f.q2, out[f.upup as usize]) };
                    outs[n_out] = (f.q, f.c1, c0, k);
                    n_out += 1;
                } else {
                    inflow += flux[k];
                }
            }
            let c = if creeps { creep[i] } else { 0.0 };
            let (x, free) = self.solve_node(i, dt, inflow, &outs[..n_out], caps[i], c, &mut res);
            unlimited[i] = free;
            out[i] = x;
            // The outgoing face fluxes, now final.
            for &(qq, c1, c0, k) in &outs[..n_out] {
                flux[k] = (c1 * law.flux(qq, x) - c0).max(0.0);
            }
        }
        // Boundary faces: the head face carries bedload in (fixed) or out (node 0's), the
        // terminus face carries node n − 1's out (nothing comes in there).
        res.budget.imported += if faces[0].up == NONE { flux[0] } else { -flux[0] } * dt;
        if faces[n].up != NONE {
            res.budget.exported += flux[n] * dt;
        }
        res
    }

    /// Solves node i's equation g(S) = 0 of the sweep, given its incoming flux `inflow`, its
    /// outgoing faces `outs`, its bound `cap` (S_max,i) and creep rate `c`, and books what the
    /// projection onto [S_min, max(S_min, cap)], the Newton residual and the creep add to
    /// `res`. Returns S_i and the root without the upper bound.
    #[allow(clippy::too_many_arguments)]
    fn solve_node(&self, i: usize, dt: f64, inflow: f64, outs: &[Outgoing], cap: f64, c: f64, res: &mut SweepResult) -> (f64, f64) {
        let law = &self.bedload;
        let w = self.solid_fraction * self.volume[i];
        let s_old = self.old[i];
        // g(S) = α S + β − Σ_out F(S), increasing in S.
        // Creep acts on the channel above the floor, −c (S − S_min): there is nothing to
        // close in a channel that does not exist. Closing (c ≥ 0) is implicit, opening
        // (overpressure, c < 0) explicit and bounded by the step control and the guard.
        let lo = self.min_area;
        let (alpha, beta) = if c >= 0.0 {
            (w / dt + w * c, -w / dt * s_old - w * c * lo + inflow)
        } else {
            (w / dt, -w / dt * s_old + w * c * (s_old - lo) + inflow)
        };
        let hi = cap.max(lo);
        let outflow = |x: f64| -> (f64, f64) {
            let mut q = 0.0;
            let mut d = 0.0;
            for &(qq, c1, c0, _) in outs {
                let (a, b) = law.flux_and_slope(qq, x);
                let v = c1 * a - c0;
                if v > 0.0 {
                    q += v;
                    d += c1 * b;
                }
            }
            (q, d)
        };
        let g = |x: f64| alpha * x + beta - outflow(x).0;
        // Root of g on [a, b] given g(a) < 0 < g(b). At and beyond the threshold area
        // there is no transport and g is linear.
        let thr = outs.iter().map(|o| law.threshold_area(o.0)).fold(0.0f64, f64::max);
        let root = |a: f64, b: f64| -> (f64, u32) {
            if thr < b {
                let t = thr.max(a);
                if g(t) <= 0.0 {
                    return ((-beta / alpha).clamp(t, b), 1);
                }
                newton(alpha, beta, &outflow, s_old.clamp(a, t), a, t, self.newton_tol)
            } else {
                newton(alpha, beta, &outflow, s_old.clamp(a, b), a, b, self.newton_tol)
            }
        };
        let (x, iters, free) = if outs.is_empty() {
            let r = (-beta / alpha).max(lo);
            (r.min(hi), 0, r)
        } else if g(lo) >= 0.0 {
            (lo, 1, lo)
        } else if g(hi) <= 0.0 {
            // Held at the bound; the unlimited root lies in [hi, (out(hi) − β)/α].
            let ub = ((outflow(hi).0 - beta) / alpha).max(hi);
            let r = if g(ub) <= 0.0 { ub } else { root(hi, ub).0 };
            (hi, 2, r)
        } else {
            let (r, it) = root(lo, hi);
            (r, it, r)
        };
        res.newton_iterations += iters as u64;
        // Booking: g(x)·Δt is what the projection added (x at a bound) or the Newton
        // residual (x inside).
        let gx = g(x) * dt;
        if x <= lo && gx > 0.0 {
            res.budget.floor_fill += gx;
        } else if x >= hi && gx < 0.0 {
            res.budget.flank_collapse -= gx;
        } else {
            res.budget.solver_defect += gx;
        }
        let c_term = if c >= 0.0 { w * c * (x - lo) } else { w * c * (s_old - lo) };
        res.budget.creep_inflow += c_term * dt;
        (x, free)
    }
}

/// Safeguarded Newton for α x + β − out(x) = 0 on [lo, hi] where the left side is
/// increasing, starting at `x0`. Returns the root and the iterations.
#[inline]
pub(super) fn newton<F: Fn(f64) -> (f64, f64)>(alpha: f64, beta: f64, outflow: &F, x0: f64, lo: f64, hi: f64, tol: f64) -> (f64, u32) {
    let (mut a, mut b) = (lo, hi);
    let mut x = x0;
    for it in 1..=100 {
        let (q, dq) = outflow(x);
        let g = alpha * x + beta - q;
        if g > 0.0 {
            b = x;
        } else {
            a = x;
        }
        let dg = alpha - dq; // > 0
        let step = g / dg;
        if step.abs() <= tol * x {
            return ((x - step).clamp(a, b), it);
        }
        let mut next = x - step;
        if !(next >= a && next <= b) {
            next = 0.5 * (a + b);
        }
        if (b - a) <= tol * a {
            return (next, it);
        }
        x = next;
    }
    (x, 100)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn newton_finds_root_of_monotone_function() {
        let out = |x: f64| (1.0 / x, -1.0 / (x * x));
        // x − 2 − 1/x = 0 → x = 1 + √2.
        let (x, it) = newton(1.0, -2.0, &out, 0.5, 0.1, 10.0, 1e-14);
        assert!((x - (1.0 + 2f64.sqrt())).abs() < 1e-12, "{x}");
        assert!(it < 20);
    }
}
