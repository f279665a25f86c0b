//! The drift bound: how far any grain may have moved since the last neighbour build,
//! kept from each step's largest move so that the step need not read the reference
//! positions (see [`DriftBound`]).
/// An upper bound on how far any grain moved since a neighbour build, kept from each
/// step's largest move so that the step need not read the reference positions.
///
/// The neighbour list is rebuilt when some grain drifted more than half the skin from
/// its position at the build. Measuring that drift takes a pass over the positions and
/// the reference positions (24 bytes more per grain and step); instead the scene adds
/// each step's largest move to a bound, and measures the drift only when the bound
/// passes half the skin. A grain's drift is at most the sum of its moves, so while the
/// bound is below half the skin no grain has drifted that far: the test gives the same
/// answer at every step, and the list is rebuilt at the same steps as with a
/// measurement every step (tested). The bound carries margins for rounding: a relative
/// 1e-9 on each move and on the measured drift, and 32 units in the last place of the
/// box's largest coordinate per step for the rounding of the position updates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DriftBound {
    /// The neighbour build this bound is about.
    pub builds: u64,
    /// Upper bound on every grain's drift since that build, m.
    pub bound: f64,
    /// Largest grain radius, m (moves come in radii).
    max_radius: f64,
    /// Margin per step for the rounding of positions, m.
    rounding: f64,
}

impl DriftBound {
    /// A bound from a measured largest squared drift (m²) at build `builds`; None when
    /// it is not finite (then the next step measures again).
    pub fn measured(builds: u64, drift_sq: f64, radius: &[f64], domain: &crate::geometry::Domain) -> Option<Self> {
        let max_radius = radius.iter().copied().fold(0.0f64, f64::max);
        let extent = [domain.lo, domain.hi].iter().flat_map(|v| v.to_array()).fold(0.0f64, |m, c| m.max(c.abs()));
        let rounding = 32.0 * f64::EPSILON * extent;
        let bound = drift_sq.sqrt() * (1.0 + 1e-9);
        (bound.is_finite() && max_radius.is_finite() && rounding.is_finite())
            .then_some(Self { builds, bound, max_radius, rounding })
    }

    /// Adds one step's largest move, given as the squared move in radii that the grain
    /// pass returns (∞ for a non-finite move: the bound becomes ∞).
    pub fn add_step(&mut self, move_sq_radii: f64) {
        let step = move_sq_radii.sqrt() * self.max_radius * (1.0 + 1e-9) + self.rounding;
        self.bound = if step.is_nan() { f64::INFINITY } else { self.bound + step };
    }
}
