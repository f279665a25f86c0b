//! Signals: Ctrl-C, SIGTERM and SIGHUP stop the runs of this process at their next check.

/// Ctrl-C, SIGTERM (a batch scheduler's time limit) and SIGHUP (a dropped SSH session)
/// stop every run at its next check, which writes its outputs, `summary.json` and
/// `restart.esk` as the TUI's `q` does; a second signal quits at once. After SIGHUP
/// nobody is left to press a key, so the process ends once the runs have written their
/// files. A SIGHUP that was ignored when esker started (`nohup esker run ...`) stays
/// ignored. In the TUI the terminal is raw, so Ctrl-C arrives as a key, not as SIGINT.
pub fn install_signal_handlers() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    use std::io::Write;
    // SAFETY: sigaction with a null new action only reads the current disposition.
    let hup_ignored = unsafe {
        let mut old: libc::sigaction = std::mem::zeroed();
        libc::sigaction(libc::SIGHUP, std::ptr::null(), &mut old) == 0 && old.sa_sigaction == libc::SIG_IGN
    };
    let mut wanted = vec![SIGINT, SIGTERM];
    if !hup_ignored {
        wanted.push(SIGHUP);
    }
    let Ok(mut signals) = signal_hook::iterator::Signals::new(&wanted) else {
        return;
    };
    std::thread::spawn(move || {
        for (count, sig) in signals.forever().enumerate() {
            let name = match sig {
                SIGINT => "SIGINT (Ctrl-C)",
                SIGTERM => "SIGTERM",
                _ => "SIGHUP",
            };
            if count > 0 {
                std::process::exit(128 + sig);
            }
            esker_core::runner::stop_all();
            // The terminal may be gone (SIGHUP): ignore write errors.
            let _ = writeln!(
                std::io::stderr(),
                "\nesker: {name}: stopping at the next check; outputs, summary.json and restart.esk are written (send it again to quit at once)"
            );
            if sig == SIGHUP {
                while esker_core::runner::runs_active() > 0 {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                // Let a headless run report and exit as usual; end a TUI whose terminal
                // is gone (it would wait for a key).
                std::thread::sleep(std::time::Duration::from_secs(2));
                std::process::exit(128 + sig);
            }
        }
    });
}

