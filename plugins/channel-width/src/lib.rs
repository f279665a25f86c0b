//! # `channel-width`: the channel width W(t) at the ice-bed interface
//!
//! The paper does not say how W_max was measured; esker uses this definition (DESIGN §3):
//!
//! 1. The sediment surface height in x-bins of width `bin_width` (default: the mean grain
//!    diameter d̄, rounded so that a whole number of bins spans the box): the highest grain
//!    top, max(z + r), of the grains whose centre lies in the bin (the box floor where a
//!    bin is empty).
//! 2. The reference height z_ref is the ice wall (the wall named `ice`) when it exists,
//!    otherwise the highest grain top (the flank crest, before the wall is placed).
//! 3. A bin is open when its surface lies more than `depth_threshold` (default d̄) below
//!    z_ref. The channel is the run of open bins that starts at the +x face (the
//!    channel's symmetry plane) and extends towards −x up to the first closed bin.
//! 4. Its half-width is the x-extent of that run; W = 2 × half-width when `mirror` is on
//!    (the simulated domain is one side of a symmetric channel), otherwise the extent.
//!
//! Observables: `channel_width` (W, m), `channel_depth` (z_ref minus the lowest surface
//! in the channel, m; 0 without a channel), `channel_area` (the channel's cross-section
//! between z_ref and the sediment surface over the open bins, Σ (z_ref − surface) × bin
//! width, doubled when mirrored, m²: the measure of infill, which can fill a channel
//! from its floor long before W changes), `channel_closed` (1 when no bin is open: the
//! channel is filled in, W = 0; its last value is summary.json's closure flag). The module only observes: it adds no forces
//! and costs nothing between samples.

use esker_core::error::{ModelError, ParamError};
use esker_core::model::ObservableInfo;
use esker_core::plugin::{
    BoundaryCondition, BuildContext, ModuleInstance, ModuleKind, Plugin, PluginConfig, Registry, RegistryError,
    TypedFactory, World,
};
use serde::{Deserialize, Serialize};

/// Parameters of `channel-width`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ChannelWidthParams {
    /// Bin width along x, m (None: the mean grain diameter).
    pub bin_width: Option<f64>,
    /// How far below the ice wall a bin's surface must be to count as channel, m
    /// (None: the mean grain diameter).
    pub depth_threshold: Option<f64>,
    /// Report the full width of a channel mirrored at the +x face (W = 2 × extent).
    pub mirror: bool,
}

impl Default for ChannelWidthParams {
    fn default() -> Self {
        Self { bin_width: None, depth_threshold: None, mirror: true }
    }
}

impl PluginConfig for ChannelWidthParams {
    fn validate(&self) -> Vec<ParamError> {
        let mut e = Vec::new();
        if let Some(b) = self.bin_width {
            if !(b > 0.0 && b.is_finite()) {
                e.push(ParamError::new("bin_width", format!("bin width {b} m must be positive")));
            }
        }
        if let Some(d) = self.depth_threshold {
            if !(d >= 0.0 && d.is_finite()) {
                e.push(ParamError::new("depth_threshold", format!("depth threshold {d} m must be ≥ 0")));
            }
        }
        e
    }
    fn build(&self, _ctx: &BuildContext) -> Result<ModuleInstance, ModelError> {
        Ok(ModuleInstance::Boundary(Box::new(ChannelWidth { params: self.clone() })))
    }
}

/// The observer.
pub struct ChannelWidth {
    params: ChannelWidthParams,
}

/// Width and depth of the channel, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelMeasure {
    /// W, m.
    pub width: f64,
    /// Depth below the reference height, m.
    pub depth: f64,
    /// Cross-section area of the channel (both halves when mirrored), m².
    pub area: f64,
    /// The reference height z_ref, m.
    pub reference: f64,
    /// The bin width used, m: the one asked for, adjusted so whole bins span the box.
    pub bin_width: f64,
}

impl ChannelWidth {
    /// A measure of the world's channel with these parameters.
    pub fn measure(params: &ChannelWidthParams, world: &World) -> ChannelMeasure {
        let g = &world.grains;
        let d = &world.domain;
        if g.is_empty() {
            return ChannelMeasure { width: 0.0, depth: 0.0, area: 0.0, reference: d.lo.z, bin_width: 0.0 };
        }
        let mean_d = 2.0 * g.radius.iter().sum::<f64>() / g.len() as f64;
        let threshold = params.depth_threshold.unwrap_or(mean_d);
        let lx = d.hi.x - d.lo.x;
        // The bins tile the box exactly: the width is adjusted to a whole number of bins.
        let nbins = ((lx / params.bin_width.unwrap_or(mean_d)).round() as usize).max(1);
        let bin = lx / nbins as f64;
        let mut surface = vec![d.lo.z; nbins];
        let mut top = f64::NEG_INFINITY;
        for i in 0..g.len() {
            let x = g.position[i];
            let k = (((x.x - d.lo.x) / bin).floor().max(0.0) as usize).min(nbins - 1);
            let t = x.z + g.radius[i];
            if t > surface[k] {
                surface[k] = t;
            }
            top = top.max(t);
        }
        let reference = world.walls.find("ice").map(|k| -world.walls.walls[k].offset).unwrap_or(top);
        let mut open = 0usize;
        let mut lowest = f64::INFINITY;
        let mut half_area = 0.0;
        for k in (0..nbins).rev() {
            if surface[k] < reference - threshold {
                open += 1;
                lowest = lowest.min(surface[k]);
                half_area += (reference - surface[k]) * bin;
            } else {
                break;
            }
        }
        let extent = if open == 0 { 0.0 } else { d.hi.x - (d.lo.x + (nbins - open) as f64 * bin).max(d.lo.x) };
        let width = if params.mirror { 2.0 * extent } else { extent };
        let depth = if open == 0 { 0.0 } else { reference - lowest };
        let area = if params.mirror { 2.0 * half_area } else { half_area };
        ChannelMeasure { width, depth, area, reference, bin_width: bin }
    }
}

impl BoundaryCondition for ChannelWidth {
    fn touches_grains_each_step(&self) -> bool {
        false
    }
    fn name(&self) -> &str {
        "channel-width"
    }
    fn observables(&self) -> Vec<ObservableInfo> {
        vec![
            ObservableInfo::new("channel_width", "m", "channel width W at the ice-bed interface (see the channel-width docs)"),
            ObservableInfo::new("channel_depth", "m", "depth of the channel below the ice wall"),
            ObservableInfo::new("channel_area", "m2", "cross-section area of the channel below the ice wall (infill shrinks it)"),
            ObservableInfo::new("channel_closed", "1", "1 when the channel is filled in (W = 0), else 0"),
        ]
    }
    fn sample(&self, world: &World, out: &mut Vec<f64>) {
        let m = Self::measure(&self.params, world);
        out.push(m.width);
        out.push(m.depth);
        out.push(m.area);
        out.push(if m.width > 0.0 { 0.0 } else { 1.0 });
    }
}

/// Registers `channel-width`.
pub struct ChannelWidthPlugin;

impl Plugin for ChannelWidthPlugin {
    fn build(&self, registry: &mut Registry) -> Result<(), RegistryError> {
        registry.register(TypedFactory::<ChannelWidthParams>::new(
            "channel-width",
            ModuleKind::Boundary,
            "observes the channel width W(t) at the ice-bed interface (observables channel_width, channel_depth)",
            "bin_width: m, x-bin width (None: mean grain diameter)\n\
             depth_threshold: m, depth below the ice wall that counts as channel (None: mean diameter)\n\
             mirror: W = 2 × extent, the domain being one half of a symmetric channel (true)",
        ))
    }
}
