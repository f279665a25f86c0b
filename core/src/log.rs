//! Messages from the engine that are not errors: preparation progress ("preparing
//! `tile` ... cached at ...") and warnings (a fluid limiting Δt, a writer failing). By
//! default they go to stderr; a front end that owns the terminal (the UI) installs a
//! sink with [`set_sink`] so they do not scribble over its screen.

use std::sync::RwLock;

type Sink = Box<dyn Fn(&str) + Send + Sync>;

static SINK: RwLock<Option<Sink>> = RwLock::new(None);

/// Emits a message: to the installed sink, or to stderr.
pub fn message(msg: &str) {
    match SINK.read() {
        Ok(guard) => match guard.as_ref() {
            Some(sink) => sink(msg),
            None => eprintln!("{msg}"),
        },
        Err(_) => eprintln!("{msg}"),
    }
}

/// Installs (Some) or removes (None) the sink for [`message`].
pub fn set_sink(sink: Option<Sink>) {
    if let Ok(mut guard) = SINK.write() {
        *guard = sink;
    }
}
