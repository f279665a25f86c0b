//! Messages from a plugin: the host callback a plugin pushes them through.
//!
//! The host passes a [`abi::MessageSink`] whose callback copies each (field, message)
//! pair into a host-owned list for the duration of one call, so a plugin never hands the
//! host an allocation; the messages are then joined into one text for errors.

use std::ffi::c_void;

use esker_plugin_abi as abi;

/// (field, message) pairs a plugin pushed during one call.
pub(super) type Messages = Vec<(String, String)>;

unsafe extern "C" fn push_message(ctx: *mut c_void, field: abi::StrRef, message: abi::StrRef) {
    // SAFETY: `ctx` is the `Messages` of `with_sink`, alive for the call.
    let v = &mut *(ctx as *mut Messages);
    v.push((field.to_string_lossy(), message.to_string_lossy()));
}

/// Runs `f` with a sink that collects messages; returns its result and the messages.
pub(super) fn with_sink<R>(f: impl FnOnce(*const abi::MessageSink) -> R) -> (R, Messages) {
    let mut msgs: Messages = Vec::new();
    let sink = abi::MessageSink { ctx: &mut msgs as *mut Messages as *mut c_void, push: push_message };
    let r = f(&sink);
    (r, msgs)
}

/// The messages as one text (`field: message; ...`), or a line naming the status when
/// there are none.
pub(super) fn join_messages(status: i32, msgs: &Messages) -> String {
    let mut text: Vec<String> = msgs
        .iter()
        .map(|(field, m)| if field.is_empty() { m.clone() } else { format!("{field}: {m}") })
        .collect();
    if text.is_empty() {
        text.push(format!("the plugin returned status {status} without a message"));
    }
    text.join("; ")
}
