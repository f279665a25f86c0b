//! Where the deposit and the Eq 12 force read grain positions and velocities from: the
//! view's `Vec<DVec3>` ([`PackedPoints`]) or the kernel's arrays, one per component
//! ([`SplitPoints`], [`esker_core::plugin::GrainMotion`]), without a copy between them.
//! Both give the same values, so the same bits either way.

use glam::DVec3;

/// Read access to a sequence of points (m or m/s), by index and four at a time along one
/// axis.
pub(crate) trait Points: Copy + Send + Sync {
    /// The number of points.
    fn len(&self) -> usize;
    /// Point `k`.
    fn at(&self, k: usize) -> DVec3;
    /// Component `axis` of points `k..k + 4`.
    fn four(&self, k: usize, axis: usize) -> [f64; 4];
    /// The points from `start` on.
    fn from(self, start: usize) -> Self;
}

/// Points as one `DVec3` each (the view's layout).
#[derive(Clone, Copy)]
pub(crate) struct PackedPoints<'a>(pub &'a [DVec3]);

/// Points as one array per component (the kernel's layout), all of one length.
#[derive(Clone, Copy)]
pub(crate) struct SplitPoints<'a>(pub [&'a [f64]; 3]);

impl Points for PackedPoints<'_> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.0.len()
    }
    #[inline(always)]
    fn at(&self, k: usize) -> DVec3 {
        self.0[k]
    }
    #[inline(always)]
    fn four(&self, k: usize, axis: usize) -> [f64; 4] {
        let p = &self.0[k..k + 4];
        [p[0][axis], p[1][axis], p[2][axis], p[3][axis]]
    }
    #[inline(always)]
    fn from(self, start: usize) -> Self {
        Self(&self.0[start..])
    }
}

impl Points for SplitPoints<'_> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.0[0].len()
    }
    #[inline(always)]
    fn at(&self, k: usize) -> DVec3 {
        DVec3::new(self.0[0][k], self.0[1][k], self.0[2][k])
    }
    #[inline(always)]
    fn four(&self, k: usize, axis: usize) -> [f64; 4] {
        let s = &self.0[axis][k..k + 4];
        [s[0], s[1], s[2], s[3]]
    }
    #[inline(always)]
    fn from(self, start: usize) -> Self {
        Self(self.0.map(|c| &c[start..]))
    }
}
