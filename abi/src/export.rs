//! The `extern "C"` functions that [`declare_plugin!`](crate::declare_plugin) generates
//! for each [`ContactPlugin`], and the declarations that point to them.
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

use crate::author::{panic_message, parse_params, slice, slice_mut, ContactLaw, ContactPlugin, Context, Domain, Grains};
use crate::types::{
    ContactCall, FactoryDecl, GrainArrays, MessageSink, PluginDeclaration, StrRef, WallCall, KIND_CONTACT, STATUS_ERROR,
    STATUS_OK, STATUS_PANIC, STATUS_PARSE_ERROR,
};
use crate::version::AbiBlock;

/// Runs `f`, turning a panic into [`STATUS_PANIC`] with its message.
fn guard(sink: *const MessageSink, f: impl FnOnce() -> i32) -> i32 {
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

unsafe fn parse_checked<P: ContactPlugin>(params: StrRef, sink: *const MessageSink) -> Result<P::Params, i32> {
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

unsafe extern "C" fn ffi_default_params<P: ContactPlugin>(sink: *const MessageSink) -> i32 {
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

unsafe extern "C" fn ffi_validate<P: ContactPlugin>(params: StrRef, sink: *const MessageSink) -> i32 {
    guard(sink, || match parse_checked::<P>(params, sink) {
        Ok(_) => STATUS_OK,
        Err(status) => status,
    })
}

unsafe extern "C" fn ffi_create<P: ContactPlugin>(params: StrRef, out: *mut *mut c_void, sink: *const MessageSink) -> i32 {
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

unsafe extern "C" fn ffi_destroy<P: ContactPlugin>(instance: *mut c_void) {
    if !instance.is_null() {
        // A panic in a destructor is swallowed: there is nobody to report it to.
        let _ = catch_unwind(AssertUnwindSafe(|| drop(Box::from_raw(instance as *mut P::Law))));
    }
}

unsafe extern "C" fn ffi_max_stiffness<P: ContactPlugin>(
    instance: *const c_void,
    grains: *const GrainArrays,
    out: *mut f64,
    sink: *const MessageSink,
) -> i32 {
    guard(sink, || {
        let law = &*(instance as *const P::Law);
        let g = Grains::from_raw(&*grains);
        *out = law.max_stiffness(&g);
        STATUS_OK
    })
}

unsafe extern "C" fn ffi_pair_forces<P: ContactPlugin>(
    instance: *const c_void,
    call: *const ContactCall,
    sink: *const MessageSink,
) -> i32 {
    guard(sink, || {
        let law = &*(instance as *const P::Law);
        let c = &*call;
        let ctx = Context { grains: Grains::from_raw(&c.grains), domain: Domain::from_c(&c.domain), dt: c.dt };
        let pairs = slice(c.pairs, c.count);
        let history = slice_mut(c.history, c.count);
        let out = slice_mut(c.out, c.count);
        law.pair_forces(&ctx, pairs, history, out);
        STATUS_OK
    })
}

unsafe extern "C" fn ffi_wall_forces<P: ContactPlugin>(
    instance: *const c_void,
    call: *const WallCall,
    sink: *const MessageSink,
) -> i32 {
    guard(sink, || {
        let law = &*(instance as *const P::Law);
        let c = &*call;
        let ctx = Context { grains: Grains::from_raw(&c.grains), domain: Domain::from_c(&c.domain), dt: c.dt };
        let contacts = slice_mut(c.contacts, c.count);
        law.wall_forces(&ctx, contacts);
        STATUS_OK
    })
}

/// The declaration of a [`ContactPlugin`] (used by [`declare_plugin!`](crate::declare_plugin)).
pub const fn contact_factory<P: ContactPlugin>() -> FactoryDecl {
    FactoryDecl {
        name: StrRef::from_static(P::NAME),
        kind: KIND_CONTACT,
        summary: StrRef::from_static(P::SUMMARY),
        parameter_docs: StrRef::from_static(P::PARAMETER_DOCS),
        default_params: ffi_default_params::<P>,
        validate: ffi_validate::<P>,
        create: ffi_create::<P>,
        destroy: ffi_destroy::<P>,
        max_stiffness: ffi_max_stiffness::<P>,
        pair_forces: ffi_pair_forces::<P>,
        wall_forces: ffi_wall_forces::<P>,
    }
}

/// A plugin declaration over static factories (used by [`declare_plugin!`](crate::declare_plugin)).
pub const fn declaration(name: &'static str, version: &'static str, factories: &'static [FactoryDecl]) -> PluginDeclaration {
    PluginDeclaration {
        abi: AbiBlock::CURRENT,
        name: StrRef::from_static(name),
        version: StrRef::from_static(version),
        factory_count: factories.len(),
        factories: factories.as_ptr(),
    }
}
