//! Eq 6 and the direction of the water: the discharge, the faces and the flow order.
//!
//! Q_i = Q_{i−1} + (ṁ_{i−1} + ṁ_i) Δs/2 from the head discharge (trapezoid; exact for a
//! linear ṁ). Each face of the control volumes gets its discharge and, from the sign of
//! the water flow, the node upstream of it: the bedload flux through a face is formed
//! from upstream only ([`Face`]: the node flux extrapolated to second order,
//! F = max(0, 3/2 f_up − 1/2 f_upup), first order next to a divide, a fixed value where
//! no node is upstream). Because every face depends on upstream nodes only, the nodes can
//! be ordered so that each comes after the nodes it receives sediment from
//! ([`flow_order`]), and the implicit Exner system is solved by one sweep in that order
//! (see `exner`).
//!
//! Under a time-varying melt input ([`ChannelSolver::forcing_varies`]) ṁ, Q, the faces and
//! the order are rebuilt for the time of the end of each step (backward Euler).

use crate::params::FluxScheme;

use super::ChannelSolver;


/// Eq 6 by the trapezoid rule: Q_0 = `head`, Q_i = Q_{i−1} + (ṁ_{i−1} + ṁ_i) Δs/2.
pub(super) fn fill_discharge(q: &mut [f64], melt: &[f64], head: f64, ds: f64) {
    q[0] = head;
    for i in 1..q.len() {
        q[i] = q[i - 1] + 0.5 * (melt[i - 1] + melt[i]) * ds;
    }
}

/// "No node" in [`Face`].
pub(super) const NONE: u32 = u32::MAX;

/// One face of the control volumes: its water discharge and how its bedload flux is
/// formed, F = max(0, c1 Q_s(q, S_up) − (c1 − 1) Q_s(q2, S_upup)) (Eq 2 at the nodes,
/// extrapolated from upstream), or `fixed` where no node is upstream (the head inflow,
/// nothing at a stagnant face or at the terminus under reversed flow).
#[derive(Debug, Clone, Copy)]
pub(super) struct Face {
    /// Water discharge through the face, m³/s (+ downstream).
    pub(super) discharge: f64,
    /// The node upstream of the face ([`NONE`]: none).
    pub(super) up: u32,
    /// The node upstream of `up` ([`NONE`]: first order).
    pub(super) upup: u32,
    /// |Q| used with S_up, m³/s.
    pub(super) q: f64,
    /// |Q| used with S_upup, m³/s.
    pub(super) q2: f64,
    /// Extrapolation weight (3/2 second order, 1 first order).
    pub(super) c1: f64,
    /// Flux where no node is upstream, m³/s.
    pub(super) fixed: f64,
}

impl Face {
    fn stagnant(discharge: f64, fixed: f64) -> Self {
        Face { discharge, up: NONE, upup: NONE, q: 0.0, q2: 0.0, c1: 1.0, fixed }
    }
    fn first(discharge: f64, up: usize, q: f64) -> Self {
        Face { discharge, up: up as u32, upup: NONE, q: q.abs(), q2: 0.0, c1: 1.0, fixed: 0.0 }
    }
}

/// The faces for nodal discharges `q` (n nodes → n + 1 faces): head face, n − 1 interior
/// faces (discharge ½(Q_{k−1} + Q_k)), terminus face.
pub(super) fn build_faces(q: &[f64], scheme: FluxScheme, head_sediment_flux: f64) -> Vec<Face> {
    let n = q.len();
    let mut faces = Vec::with_capacity(n + 1);
    faces.push(if q[0] < 0.0 { Face::first(q[0], 0, q[0]) } else { Face::stagnant(q[0], if q[0] > 0.0 { head_sediment_flux } else { 0.0 }) });
    for k in 1..n {
        let d = 0.5 * (q[k - 1] + q[k]);
        if d == 0.0 {
            faces.push(Face::stagnant(d, 0.0));
            continue;
        }
        // Upstream node u, the face on u's far side (index), and the node beyond it.
        let (u, far_face, beyond) = if d > 0.0 { (k - 1, k - 1, (k >= 2).then(|| k - 2)) } else { (k, k + 1, (k + 1 < n).then_some(k + 1)) };
        let far = if far_face == k - 1 {
            if far_face == 0 { q[0] } else { 0.5 * (q[far_face - 1] + q[far_face]) }
        } else if far_face == n {
            q[n - 1]
        } else {
            0.5 * (q[far_face - 1] + q[far_face])
        };
        // Does the far face flow into u (same direction), away from u (u is a divide), or not at all?
        let into_u = far * d > 0.0;
        let away = far * d < 0.0;
        let face = match scheme {
            FluxScheme::FirstOrderFace => Face::first(d, u, d),
            FluxScheme::SecondOrderUpwind if away => Face::first(d, u, d),
            FluxScheme::SecondOrderUpwind => match beyond {
                Some(b) if into_u => Face { discharge: d, up: u as u32, upup: b as u32, q: q[u].abs(), q2: q[b].abs(), c1: 1.5, fixed: 0.0 },
                _ => Face::first(d, u, q[u]),
            },
        };
        faces.push(face);
    }
    faces.push(if q[n - 1] > 0.0 { Face::first(q[n - 1], n - 1, q[n - 1]) } else { Face::stagnant(q[n - 1], 0.0) });
    faces
}

/// An order of the nodes in which every node comes after the nodes it receives sediment
/// from (faces carry sediment in the direction of the water).
pub(super) fn flow_order(faces: &[Face]) -> Vec<u32> {
    let n = faces.len() - 1;
    // Fast path: all interior faces flow downstream (or not at all).
    if faces[1..n].iter().all(|f| f.discharge >= 0.0) {
        return (0..n as u32).collect();
    }
    if faces[1..n].iter().all(|f| f.discharge <= 0.0) {
        return (0..n as u32).rev().collect();
    }
    // Kahn's algorithm; each node depends on at most its two neighbours.
    let mut indeg = vec![0u8; n];
    for i in 0..n {
        if i > 0 && faces[i].discharge > 0.0 {
            indeg[i] += 1;
        }
        if i + 1 < n && faces[i + 1].discharge < 0.0 {
            indeg[i] += 1;
        }
    }
    let mut ready: Vec<usize> = (0..n).filter(|&i| indeg[i] == 0).collect();
    let mut order = Vec::with_capacity(n);
    while let Some(i) = ready.pop() {
        order.push(i as u32);
        // i feeds i+1 if face i+1 flows downstream, i−1 if face i flows upstream.
        if i + 1 < n && faces[i + 1].discharge > 0.0 {
            indeg[i + 1] -= 1;
            if indeg[i + 1] == 0 {
                ready.push(i + 1);
            }
        }
        if i > 0 && faces[i].discharge < 0.0 {
            indeg[i - 1] -= 1;
            if indeg[i - 1] == 0 {
                ready.push(i - 1);
            }
        }
    }
    debug_assert_eq!(order.len(), n, "flow graph along a line has no cycles");
    order
}

impl ChannelSolver {
    /// Whether the melt input changes in time.
    pub fn forcing_varies(&self) -> bool {
        self.schedule.is_some()
    }

    /// Sets ṁ, Q (Eq 6) and the faces to the forcing at time t (s); nothing for a constant
    /// forcing.
    pub(super) fn set_forcing_time(&mut self, t: f64) {
        let Some(sched) = &self.schedule else { return };
        let f = sched.factor(t);
        let q0 = sched.head_discharge(self.head_discharge, t);
        match &sched.field {
            Some(field) => {
                field.sample(&self.s, t, &mut self.melt);
                for m in self.melt.iter_mut() {
                    *m *= f;
                }
            }
            None => {
                for (m, &m0) in self.melt.iter_mut().zip(&self.melt_shape) {
                    *m = m0 * f;
                }
            }
        }
        fill_discharge(&mut self.discharge, &self.melt, q0, self.ds);
        self.faces = build_faces(&self.discharge, self.flux_scheme, self.head_sediment_flux);
        self.order = flow_order(&self.faces);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flow_order_respects_dependencies() {
        // Divide at node 2 and confluence at node 5.
        let q = [1.0, -1.0, -2.0, 1.0, 2.0, 3.0, -1.0, -2.0, -1.0];
        let faces: Vec<Face> = q.iter().map(|&d| Face::stagnant(d, 0.0)).collect();
        let order = flow_order(&faces);
        let n = faces.len() - 1;
        assert_eq!(order.len(), n);
        let pos: Vec<usize> = {
            let mut p = vec![0; n];
            for (k, &i) in order.iter().enumerate() {
                p[i as usize] = k;
            }
            p
        };
        for i in 0..n {
            if i > 0 && faces[i].discharge > 0.0 {
                assert!(pos[i - 1] < pos[i]);
            }
            if i + 1 < n && faces[i + 1].discharge < 0.0 {
                assert!(pos[i + 1] < pos[i]);
            }
        }
    }
}
