//! Smoke test of the real terminal UI: drives the `esker` binary inside a detached tmux
//! session at 80×24 (send-keys, capture-pane) on a tiny scene. It starts, shows both
//! plots, pauses, resumes, stops (outputs and restart.esk written) and quits with the
//! terminal restored (alternate screen left, echo and canonical mode back on).
//!
//! Needs tmux (`apt-get install -y tmux`). Without it each test writes "skipped: tmux not
//! found" to the terminal (past the harness's output capture, so it shows on a passing run)
//! and passes, except under CI (`CI=true`, which `.ci/run` sets), where a missing tmux
//! fails it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

struct Tmux {
    socket: String,
}

impl Tmux {
    fn cmd(&self, args: &[&str]) -> std::process::Output {
        Command::new("tmux").arg("-L").arg(&self.socket).args(args).output().expect("tmux runs")
    }

    fn capture(&self) -> String {
        String::from_utf8_lossy(&self.cmd(&["capture-pane", "-p", "-t", "smoke"]).stdout).into_owned()
    }

    fn keys(&self, keys: &str) {
        let o = self.cmd(&["send-keys", "-t", "smoke", keys]);
        assert!(o.status.success(), "send-keys {keys}: {}", String::from_utf8_lossy(&o.stderr));
    }

    /// Waits until the pane satisfies `pred`; panics with the pane on timeout.
    fn wait_for(&self, what: &str, timeout: Duration, pred: impl Fn(&str) -> bool) -> String {
        let start = Instant::now();
        loop {
            let pane = self.capture();
            if pred(&pane) {
                return pane;
            }
            if start.elapsed() > timeout {
                panic!("timed out after {timeout:?} waiting for {what}; the pane shows:\n{pane}");
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        // Our own server on a private socket: ends only what this test started.
        let _ = self.cmd(&["kill-server"]);
    }
}

fn tmux_available() -> bool {
    Command::new("tmux").arg("-V").output().is_ok_and(|o| o.status.success())
}

/// Whether the test can run: true with tmux; without it, a panic under CI, elsewhere a
/// visible skip notice and false.
fn tmux_or_skip(test: &str) -> bool {
    if tmux_available() {
        return true;
    }
    if std::env::var("CI").is_ok_and(|v| v == "true" || v == "1") {
        panic!("tmux is not installed, and CI=true: install it (`apt-get install -y tmux`) so the terminal UI is tested");
    }
    // Written to the stream itself, not through eprintln!, which the harness captures
    // and shows only for a failing test.
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "{test}: skipped: tmux not found (apt-get install -y tmux)");
    false
}

/// The status line's simulation time, `t 0.123/…`.
fn sim_time(pane: &str) -> Option<String> {
    pane.lines().find_map(|l| l.strip_prefix("t ").map(|r| r.split('/').next().unwrap_or("").to_string()))
}

fn shell_quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', r"'\''"))
}

#[test]
fn tui_runs_pauses_resumes_and_quits_in_tmux() {
    if !tmux_or_skip("terminal UI smoke test") {
        return;
    }
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_esker"));
    let scene = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/tiny-box.ron");
    let dir = std::env::temp_dir().join(format!("esker-tmux-smoke-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let out = dir.join("out");
    // A long settle stage, so the run is still going when we pause and stop it.
    let script = format!(
        "{} tui {} --out {} --threads 1 --set 'stages[0].duration=60'; echo ESKER_EXIT=$?; echo MODES $(stty -a | tr ' ;' '\\n\\n' | grep -E '^-?(echo|icanon)$') END; sleep 60",
        shell_quote(&bin),
        shell_quote(&scene),
        shell_quote(&out)
    );
    let tmux = Tmux { socket: format!("esker-smoke-{}", std::process::id()) };
    let o = tmux.cmd(&["new-session", "-d", "-s", "smoke", "-x", "80", "-y", "24", "-c", &dir.display().to_string(), &script]);
    assert!(o.status.success(), "tmux new-session: {}", String::from_utf8_lossy(&o.stderr));

    let long = Duration::from_secs(30);
    let pane = tmux.wait_for("the run screen with both plots", long, |p| {
        p.contains("RUNNING") && p.contains("mean_displacement") && p.contains("channel_width") && sim_time(p).is_some()
    });
    assert!(pane.contains("cross-section"), "{pane}");
    assert!(pane.contains("stage 1/2 settle"), "{pane}");

    tmux.keys("Space");
    tmux.wait_for("PAUSED", long, |p| p.contains("PAUSED"));
    // Samples computed before the pause landed arrive in the next batch (≤ 100 ms).
    std::thread::sleep(Duration::from_millis(500));
    let paused = tmux.capture();
    std::thread::sleep(Duration::from_millis(700));
    let still = tmux.capture();
    assert_eq!(sim_time(&paused), sim_time(&still), "simulation time stands still while paused:\n{still}");

    tmux.keys("Space");
    let t_paused = sim_time(&still);
    tmux.wait_for("RUNNING again with the time moving", long, |p| p.contains("RUNNING") && sim_time(p) != t_paused);

    tmux.keys("q");
    tmux.wait_for("the stopped run", long, |p| p.contains("STOPPED"));
    tmux.keys("q");
    let pane = tmux.wait_for("the program to exit", long, |p| p.contains("ESKER_EXIT=") && p.contains(" END"));
    // Restored: the alternate screen is gone and the tty is cooked again.
    assert!(!pane.contains("space pause") && !pane.contains("cross-section"), "the UI is still on the screen:\n{pane}");
    assert!(pane.contains("ESKER_EXIT=1"), "a stopped run exits 1 like `esker run`:\n{pane}");
    assert!(pane.contains("stopped at t ="), "the farewell line says where the run stopped:\n{pane}");
    let modes = pane.lines().find(|l| l.starts_with("MODES ")).unwrap_or("");
    assert!(modes.contains("icanon") && !modes.contains("-icanon"), "canonical mode restored: {modes:?}\n{pane}");
    assert!(modes.split_whitespace().any(|w| w == "echo"), "echo restored: {modes:?}\n{pane}");
    assert!(out.join("restart.esk").exists(), "stop writes restart.esk");
    assert!(out.join("restart.json").exists(), "a run stopped in the TUI can be resumed with esker run --resume");
    assert!(out.join("summary.json").exists(), "stop writes summary.json");
    drop(tmux);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_panic_restores_the_terminal() {
    if !tmux_or_skip("terminal UI panic test") {
        return;
    }
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_esker"));
    let scene = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/tiny-box.ron");
    let dir = std::env::temp_dir().join(format!("esker-tmux-panic-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let script = format!(
        "ESKER_TUI_TEST_PANIC=1 {} tui {} --out {} --threads 1 2>{}; echo ESKER_EXIT=$?; echo MODES $(stty -a | tr ' ;' '\\n\\n' | grep -E '^-?(echo|icanon)$') END; sleep 60",
        shell_quote(&bin),
        shell_quote(&scene),
        shell_quote(&dir.join("out")),
        shell_quote(&dir.join("stderr.txt")),
    );
    let tmux = Tmux { socket: format!("esker-panic-{}", std::process::id()) };
    let o = tmux.cmd(&["new-session", "-d", "-s", "smoke", "-x", "80", "-y", "24", "-c", &dir.display().to_string(), &script]);
    assert!(o.status.success(), "tmux new-session: {}", String::from_utf8_lossy(&o.stderr));
    let pane = tmux.wait_for("the program to exit", Duration::from_secs(30), |p| p.contains("ESKER_EXIT=") && p.contains(" END"));
    assert!(!pane.contains("space pause"), "the UI is still on the screen:\n{pane}");
    assert!(!pane.contains("ESKER_EXIT=0"), "a panic exits non-zero:\n{pane}");
    let modes = pane.lines().find(|l| l.starts_with("MODES ")).unwrap_or("");
    assert!(modes.contains("icanon") && !modes.contains("-icanon"), "canonical mode restored: {modes:?}\n{pane}");
    assert!(modes.split_whitespace().any(|w| w == "echo"), "echo restored: {modes:?}\n{pane}");
    let err = std::fs::read_to_string(dir.join("stderr.txt")).unwrap_or_default();
    assert!(err.contains("ESKER_TUI_TEST_PANIC is set"), "the panic message is printed after the restore: {err}");
    drop(tmux);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn not_a_terminal_falls_back_to_headless() {
    let bin = env!("CARGO_BIN_EXE_esker");
    let scene = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/tiny-box.ron");
    let dir = std::env::temp_dir().join(format!("esker-fallback-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let o = Command::new(bin).arg("tui").arg(&scene).arg("--out").arg(&dir).arg("--threads").arg("1").output().expect("esker runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("stdout is not a terminal"), "{err}");
    assert!(o.status.success(), "{err}");
    assert!(dir.join("summary.json").exists());
    // No scenario and no terminal: a clear message and a non-zero exit, not a hang.
    let o = Command::new(bin).current_dir(std::env::temp_dir()).output().expect("esker runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("stdout is not a terminal") && err.contains("esker run"), "{err}");
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A dropped SSH session: the terminal goes away under a running TUI (tmux kills the
/// pane, the kernel sends SIGHUP). The run must stop as `q` does, write its outputs and
/// `restart.esk`, and the process must end instead of waiting for a key.
#[test]
fn a_hangup_stops_the_tui_run_and_writes_the_restart_file() {
    if !tmux_or_skip("terminal UI hangup test") {
        return;
    }
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_esker"));
    let scene = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/tiny-box.ron");
    let dir = std::env::temp_dir().join(format!("esker-tmux-hup-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let out = dir.join("out");
    let script = format!(
        "{} tui {} --out {} --threads 1 --set 'stages[0].duration=60'",
        shell_quote(&bin),
        shell_quote(&scene),
        shell_quote(&out)
    );
    let tmux = Tmux { socket: format!("esker-hup-{}", std::process::id()) };
    let o = tmux.cmd(&["new-session", "-d", "-s", "smoke", "-x", "80", "-y", "24", "-c", &dir.display().to_string(), &script]);
    assert!(o.status.success(), "tmux new-session: {}", String::from_utf8_lossy(&o.stderr));
    let long = Duration::from_secs(30);
    tmux.wait_for("the run screen", long, |p| p.contains("RUNNING") && sim_time(p).is_some());
    let o = tmux.cmd(&["kill-server"]);
    assert!(o.status.success(), "tmux kill-server: {}", String::from_utf8_lossy(&o.stderr));
    let started = std::time::Instant::now();
    let summary = out.join("summary.json");
    while !(summary.exists() && out.join("restart.esk").exists()) {
        assert!(started.elapsed() < long, "no summary.json and restart.esk {} s after the hangup", long.as_secs());
        std::thread::sleep(Duration::from_millis(50));
    }
    // The summary is written in one go; give the process a moment to leave.
    let status = loop {
        let s = std::fs::read_to_string(&summary).unwrap_or_default();
        if let Ok(v) = serde_json::from_str::<serde_json::Value>(&s) {
            break v["status"].clone();
        }
        assert!(started.elapsed() < long, "summary.json unreadable: {s}");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(status, "stopped");
    let gone = |pat: &str| Command::new("pgrep").arg("-f").arg(pat).output().map(|o| o.stdout.is_empty()).unwrap_or(true);
    while !gone(&out.display().to_string()) {
        assert!(started.elapsed() < long, "esker is still running after the hangup");
        std::thread::sleep(Duration::from_millis(100));
    }
    drop(tmux);
    let _ = std::fs::remove_dir_all(&dir);
}
