//! Eq 5 and the bounds of S: the backward sweep for P_c that limits S consistently.
//!
//! P_c,n−1 = 0 at the terminus and P_c,i = P_c,i+1 − (g_i + g_{i+1}) Δs/2 with
//! g = ∂P_c/∂s = ±(F Q|Q|/S^(8/3) − ψ) at the nodes (the sign from
//! [`PressureGradient`](crate::params::PressureGradient)), trapezoid, second order. P_c,i
//! depends only on S at the nodes i..n−1, so a sweep from the terminus to the head finds
//! P_c and limits S to [S_min, max(S_min, S_max(P_c,i))] in one pass, each node with the
//! S that is consistent with its own bound (the bound depends on S_i through g_i):
//! `limit_sweep` does it, `limit_node` finds the consistent S of one node (Illinois regula
//! falsi for the derived sign, a monotone fixed point for the printed one).
//!
//! The same sweep ends every Picard iteration of a step (it gives the bounds and creep
//! rates of the next), sets up the initial state and rebuilds P_c and S_max on restore,
//! which is why a restored state comes out bit for bit. [`ChannelSolver::pressure_profile`]
//! is the same arithmetic without the limiting, for any S.

use crate::physics::area_pow_8_3;

use super::ChannelSolver;

impl ChannelSolver {
    /// P_c (Pa) for a given S profile into `out`: Eq 5 by the trapezoid rule from
    /// P_c(L) = 0, without limiting S (same arithmetic as the limiter's sweep).
    pub fn pressure_profile(&self, area: &[f64], out: &mut [f64]) {
        let n = area.len();
        let f = self.friction;
        let half = 0.5 * self.ds;
        let grad = |i: usize| {
            let q = self.discharge[i];
            self.sign * (f * q * q.abs() / area_pow_8_3(area[i]) - self.psi[i])
        };
        out[n - 1] = 0.0;
        let mut g_next = grad(n - 1);
        for i in (0..n - 1).rev() {
            let g_i = grad(i);
            out[i] = (out[i + 1] - half * g_next) - half * g_i;
            g_next = g_i;
        }
    }

    /// Limits the current S to its bounds (backward sweep) and refreshes P_c, S_max, creep.
    pub(super) fn apply_limits(&mut self) {
        let mut area = std::mem::take(&mut self.state.area);
        let mut pc = std::mem::take(&mut self.effective_pressure);
        let mut caps = std::mem::take(&mut self.max_area);
        self.limit_sweep(&mut area, None, &mut pc, &mut caps);
        if self.closure.creeps() {
            self.closure.creep_rate(&pc, &mut self.creep);
        }
        self.state.area = area;
        self.effective_pressure = pc;
        self.max_area = caps;
    }

    /// The backward (terminus → head) sweep: integrates Eq 5 for P_c from P_c(L) = 0 and
    /// limits S to [S_min, max(S_min, S_max(P_c))] node by node. P_c,i depends only on S at
    /// nodes i..n−1, which are final when node i is reached, so the limit is applied
    /// consistently: a node that exceeds its bound gets the S that solves
    /// S = max(S_min, S_max(P_c,i(S))) (with the derived sign, lowering S raises the
    /// friction, lowers P_c and raises S_max, so the root is unique and bracketed). Fills
    /// `pc` and `caps`; returns the channel volume removed, m³ (not yet × (1 − Φ)).
    pub(super) fn limit_sweep(&self, area: &mut [f64], unlimited: Option<&[f64]>, pc: &mut [f64], caps: &mut [f64]) -> f64 {
        let n = area.len();
        let f = self.friction;
        let half = 0.5 * self.ds;
        let lo = self.min_area;
        let grad = |i: usize, x: f64| {
            let q = self.discharge[i];
            self.sign * (f * q * q.abs() / area_pow_8_3(x) - self.psi[i])
        };
        let mut removed = 0.0;
        pc[n - 1] = 0.0;
        let cap = self.closure.max_area_at(0.0);
        let hi = cap.max(lo);
        let x = area[n - 1];
        let target = match unlimited {
            _ if x > hi => hi,
            Some(u) if self.sign > 0.0 => u[n - 1].min(hi).max(x),
            _ => x,
        };
        removed += self.volume[n - 1] * (x - target);
        area[n - 1] = target;
        caps[n - 1] = cap;
        let mut g_next = grad(n - 1, area[n - 1]);
        for i in (0..n - 1).rev() {
            let base = pc[i + 1] - half * g_next;
            let mut x = area[i];
            let mut g_i = grad(i, x);
            let mut p = base - half * g_i;
            let mut cap = self.closure.max_area_at(p);
            let mut y = x;
            if x > cap.max(lo) {
                y = self.limit_node(i, base, lo, x);
            } else if let Some(u) = unlimited {
                // Held below its unlimited root by a bound that has since moved up: let it
                // rise to the consistent limit (derived sign only; with the printed sign a
                // rise lowers the bound and is left to the next iteration).
                let ub = u[i];
                if self.sign > 0.0 && ub > x && x < cap.max(lo) * (1.0 - 1e-12) {
                    y = if ub <= self.bound_at(i, base, ub) { ub } else { self.limit_node(i, base, x, ub) };
                }
            }
            if y != x {
                removed += self.volume[i] * (x - y);
                x = y;
                area[i] = x;
                g_i = grad(i, x);
                p = base - half * g_i;
                cap = self.closure.max_area_at(p);
            }
            pc[i] = p;
            caps[i] = cap;
            g_next = g_i;
        }
        removed
    }

    /// max(S_min, S_max(P_c,i)) at node i when its area is x and P_c,i = base − Δs/2 g_i(x).
    #[inline]
    fn bound_at(&self, i: usize, base: f64, x: f64) -> f64 {
        let q = self.discharge[i];
        let p = base - 0.5 * self.ds * self.sign * (self.friction * q * q.abs() / area_pow_8_3(x) - self.psi[i]);
        self.closure.max_area_at(p).max(self.min_area)
    }

    /// Largest S in [x_lo, x_hi] with S ≤ max(S_min, S_max(base − Δs/2 · g_i(S))) at node i,
    /// given that x_lo satisfies it and x_hi does not (see [`Self::limit_sweep`]).
    fn limit_node(&self, i: usize, base: f64, x_lo: f64, x_hi: f64) -> f64 {
        let lo = self.min_area;
        let bound = |x: f64| self.bound_at(i, base, x);
        if self.sign > 0.0 {
            // h(x) = x − bound(x) is increasing, h(x_lo) ≤ 0 < h(x_hi): Illinois regula
            // falsi on the bracket, returning the left end (where x ≤ bound(x) holds).
            let (mut a, mut b) = (x_lo, x_hi);
            let mut hb = b - bound(b);
            // The root is usually close to x_hi (the bound moved a little since the last
            // iteration): try tight brackets first.
            let mut ha = f64::NAN;
            for rel in [1e-6, 1e-4, 1e-2] {
                let c = x_hi * (1.0 - rel);
                if c <= a {
                    break;
                }
                let hc = c - bound(c);
                if hc <= 0.0 {
                    a = c;
                    ha = hc;
                    break;
                }
                b = c;
                hb = hc;
            }
            if ha.is_nan() {
                ha = a - bound(a);
            }
            if ha >= 0.0 {
                return a.max(lo).min(bound(a)).max(lo);
            }
            let mut side = 0i8;
            for _ in 0..200 {
                if b - a <= 1e-13 * a {
                    break;
                }
                let mut c = (a * hb - b * ha) / (hb - ha);
                if !(c > a && c < b) {
                    c = 0.5 * (a + b);
                }
                let hc = c - bound(c);
                if hc <= 0.0 {
                    a = c;
                    ha = hc;
                    if side == -1 {
                        hb *= 0.5;
                    }
                    side = -1;
                } else {
                    b = c;
                    hb = hc;
                    if side == 1 {
                        ha *= 0.5;
                    }
                    side = 1;
                }
            }
            a
        } else {
            // Printed sign: lowering S lowers the bound too; x ← bound(x) decreases
            // monotonically to the largest consistent S below x_hi.
            let mut x = bound(x_hi).min(x_hi);
            for _ in 0..500 {
                let y = bound(x).min(x);
                if x - y <= 1e-13 * x {
                    return y;
                }
                x = y;
            }
            x
        }
    }
}
