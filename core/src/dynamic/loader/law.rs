//! The plugin's law as a core contact law.
//!
//! [`DynamicContactLaw`] holds the plugin's instance (made by `create`, freed by
//! `destroy` when the law is dropped) and implements the core's
//! [`ContactLaw`](crate::plugin::ContactLaw) with one call into the plugin per block. A
//! library of ABI version 2 gets the core's arrays as they are: the block's pair
//! indices, springs and result slots and the kernel's grain columns, as pointers
//! ([`abi::PairBlockC`]), and returns the block's largest overlap fraction itself. A
//! library of version 1 goes through the adapter: each call turns the core's arrays into
//! the ABI's records (see `adapter`), makes the call and copies the results back, as
//! before version 2 existed. The first failure (an error status or a caught panic) is
//! recorded with its messages; from then on every call writes zeros, and the runner
//! stops the run with the message
//! ([`ContactLaw::failure`](crate::plugin::ContactLaw::failure)), keeping the outputs
//! written so far.

use std::ffi::c_void;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, RwLock};

use esker_plugin_abi as abi;
use glam::DVec3;

use crate::grains::GrainSet;
use crate::plugin::{ContactLaw, GrainArrays, PairBlock, PairContext, WallContact, WallContext};

use super::adapter::{columns, domain_c, grain_arrays, guard_or_copy, AbiMirror, OwnedColumns, WALL_LAYOUT_MATCHES};
use super::factory::{Decl, FactoryCore};
use super::messages::{join_messages, with_sink, Messages};

/// A contact law in a plugin library.
pub struct DynamicContactLaw {
    pub(super) factory: Arc<FactoryCore>,
    pub(super) instance: *mut c_void,
    pub(super) failed: AtomicBool,
    pub(super) error: Mutex<Option<String>>,
    /// The grain state as records, for a library of ABI version 1 (empty for version 2).
    pub(super) mirror: RwLock<AbiMirror>,
}

// SAFETY: the plugin's law is `Send + Sync` (a bound of the ABI crate's `ContactLaw`);
// the instance pointer is only passed back to the plugin.
unsafe impl Send for DynamicContactLaw {}
unsafe impl Sync for DynamicContactLaw {}

impl Drop for DynamicContactLaw {
    fn drop(&mut self) {
        // SAFETY: made by this factory's `create`, freed once, by the plugin's allocator.
        unsafe { (self.factory.decl.destroy())(self.instance) }
    }
}

impl DynamicContactLaw {
    fn record(&self, status: i32, msgs: &Messages) {
        let mut slot = self.error.lock().unwrap_or_else(|e| e.into_inner());
        if slot.is_none() {
            *slot = Some(join_messages(status, msgs));
        }
        self.failed.store(true, Ordering::Release);
    }

    /// A block through ABI version 2: the core's arrays as they are.
    fn pair_block_v2(&self, d: &abi::FactoryDeclV2, ctx: &PairContext<'_>, b: &mut PairBlock<'_>) -> f64 {
        let n = b.len();
        let g = &ctx.grains;
        let ng = g.len();
        let diag = b.diagnostics();
        let consistent = b.j.len() == n
            && b.history.iter().all(|s| s.len() == n)
            && b.result.all_len(n)
            && (!diag || (b.normal_force.len() == n && b.overlap.len() == n))
            && g.position.iter().chain(&g.velocity).chain(&g.angular_velocity).all(|s| s.len() == ng)
            && g.mass.len() == ng;
        if !consistent {
            let msg = format!("esker passed a pair block of inconsistent lengths ({n} pairs, {ng} grains)");
            self.record(abi::STATUS_ERROR, &vec![(String::new(), msg)]);
            return 0.0;
        }
        let cols_mut =
            |s: &mut [&mut [f64]; 3]| abi::ColumnsMutC { x: s[0].as_mut_ptr(), y: s[1].as_mut_ptr(), z: s[2].as_mut_ptr() };
        let block = abi::PairBlockC {
            grains: columns(g),
            domain: domain_c(ctx.domain),
            dt: ctx.dt,
            count: n,
            i: b.i.as_ptr(),
            j: b.j.as_ptr(),
            history: cols_mut(&mut b.history),
            force: cols_mut(&mut b.result.force),
            torque_i: cols_mut(&mut b.result.torque_i),
            torque_j: cols_mut(&mut b.result.torque_j),
            diagnostics: diag as u32,
            normal_force: if diag { b.normal_force.as_mut_ptr() } else { std::ptr::null_mut() },
            overlap: if diag { b.overlap.as_mut_ptr() } else { std::ptr::null_mut() },
        };
        let mut top = 0.0f64;
        // SAFETY: every pointer of `block` covers `count` (pairs) or `grains.count`
        // (grains) elements of distinct host buffers borrowed for the call (lengths
        // checked above); the plugin writes only the springs, the results and the
        // diagnostics.
        let (status, msgs) = with_sink(|sink| unsafe { (d.pair_block)(self.instance, &block, &mut top, sink) });
        if status != abi::STATUS_OK {
            self.record(status, &msgs);
            return 0.0;
        }
        top
    }

    /// A block through ABI version 1: records in, records out (the adapter).
    fn pair_block_v1(&self, d: &abi::FactoryDecl, ctx: &PairContext<'_>, b: &mut PairBlock<'_>) -> f64 {
        let n = b.len();
        let guard = self.mirror.read().unwrap_or_else(|e| e.into_inner());
        let mut local = None;
        let mirror = guard_or_copy(&guard, &ctx.grains, &mut local);
        let pairs: Vec<abi::PairC> = b.i.iter().zip(b.j).map(|(&i, &j)| abi::PairC { i, j }).collect();
        let mut history: Vec<DVec3> = (0..n).map(|k| DVec3::new(b.history[0][k], b.history[1][k], b.history[2][k])).collect();
        let mut out = vec![abi::PairForceC::default(); n];
        let call = abi::ContactCall {
            grains: mirror.arrays(),
            domain: domain_c(ctx.domain),
            dt: ctx.dt,
            count: n,
            pairs: pairs.as_ptr(),
            history: history.as_mut_ptr(),
            out: out.as_mut_ptr(),
        };
        // SAFETY: the call's pointers cover `count` elements of host buffers borrowed for
        // the call; the plugin writes only `history` and `out`.
        let (status, msgs) = with_sink(|sink| unsafe { (d.pair_forces)(self.instance, &call, sink) });
        if status != abi::STATUS_OK {
            self.record(status, &msgs);
            return 0.0;
        }
        let diag = b.diagnostics();
        let mut top = 0.0f64;
        for (k, (o, h)) in out.iter().zip(&history).enumerate() {
            for a in 0..3 {
                b.history[a][k] = h[a];
            }
            b.result.set(
                k,
                crate::plugin::PairResult {
                    force: o.force.to_array(),
                    torque_i: o.torque_i.to_array(),
                    torque_j: o.torque_j.to_array(),
                },
            );
            if diag {
                b.normal_force[k] = o.normal_force;
                b.overlap[k] = o.overlap;
            }
            let (ri, rj) = (mirror.radius[b.i[k] as usize], mirror.radius[b.j[k] as usize]);
            let rel = o.overlap * (1.0 / ri.min(rj));
            top = top.max(if rel > 0.0 { rel } else { 0.0 });
        }
        top
    }
}

impl ContactLaw for DynamicContactLaw {
    fn name(&self) -> &str {
        &self.factory.name
    }

    fn max_stiffness(&self, grains: &GrainSet) -> f64 {
        let mut k = f64::NAN;
        let (status, msgs) = match &self.factory.decl {
            Decl::V1(d) => {
                let arrays = grain_arrays(grains);
                // SAFETY: the arrays cover the grain set, borrowed for the call.
                with_sink(|sink| unsafe { (d.max_stiffness)(self.instance, &arrays, &mut k, sink) })
            }
            Decl::V2(d) => {
                // Called outside a step, on the grain set's records: one column copy.
                let owned = OwnedColumns::from_set(grains);
                let cols = owned.columns();
                // SAFETY: the columns cover the grain set, borrowed for the call.
                with_sink(|sink| unsafe { (d.max_stiffness)(self.instance, &cols, &mut k, sink) })
            }
        };
        if status != abi::STATUS_OK {
            self.record(status, &msgs);
            return f64::NAN;
        }
        k
    }

    fn begin_step(&self, grains: &GrainArrays<'_>) {
        // Only ABI version 1 reads the grain state as records.
        if matches!(self.factory.decl, Decl::V1(_)) {
            self.mirror.write().unwrap_or_else(|e| e.into_inner()).fill(grains);
        }
    }

    fn pair_block(&self, ctx: &PairContext<'_>, b: &mut PairBlock<'_>) -> f64 {
        let zero = |b: &mut PairBlock<'_>| {
            b.result.fill_zero();
            b.normal_force.fill(0.0);
            b.overlap.fill(0.0);
        };
        if self.failed.load(Ordering::Acquire) || b.is_empty() {
            zero(b);
            return 0.0;
        }
        let top = match &self.factory.decl {
            Decl::V1(d) => self.pair_block_v1(d, ctx, b),
            Decl::V2(d) => self.pair_block_v2(d, ctx, b),
        };
        if self.failed.load(Ordering::Acquire) {
            zero(b);
            return 0.0;
        }
        top
    }

    fn wall_forces(&self, ctx: &WallContext<'_>, contacts: &mut [WallContact]) {
        if self.failed.load(Ordering::Acquire) || contacts.is_empty() {
            return;
        }
        let domain = domain_c(ctx.domain);
        let mut converted: Vec<abi::WallContactC> = Vec::new();
        let ptr = if WALL_LAYOUT_MATCHES {
            contacts.as_mut_ptr() as *mut abi::WallContactC
        } else {
            converted = contacts
                .iter()
                .map(|c| abi::WallContactC {
                    grain: c.grain,
                    wall: c.wall,
                    overlap: c.overlap,
                    approach_speed: c.approach_speed,
                    force: c.force,
                })
                .collect();
            converted.as_mut_ptr()
        };
        let count = contacts.len();
        let (status, msgs) = match &self.factory.decl {
            Decl::V1(d) => {
                let guard = self.mirror.read().unwrap_or_else(|e| e.into_inner());
                let mut local = None;
                let mirror = guard_or_copy(&guard, &ctx.grains, &mut local);
                let call = abi::WallCall { grains: mirror.arrays(), domain, dt: ctx.dt, count, contacts: ptr };
                // SAFETY: the call's pointers cover host buffers borrowed for the call; the
                // plugin writes only the contacts' `force`.
                with_sink(|sink| unsafe { (d.wall_forces)(self.instance, &call, sink) })
            }
            Decl::V2(d) => {
                let call = abi::WallCallV2 { grains: columns(&ctx.grains), domain, dt: ctx.dt, count, contacts: ptr };
                // SAFETY: as above.
                with_sink(|sink| unsafe { (d.wall_forces)(self.instance, &call, sink) })
            }
        };
        if status != abi::STATUS_OK {
            self.record(status, &msgs);
        }
        if !WALL_LAYOUT_MATCHES {
            for (dst, src) in contacts.iter_mut().zip(&converted) {
                dst.force = src.force;
            }
        }
    }

    fn failure(&self) -> Option<String> {
        if self.failed.load(Ordering::Acquire) {
            self.error.lock().unwrap_or_else(|e| e.into_inner()).clone()
        } else {
            None
        }
    }
}
