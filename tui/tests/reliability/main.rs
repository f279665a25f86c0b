//! Runs that can't hang, can't exhaust the machine and can't trample each other
//! (issue 18): admission before work, signals during the build, one writer per output
//! folder, `validate` refusing what `run` would refuse, and fault tests (kill -9 at
//! random points, a full disk).
//!
//! Time bounds here are generous "acts within a few seconds" bounds for signals and
//! refusals (stated at each), never speed measurements.
//!
//! The tests are grouped by what they guard, one module each:
//! - [`admission`]: what `validate` and `run` refuse before any work (a random count
//!   that cannot fit, a scene larger than the machine, an endless file, an output folder
//!   that cannot be written) and `validate` on sweep and study files;
//! - [`signals`]: SIGTERM acting within seconds during a long placement and while a large
//!   scene steps;
//! - [`folders`]: one writer per output folder (a busy folder, a rerun, a stale lock)
//!   and one preparation shared by two runs;
//! - [`faults`]: kill -9 (once, at twenty random points, in a sweep) and a full disk,
//!   each resumed to the bits of an uninterrupted run.
//!
//! This file holds what they share: the binary, the fixtures, temporary folders, running
//! a command with a time bound, writing scenes, waiting for a run's rows, and the lock the
//! heavy tests take turns with. It is one test binary (`--test reliability`), so that
//! lock holds across the modules.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod admission;
mod faults;
mod folders;
mod signals;

/// Held by the tests that load the machine (the large scene, the kill and full-disk runs,
/// the long placement), so that they do not run at once and bend each other's time bounds.
static HEAVY: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn heavy() -> std::sync::MutexGuard<'static, ()> {
    HEAVY.lock().unwrap_or_else(|e| e.into_inner())
}

fn esker() -> Command {
    Command::new(env!("CARGO_BIN_EXE_esker"))
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cli")
}

#[allow(dead_code)]
fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("esker-rel-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Runs a command, killing it (and failing) if it has not ended after `limit`.
fn output_within(cmd: &mut Command, limit: Duration) -> Output {
    let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!("still running after {limit:?} (killed): {}", text(&o));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

/// A scene of `count` grains placed at random in a cube of side `side` m.
fn random_scene(dir: &Path, name: &str, count: u64, side: f64) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(format!("{name}.ron"));
    std::fs::write(
        &p,
        format!(
            r#"(
    name: "{name}",
    grains: Some(Random((count: {count}, lo: (0.0, 0.0, 0.0), hi: ({side}, {side}, {side}), radius: (0.008, 0.012)))),
    domain: Some((lo: (0.0, 0.0, 0.0), hi: ({side}, {side}, {}))),
    modules: [(plugin: "hookean-coulomb"), (plugin: "gravity"), (plugin: "lateral-walls")],
    stages: [(name: "fall", duration: 0.01)],
)"#,
            2.0 * side
        ),
    )
    .unwrap();
    p
}

/// `pass.ron` with one text replacement, written to `dir/name.ron`.
fn pass_with(dir: &Path, name: &str, from: &str, to: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let text = std::fs::read_to_string(fixtures().join("pass.ron")).unwrap();
    assert!(text.contains(from), "pass.ron has no `{from}`");
    let p = dir.join(format!("{name}.ron"));
    std::fs::write(&p, text.replace(from, to)).unwrap();
    p
}

/// A scene `dir/name.ron` of one short stage on the grains of the scenario `prep` (a file
/// in `dir`, prepared first).
fn prepared_scene(dir: &Path, name: &str, prep: &str) {
    std::fs::write(
        dir.join(format!("{name}.ron")),
        format!(
            r#"(
    name: "{name}",
    grains: Some(Prepared((scenario: "{prep}"))),
    modules: [(plugin: "hookean-coulomb"), (plugin: "gravity"), (plugin: "lateral-walls")],
    stages: [(name: "fall", duration: 0.01)],
)"#
        ),
    )
    .unwrap();
}

/// Waits (at most 60 s) until a run has written `rows` lines of its CSV.
fn wait_for_rows(csv: &Path, rows: usize) {
    let started = Instant::now();
    while std::fs::read_to_string(csv).map(|s| s.lines().count()).unwrap_or(0) < rows {
        assert!(started.elapsed().as_secs() < 60, "the run did not start");
        std::thread::sleep(Duration::from_millis(5));
    }
}
