//! The `extern "C"` functions that [`declare_plugin!`](crate::declare_plugin) generates
//! for each [`ContactPlugin`] (ABI version 2), and the declarations that point to them;
//! the parameter functions here serve version 1 too (see [`crate::v1`]).
//!
//! Each function turns the raw call into safe views (see `author`), calls the plugin's
//! code and returns a status code. Every call runs under a guard that catches panics and
//! reports them through the host's [`MessageSink`] as [`STATUS_PANIC`] with the panic's
//! message, so a panicking plugin stops the run with its message instead of aborting
//! esker; parameters are parsed (a failure is [`STATUS_PARSE_ERROR`]) and validated
//! ([`STATUS_ERROR`] with one message per problem) before anything is built. A law
//! instance is a `Box` the plugin allocates in `create` and frees in `destroy`; the host
//! only passes the pointer back.

use std::ffi::c_void;
use std::panic::{catch_unwind, AssertUnwindSafe};

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::author::{cols_mut, panic_message, parse_params, slice, slice_mut, ContactLaw, ContactPlugin, Context, Domain, GrainColumns, PairBlock};
use crate::types::{
    CreateFn, DefaultParamsFn, DestroyFn, MessageSink, StrRef, ValidateFn, KIND_CONTACT, STATUS_ERROR, STATUS_OK,
    STATUS_PANIC, STATUS_PARSE_ERROR,
};
use crate::v2types::{FactoryDeclV2, GrainColumnsC, PairBlockC, PluginDeclarationV2, WallCallV2};
use crate::version::BLOCK_V2;

/// What the parameter functions need of a plugin, whatever its ABI version.
pub(crate) trait Factory: 'static {
    type Params: Serialize + DeserializeOwned + Default;
    type Law: Send + Sync + 'static;
    fn validate(p: &Self::Params) -> Vec<(String, String)>;
    fn build(p: &Self::Params) -> Result<Self::Law, String>;
}

/// [`Factory`] of a version-2 plugin.
pub(crate) struct V2<P>(std::marker::PhantomData<P>);

impl<P: ContactPlugin> Factory for V2<P> {
    type Params = P::Params;
    type Law = P::Law;
    fn validate(p: &P::Params) -> Vec<(String, String)> {
        P::validate(p)
    }
    fn build(p: &P::Params) -> Result<P::Law, String> {
        P::build(p)
    }
}

/// The functions every version shares: default parameters, validate, create, destroy.
pub(crate) const fn factory_fns<F: Factory>() -> (DefaultParamsFn, ValidateFn, CreateFn, DestroyFn) {
    (ffi_default_params::<F>, ffi_validate::<F>, ffi_create::<F>, ffi_destroy::<F>)
}

/// Runs `f`, turning a panic into [`STATUS_PANIC`] with its message.
pub(crate) fn guard(sink: *const MessageSink, f: impl FnOnce() -> i32) -> i32 {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(status) => status,
        Err(payload) => {
            let msg = format!("the plugin panicked: {}", panic_message(&*payload));
            // SAFETY: the sink comes from the host. Pushing must not unwind: the host's
            // callback only copies.
            let _ = catch_unwind(AssertUnwindSafe(|| unsafe { MessageSink::send(sink, "", &msg) }));
            STATUS_PANIC
        }
    }
}

unsafe fn parse_checked<P: Factory>(params: StrRef, sink: *const MessageSink) -> Result<P::Params, i32> {
    let text = match std::str::from_utf8(params.as_bytes()) {
        Ok(t) => t,
        Err(e) => {
            MessageSink::send(sink, "", &format!("parameters are not UTF-8: {e}"));
            return Err(STATUS_PARSE_ERROR);
        }
    };
    let p: P::Params = match parse_params(text) {
        Ok(p) => p,
        Err(e) => {
            MessageSink::send(sink, "", &e);
            return Err(STATUS_PARSE_ERROR);
        }
    };
    let problems = P::validate(&p);
    if !problems.is_empty() {
        for (field, message) in &problems {
            MessageSink::send(sink, field, message);
        }
        return Err(STATUS_ERROR);
    }
    Ok(p)
}

unsafe extern "C" fn ffi_default_params<P: Factory>(sink: *const MessageSink) -> i32 {
    guard(sink, || {
        let pretty = ron::ser::PrettyConfig::default().struct_names(false);
        match ron::ser::to_string_pretty(&P::Params::default(), pretty) {
            Ok(text) => {
                MessageSink::send(sink, "", &text);
                STATUS_OK
            }
            Err(e) => {
                MessageSink::send(sink, "", &format!("cannot print the default parameters: {e}"));
                STATUS_ERROR
            }
        }
    })
}

unsafe extern "C" fn ffi_validate<P: Factory>(params: StrRef, sink: *const MessageSink) -> i32 {
    guard(sink, || match parse_checked::<P>(params, sink) {
        Ok(_) => STATUS_OK,
        Err(status) => status,
    })
}

unsafe extern "C" fn ffi_create<P: Factory>(params: StrRef, out: *mut *mut c_void, sink: *const MessageSink) -> i32 {
    guard(sink, || {
        let p = match parse_checked::<P>(params, sink) {
            Ok(p) => p,
            Err(status) => return status,
        };
        match P::build(&p) {
            Ok(law) => {
                let boxed: Box<P::Law> = Box::new(law);
                *out = Box::into_raw(boxed) as *mut c_void;
                STATUS_OK
            }
            Err(e) => {
                MessageSink::send(sink, "", &e);
                STATUS_ERROR
            }
        }
    })
}

unsafe extern "C" fn ffi_destroy<P: Factory>(instance: *mut c_void) {
    if !instance.is_null() {
        // A panic in a destructor is swallowed: there is nobody to report it to.
        let _ = catch_unwind(AssertUnwindSafe(|| drop(Box::from_raw(instance as *mut P::Law))));
    }
}

unsafe extern "C" fn ffi_max_stiffness<P: ContactPlugin>(
    instance: *const c_void,
    grains: *const GrainColumnsC,
    out: *mut f64,
    sink: *const MessageSink,
) -> i32 {
    guard(sink, || {
        // SAFETY: the host passes an instance made by `create` and valid grain columns.
        unsafe {
            let law = &*(instance as *const P::Law);
            let g = GrainColumns::from_raw(&*grains);
            *out = law.max_stiffness(&g);
        }
        STATUS_OK
    })
}

unsafe extern "C" fn ffi_pair_block<P: ContactPlugin>(
    instance: *const c_void,
    block: *const PairBlockC,
    top: *mut f64,
    sink: *const MessageSink,
) -> i32 {
    guard(sink, || {
        // SAFETY: the host's block covers `count` pairs in distinct arrays it owns (the
        // diagnostics only when `diagnostics` is 1), borrowed for the call.
        unsafe {
            let law = &*(instance as *const P::Law);
            let c = &*block;
            let n = c.count;
            let ctx = Context { grains: GrainColumns::from_raw(&c.grains), domain: Domain::from_c(&c.domain), dt: c.dt };
            let diag = c.diagnostics != 0;
            let mut b = PairBlock {
                i: slice(c.i, n),
                j: slice(c.j, n),
                history: cols_mut(&c.history, n),
                force: cols_mut(&c.force, n),
                torque_i: cols_mut(&c.torque_i, n),
                torque_j: cols_mut(&c.torque_j, n),
                normal_force: if diag { slice_mut(c.normal_force, n) } else { &mut [] },
                overlap: if diag { slice_mut(c.overlap, n) } else { &mut [] },
            };
            *top = law.pair_block(&ctx, &mut b);
        }
        STATUS_OK
    })
}

unsafe extern "C" fn ffi_wall_forces<P: ContactPlugin>(
    instance: *const c_void,
    call: *const WallCallV2,
    sink: *const MessageSink,
) -> i32 {
    guard(sink, || {
        // SAFETY: as in `ffi_pair_block`.
        unsafe {
            let law = &*(instance as *const P::Law);
            let c = &*call;
            let ctx = Context { grains: GrainColumns::from_raw(&c.grains), domain: Domain::from_c(&c.domain), dt: c.dt };
            let contacts = slice_mut(c.contacts, c.count);
            law.wall_forces(&ctx, contacts);
        }
        STATUS_OK
    })
}

/// The version-2 declaration of a [`ContactPlugin`] (used by
/// [`declare_plugin!`](crate::declare_plugin)).
pub const fn contact_factory<P: ContactPlugin>() -> FactoryDeclV2 {
    let f = factory_fns::<V2<P>>();
    FactoryDeclV2 {
        name: StrRef::from_static(P::NAME),
        kind: KIND_CONTACT,
        summary: StrRef::from_static(P::SUMMARY),
        parameter_docs: StrRef::from_static(P::PARAMETER_DOCS),
        default_params: f.0,
        validate: f.1,
        create: f.2,
        destroy: f.3,
        max_stiffness: ffi_max_stiffness::<P>,
        pair_block: ffi_pair_block::<P>,
        wall_forces: ffi_wall_forces::<P>,
    }
}

/// A version-2 plugin declaration over static factories (used by
/// [`declare_plugin!`](crate::declare_plugin)).
pub const fn declaration(name: &'static str, version: &'static str, factories: &'static [FactoryDeclV2]) -> PluginDeclarationV2 {
    PluginDeclarationV2 {
        abi: BLOCK_V2,
        name: StrRef::from_static(name),
        version: StrRef::from_static(version),
        factory_count: factories.len(),
        factories: factories.as_ptr(),
    }
}
