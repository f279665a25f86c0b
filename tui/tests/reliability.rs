//! Runs that can't hang, can't exhaust the machine and can't trample each other
//! (issue 18): admission before work, signals during the build, one writer per output
//! folder, `validate` refusing what `run` would refuse, and fault tests (kill -9 at
//! random points, a full disk).
//!
//! Time bounds here are generous "acts within a few seconds" bounds for signals and
//! refusals (stated at each), never speed measurements.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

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

/// Issue 18, defect 1: `count: 8000000000` in a small region used to pass `validate` and
/// make the run try 200 × count placements (hours). Both refuse it at once (within 10 s,
/// a bound for a refusal that reads one file), naming the field and the volume fraction.
#[test]
fn a_random_count_that_cannot_fit_is_refused_up_front() {
    let dir = tmp("cannot-fit");
    let scene = random_scene(&dir, "cannot-fit", 8_000_000_000, 0.2);
    for args in [vec!["validate"], vec!["run", "--quiet", "--out"]] {
        let mut cmd = esker();
        cmd.args(&args);
        if args[0] == "run" {
            cmd.arg(dir.join("out"));
        }
        let o = output_within(cmd.arg(&scene), Duration::from_secs(10));
        let all = text(&o);
        assert!(!o.status.success(), "{args:?}: {all}");
        assert!(all.contains("cannot-fit.ron:3:") && all.contains("grains.count") && all.contains("volume fraction"), "{args:?}: {all}");
        assert!(!all.contains("panicked"), "{all}");
    }
    assert!(!dir.join("out").exists(), "a refused run created its output folder");
}

/// Issue 18, defects 1 and 10: a placement that takes long (300,000 grains near the
/// jamming fraction: minutes) used to ignore SIGTERM ("stopping at the next check", which
/// never came). It now stops within 10 s of the signal (a generous bound; the flag is read
/// every 4096 attempts, well under a millisecond) and says so.
#[test]
fn sigterm_stops_a_long_placement_within_seconds() {
    let _heavy = heavy();
    let dir = tmp("slow-placement");
    // φ ≈ 0.39: admitted (below the 0.40 refusal), slow to place.
    let scene = random_scene(&dir, "slow-placement", 300_000, 1.5);
    let child = esker()
        .args(["run", "--quiet", "--threads", "1", "--out"])
        .arg(dir.join("out"))
        .arg(&scene)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    assert!(Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap().success());
    let signalled = Instant::now();
    let pid = child.id();
    let waiter = std::thread::spawn(move || child.wait_with_output().unwrap());
    while !waiter.is_finished() {
        if signalled.elapsed() > Duration::from_secs(10) {
            let _ = Command::new("kill").args(["-KILL", &pid.to_string()]).status();
            panic!("SIGTERM did not stop the placement within 10 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = waiter.join().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("SIGTERM") && err.contains("stopped while placing grains at random"), "{err}");
}

/// Issue 18, defect 2: a lattice of 2000³ grains used to validate and then allocate until
/// the allocator aborted (SIGABRT, exit 134). Both commands refuse it with the estimate
/// and the field, exit 2, without allocating; a lattice outside its box is refused too,
/// and ESKER_MEMORY_LIMIT lowers the limit (a batch job's share of a node).
#[test]
fn a_scene_larger_than_the_machine_is_refused_before_allocating() {
    let dir = tmp("too-big");
    let big = pass_with(&dir, "huge", "counts: (2, 2, 5)", "counts: (2000, 2000, 2000)");
    let big_text = std::fs::read_to_string(&big).unwrap().replace("hi: (0.06, 0.06, 0.2)", "hi: (60.0, 60.0, 60.0)");
    std::fs::write(&big, big_text).unwrap();
    for args in [vec!["validate"], vec!["run", "--quiet"]] {
        let mut cmd = esker();
        cmd.args(&args);
        if args[0] == "run" {
            cmd.arg("--out").arg(dir.join("out"));
        }
        let o = output_within(cmd.arg(&big), Duration::from_secs(10));
        let all = text(&o);
        assert_eq!(o.status.code(), Some(if args[0] == "run" { 2 } else { 1 }), "{args:?}: {all}");
        assert!(all.contains("huge.ron:4:") && all.contains("grains.counts") && all.contains("8000000000 grains") && all.contains("memory"), "{all}");
    }
    let outside = pass_with(&dir, "outside", "counts: (2, 2, 5)", "counts: (2, 2, 50)");
    let o = esker().arg("validate").arg(&outside).output().unwrap();
    let all = text(&o);
    assert!(!o.status.success() && all.contains("grains.lo") && all.contains("outside the box"), "{all}");
    // 20 grains fit any machine, but not a limit of 10 kB.
    let o = esker().arg("validate").arg(fixtures().join("pass.ron")).env("ESKER_MEMORY_LIMIT", "10k").output().unwrap();
    let all = text(&o);
    assert!(!o.status.success() && all.contains("ESKER_MEMORY_LIMIT") && all.contains("20 grains"), "{all}");
    let o = esker().arg("validate").arg(fixtures().join("pass.ron")).env("ESKER_MEMORY_LIMIT", "1G").output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
}

/// Issue 18, defect 10: `esker validate /dev/zero` and `esker run /dev/zero` read until
/// memory ran out. They refuse after 64 MiB. Run under `ulimit -v` (2 GiB) so that a
/// regression fails here instead of exhausting the machine; 30 s bounds reading 64 MiB.
#[test]
fn an_endless_scenario_file_is_refused_after_the_size_limit() {
    for sub in ["validate", "run --quiet --out /tmp/esker-rel-devzero"] {
        let cmd = format!("ulimit -v 2097152; exec '{}' {sub} /dev/zero", env!("CARGO_BIN_EXE_esker"));
        let o = output_within(Command::new("sh").arg("-c").arg(&cmd), Duration::from_secs(30));
        let all = text(&o);
        assert!(!o.status.success(), "{sub}: {all}");
        assert!(all.contains("/dev/zero") && all.contains("64 MiB"), "{sub}: {all}");
        assert!(!all.contains("memory allocation") && !all.contains("panicked"), "{sub}: {all}");
    }
}

/// Waits (at most 60 s) until a run has written `rows` lines of its CSV.
fn wait_for_rows(csv: &Path, rows: usize) {
    let started = Instant::now();
    while std::fs::read_to_string(csv).map(|s| s.lines().count()).unwrap_or(0) < rows {
        assert!(started.elapsed().as_secs() < 60, "the run did not start");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Issue 18, defect 3: two runs into one `--out` at once both reported success and left a
/// mixed folder (a malformed CSV row, the second run's summary). The second is refused at
/// once, naming the first's pid; the first finishes with a folder `esker plot` reads.
#[test]
fn a_second_run_into_a_busy_folder_is_refused() {
    let out = tmp("busy");
    let scene = fixtures().join("pass.ron");
    let first = esker()
        .args(["run", "--quiet", "--threads", "1", "--set", "stages[0].duration=1000", "--out"])
        .arg(&out)
        .arg(&scene)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for_rows(&out.join("observables.csv"), 5);
    let o = output_within(esker().args(["run", "--quiet", "--threads", "1", "--out"]).arg(&out).arg(&scene), Duration::from_secs(20));
    let all = text(&o);
    assert!(!o.status.success(), "the second run was let in: {all}");
    assert!(all.contains("in use by another esker") && all.contains(&format!("pid {}", first.id())), "{all}");
    // --force does not break in either.
    let o = output_within(esker().args(["run", "--quiet", "--force", "--out"]).arg(&out).arg(&scene), Duration::from_secs(20));
    assert!(!o.status.success() && text(&o).contains("in use by another esker"), "{}", text(&o));
    assert!(Command::new("kill").args(["-INT", &first.id().to_string()]).status().unwrap().success());
    let o = first.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "stopped");
    let o = esker().arg("plot").arg(&out).arg("kinetic_energy").output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(!out.join(".esker.lock").exists(), "the lock stayed after the run");
}

/// Issue 18, defect 4: a rerun into a folder overwrote it silently and left the old
/// run's extra frames beside the new `series.pvd`. It is refused (nothing changed) unless
/// `--force`, which removes the old outputs first: every frame on disk is in the index.
#[test]
fn a_rerun_is_refused_unless_forced_and_leaves_no_stale_frames() {
    let out = tmp("rerun");
    let scene = fixtures().join("pass.ron");
    let run = |extra: &[&str]| esker().args(["run", "--quiet", "--threads", "1"]).args(extra).arg("--out").arg(&out).arg(&scene).output().unwrap();
    let o = run(&["--set", "output.fields_interval=0.001", "--set", "output.interval=0.001"]);
    assert!(o.status.success(), "{}", text(&o));
    let frames = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d.join("snapshots")).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        v.sort();
        v
    };
    let many = frames(&out);
    assert!(many.len() >= 10, "{many:?}");
    let csv = std::fs::read(out.join("observables.csv")).unwrap();
    let o = run(&[]);
    let all = text(&o);
    assert!(!o.status.success() && all.contains("holds the results of a run of `cli-pass`") && all.contains("--force"), "{all}");
    assert_eq!(std::fs::read(out.join("observables.csv")).unwrap(), csv, "a refused run touched the folder");
    assert_eq!(frames(&out), many);
    let o = run(&["--force"]);
    assert!(o.status.success() && text(&o).contains("--force: removed"), "{}", text(&o));
    let pvd = std::fs::read_to_string(out.join("series.pvd")).unwrap();
    let listed: Vec<String> = pvd
        .lines()
        .filter_map(|l| l.split("file=\"").nth(1))
        .map(|f| f.split('"').next().unwrap().trim_start_matches("snapshots/").to_string())
        .collect();
    let now = frames(&out);
    assert!(now.len() < many.len(), "{now:?}");
    assert_eq!(now, listed, "frames on disk that series.pvd does not list");
}

/// Issue 18: a lock left by a run that was killed (its flock died with it) is taken over
/// with a message; the run goes on and removes the lock when it ends.
#[test]
fn a_stale_lock_is_taken_over_with_a_message() {
    let out = tmp("stale-lock");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join(".esker.lock"), "pid 4194999\n").unwrap();
    let o = esker().args(["run", "--quiet", "--out"]).arg(&out).arg(fixtures().join("pass.ron")).output().unwrap();
    let all = text(&o);
    assert!(o.status.success(), "{all}");
    assert!(all.contains("locked by pid 4194999, which no longer runs"), "{all}");
    assert!(!out.join(".esker.lock").exists());
}

/// Issue 18, defects 6 and 11: an output folder that cannot be written was found only
/// after the scene was built (after a preparation, possibly hours), and the failure said
/// "Outputs written so far are in X" of a folder that did not exist. It is refused before
/// the preparation (here one of 1000 s of simulated time, which would run for hours;
/// 20 s bounds a refusal), and the message says nothing was written.
#[test]
fn an_unwritable_output_folder_is_refused_before_any_preparation() {
    let dir = tmp("unwritable");
    std::fs::create_dir_all(&dir).unwrap();
    let prep = std::fs::read_to_string(fixtures().join("pass.ron")).unwrap().replace("duration: 0.01", "duration: 1000.0").replace("\"cli-pass\"", "\"long-prep\"");
    std::fs::write(dir.join("long-prep.ron"), prep).unwrap();
    std::fs::write(
        dir.join("uses-prep.ron"),
        r#"(
    name: "uses-prep",
    grains: Some(Prepared((scenario: "long-prep.ron"))),
    modules: [(plugin: "hookean-coulomb"), (plugin: "gravity"), (plugin: "lateral-walls")],
    stages: [(name: "fall", duration: 0.01)],
)"#,
    )
    .unwrap();
    std::fs::write(dir.join("a-file"), "not a folder").unwrap();
    let o = output_within(
        esker().args(["run", "--quiet", "--out"]).arg(dir.join("a-file/out")).arg(dir.join("uses-prep.ron")).env("ESKER_CACHE_DIR", dir.join("cache")),
        Duration::from_secs(20),
    );
    let all = text(&o);
    assert!(!o.status.success(), "{all}");
    assert!(all.contains("cannot write into the output folder") && all.contains("a-file/out"), "{all}");
    assert!(!all.contains("preparing") && !all.contains("Outputs written so far"), "{all}");
}

/// Issue 18, defect 5: `esker validate scenarios/*.ron` exited 1 on the shipped sweep
/// files, and `validate` took no `--set`. Sweep and study files are checked as `esker
/// sweep` / `esker study` would (every run), `--set` applies to every scenario, and a
/// sweep given to `esker run` is pointed to `esker sweep`.
#[test]
fn validate_understands_sweep_and_study_files_and_takes_set() {
    let scen = repo().join("scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&scen)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .collect();
    files.sort();
    assert!(files.iter().any(|f| f.to_string_lossy().ends_with(".sweep.ron")));
    files.push(scen.join("studies/quick.study.ron"));
    let o = output_within(esker().arg("validate").args(&files), Duration::from_secs(60));
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(out.contains("sweep `wet-sweep-quick`: 3 runs") && out.contains("study `accuracy-quick`"), "{out}");
    // --set reaches a scenario and every run of a sweep.
    let o = esker().args(["validate", "--set", "stages[0].duration=-1"]).arg(fixtures().join("pass.ron")).output().unwrap();
    assert!(!o.status.success() && text(&o).contains("stages[0].duration"), "{}", text(&o));
    let o = esker().args(["validate", "--set", "stages[0].duration=0.5"]).arg(fixtures().join("pass.ron")).output().unwrap();
    assert!(o.status.success() && text(&o).contains("fall (0.5 s)"), "{}", text(&o));
    let sweep = scen.join("wet-sweep-quick.sweep.ron");
    let o = esker().args(["validate", "--set", "modules.ice-wall.normal_stress=-5"]).arg(&sweep).output().unwrap();
    let all = text(&o);
    assert!(!o.status.success() && all.contains("wet-sweep-quick.sweep.ron") && all.contains("normal_stress"), "{all}");
    let o = esker().args(["run", "--quiet"]).arg(&sweep).output().unwrap();
    let all = text(&o);
    assert!(!o.status.success() && all.contains("is a sweep file") && all.contains("esker sweep"), "{all}");
}

/// Issue 18, defect 7: with the default 600 s of wall time between checkpoints, a short
/// run killed outright left nothing to resume. Checkpoints now come by simulated time too
/// (`output.checkpoint_count`, 20 per run): a kill -9 of a one-second run is resumed, with
/// another checkpoint interval (not part of the key), to the uninterrupted run's bits.
#[test]
fn a_short_run_killed_outright_can_be_resumed() {
    let scene = fixtures().join("pass.ron");
    let set = ["--set", "stages[0].duration=1.0", "--set", "output.interval=0.001"];
    let whole = tmp("short-whole");
    let o = esker().args(["run", "--quiet", "--threads", "1"]).args(set).arg("--out").arg(&whole).arg(&scene).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let cut = tmp("short-cut");
    let mut child = esker()
        .args(["run", "--quiet", "--threads", "1"])
        .args(set)
        .arg("--out")
        .arg(&cut)
        .arg(&scene)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    while !cut.join("restart.json").exists() {
        assert!(child.try_wait().unwrap().is_none(), "the run ended without leaving a checkpoint");
        std::thread::sleep(Duration::from_millis(1));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let o = esker()
        .args(["run", "--quiet", "--resume", "--threads", "2", "--set", "output.checkpoint_interval=10"])
        .args(set)
        .arg("--out")
        .arg(&cut)
        .arg(&scene)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(std::fs::read(whole.join("observables.csv")).unwrap(), std::fs::read(cut.join("observables.csv")).unwrap());
    assert_eq!(std::fs::read(whole.join("restart.esk")).unwrap(), std::fs::read(cut.join("restart.esk")).unwrap());
}

/// Issue 18, fault test: a quick run killed with SIGKILL at 20 random points, resumed
/// after each: it ends with the uninterrupted run's CSV, frames index and final state,
/// bit for bit. The points are random in progress, not in wall time (a fixed seed; each
/// kill lands 1-150 samples past the previous one), so kills fall in stepping, sampling,
/// frame and checkpoint writes alike however fast the machine is.
#[test]
fn killed_at_twenty_random_points_and_resumed_it_ends_with_the_same_bits() {
    let _heavy = heavy();
    let scene = fixtures().join("pass.ron");
    let set = ["--set", "stages[0].duration=4.0", "--set", "output.interval=0.001", "--set", "output.fields_interval=0.1"];
    let whole = tmp("kill20-whole");
    let o = esker().args(["run", "--quiet", "--threads", "1"]).args(set).arg("--out").arg(&whole).arg(&scene).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let cut = tmp("kill20-cut");
    let csv = cut.join("observables.csv");
    let rows = || std::fs::read_to_string(&csv).map(|s| s.lines().count()).unwrap_or(0);
    let mut seed: u64 = 0x18_0018;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let (mut kills, mut resumes) = (0, 0);
    for _ in 0..20 {
        let resume = cut.join("restart.json").exists();
        let mut cmd = esker();
        cmd.args(["run", "--quiet", "--threads", "1"]).args(set);
        if resume {
            cmd.arg("--resume");
            resumes += 1;
        } else {
            // Killed before its first checkpoint: start over, replacing what it wrote.
            cmd.arg("--force");
        }
        let target = rows() + 1 + (next() % 150) as usize;
        let mut child = cmd.arg("--out").arg(&cut).arg(&scene).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
        let mut ended = false;
        // A hang guard, not a speed check: fail only after 120 s without a new row (a
        // loaded CI machine may take long in all, but it keeps writing rows).
        let (mut seen, mut since) = (rows(), Instant::now());
        while seen < target {
            if child.try_wait().unwrap().is_some() {
                ended = true;
                break;
            }
            let now = rows();
            if now > seen {
                (seen, since) = (now, Instant::now());
            }
            assert!(since.elapsed() < Duration::from_secs(120), "no progress for 120 s (after {kills} kills)");
            std::thread::sleep(Duration::from_micros(200));
        }
        if ended {
            break;
        }
        child.kill().unwrap();
        child.wait().unwrap();
        kills += 1;
    }
    assert_eq!(kills, 20, "the run ended after {kills} kills");
    let mut last = esker();
    last.args(["run", "--quiet", "--threads", "2"]).args(set);
    last.arg(if cut.join("restart.json").exists() { "--resume" } else { "--force" });
    let o = last.arg("--out").arg(&cut).arg(&scene).output().unwrap();
    assert!(o.status.success(), "after {kills} kills and {resumes} resumes: {}", text(&o));
    println!("kill -9: {kills} kills, {resumes} resumes from a checkpoint, final resume identical");
    for f in ["observables.csv", "restart.esk", "series.pvd"] {
        assert_eq!(std::fs::read(whole.join(f)).unwrap(), std::fs::read(cut.join(f)).unwrap(), "{f} differs after {kills} kills");
    }
}

/// Issue 18, fault test: a full disk mid-run (a 400 kB tmpfs as --out): the run fails
/// with a clear error, its last checkpoint stays valid, and after space is freed (the
/// tmpfs grown) `--resume` completes with the uninterrupted run's bits. Needs `mount`
/// (root); prints "skipped" and passes where mounting is not permitted.
#[test]
fn a_full_disk_fails_clearly_and_resumes_after_space_is_freed() {
    let _heavy = heavy();
    let mnt = tmp("disk-full");
    std::fs::create_dir_all(&mnt).unwrap();
    let mounted = Command::new("mount").args(["-t", "tmpfs", "-o", "size=400k", "tmpfs"]).arg(&mnt).stderr(Stdio::null()).status().is_ok_and(|s| s.success());
    if !mounted {
        println!("skipped: cannot mount a tmpfs here (needs root); the full-disk test did not run");
        eprintln!("skipped: cannot mount a tmpfs here (needs root); the full-disk test did not run");
        return;
    }
    struct Unmount(PathBuf);
    impl Drop for Unmount {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(&self.0).status();
        }
    }
    let _guard = Unmount(mnt.clone());
    let scene = fixtures().join("pass.ron");
    let set = ["--set", "stages[0].duration=3.0", "--set", "output.interval=0.001", "--set", "output.fields_interval=0.05"];
    let whole = tmp("disk-full-whole");
    let o = esker().args(["run", "--quiet", "--threads", "1"]).args(set).arg("--out").arg(&whole).arg(&scene).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let out = mnt.join("run");
    let o = esker().args(["run", "--quiet", "--threads", "1"]).args(set).arg("--out").arg(&out).arg(&scene).output().unwrap();
    let all = text(&o);
    assert_eq!(o.status.code(), Some(1), "{all}");
    assert!(all.contains("No space left on device") && all.contains("--resume"), "{all}");
    assert!(!all.contains("panicked"), "{all}");
    let progress: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("restart.json")).unwrap()).unwrap();
    assert!(progress["time"].as_f64().unwrap() > 0.0, "{progress}");
    let leftovers: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".tmp") || n.ends_with(".new"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    assert!(Command::new("mount").args(["-o", "remount,size=64m"]).arg(&mnt).status().unwrap().success());
    let o = esker().args(["run", "--quiet", "--threads", "1", "--resume"]).args(set).arg("--out").arg(&out).arg(&scene).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    for f in ["observables.csv", "restart.esk"] {
        assert_eq!(std::fs::read(whole.join(f)).unwrap(), std::fs::read(out.join(f)).unwrap(), "{f} differs");
    }
    println!("disk full: failed with ENOSPC at t = {} s, resumed to identical bits", progress["time"]);
}

/// Issue 18 ("can't trample each other"): two runs that need the same preparation at
/// once (fifty scenarios on a scheduler sharing one) used to prepare it twice, writing
/// the same checkpoint folder. The second waits for the first and reads its cache entry:
/// the preparation runs once and both runs complete.
#[test]
fn two_runs_sharing_a_preparation_prepare_it_once() {
    let dir = tmp("shared-prep");
    std::fs::create_dir_all(&dir).unwrap();
    let prep = std::fs::read_to_string(fixtures().join("pass.ron"))
        .unwrap()
        .replace("duration: 0.01", "duration: 3.0")
        .replace("\"cli-pass\"", "\"shared-prep\"");
    std::fs::write(dir.join("shared-prep.ron"), prep).unwrap();
    std::fs::write(
        dir.join("user.ron"),
        r#"(
    name: "user",
    grains: Some(Prepared((scenario: "shared-prep.ron"))),
    modules: [(plugin: "hookean-coulomb"), (plugin: "gravity"), (plugin: "lateral-walls")],
    stages: [(name: "fall", duration: 0.01)],
)"#,
    )
    .unwrap();
    let spawn = |k: usize| {
        esker()
            .args(["run", "--quiet", "--threads", "1", "--out"])
            .arg(dir.join(format!("out{k}")))
            .arg(dir.join("user.ron"))
            .env("ESKER_CACHE_DIR", dir.join("cache"))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let first = spawn(1);
    let started = Instant::now();
    while !std::fs::read_dir(dir.join("cache")).is_ok_and(|d| d.filter_map(|e| e.ok()).any(|e| e.path().extension().is_some_and(|x| x == "lock"))) {
        assert!(started.elapsed() < Duration::from_secs(30), "the first run did not start preparing");
        std::thread::sleep(Duration::from_millis(5));
    }
    let second = spawn(2);
    let (a, b) = (first.wait_with_output().unwrap(), second.wait_with_output().unwrap());
    let (ea, eb) = (String::from_utf8_lossy(&a.stderr), String::from_utf8_lossy(&b.stderr));
    assert!(a.status.success() && b.status.success(), "{ea}\n---\n{eb}");
    let preparing = |e: &str| e.contains("preparing `shared-prep`");
    assert!(preparing(&ea) && !preparing(&eb), "the preparation ran twice or not at all:\n{ea}\n---\n{eb}");
    assert!(eb.contains("is being prepared by another esker"), "{eb}");
}

/// Issue 18 ("a stop must act within about a second at any size"): the run looked at
/// the stop flag every 200 steps, which is 1e8 grain-steps in a scene of 500,000 grains
/// (the stop took 7.5 s on one thread of the development machine). It now looks every
/// 4e6 grain-steps at most: SIGTERM while stepping such a scene stops it, final restart
/// file written, within 6 s (1.9 s measured here, 3 s with the rest of the suite running;
/// the heavy tests of this file take turns).
#[test]
fn sigterm_stops_a_large_scene_within_seconds_while_stepping() {
    let _heavy = heavy();
    let dir = tmp("large-stop");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("large.ron"),
        r#"(
    name: "large-stop",
    grains: Some(Lattice((lo: (0.0, 0.0, 0.0), counts: (50, 50, 200), spacing: 0.0252, radius: (0.008, 0.012), jitter: 0.5))),
    domain: Some((lo: (0.0, 0.0, 0.0), hi: (1.26, 1.26, 5.2))),
    modules: [(plugin: "hookean-coulomb"), (plugin: "gravity"), (plugin: "lateral-walls")],
    stages: [(name: "fall", duration: 100.0)],
    output: (interval: 10.0, fields: false),
)"#,
    )
    .unwrap();
    let out = dir.join("out");
    let child = esker()
        .args(["run", "--quiet", "--threads", "1", "--out"])
        .arg(&out)
        .arg(dir.join("large.ron"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The first sample (t = 0) is written once the scene is built; then it steps.
    wait_for_rows(&out.join("observables.csv"), 2);
    std::thread::sleep(Duration::from_millis(300));
    assert!(Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap().success());
    let signalled = Instant::now();
    let pid = child.id();
    let waiter = std::thread::spawn(move || child.wait_with_output().unwrap());
    while !waiter.is_finished() {
        if signalled.elapsed() > Duration::from_secs(30) {
            let _ = Command::new("kill").args(["-KILL", &pid.to_string()]).status();
            panic!("SIGTERM did not stop the run within 30 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let took = signalled.elapsed();
    let o = waiter.join().unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(took < Duration::from_secs(6), "the stop took {took:?}");
    println!("large scene: stopped {took:?} after SIGTERM");
}

/// A sweep killed outright in the middle of its first run: `esker sweep` without
/// `--resume` refuses to start over the checkpoint, `--resume` continues the run and
/// starts the next, and every run ends with the bits of an uninterrupted sweep; a second
/// `--resume` keeps the completed runs as they are.
#[test]
fn a_killed_sweep_is_resumed_to_the_uninterrupted_bits() {
    let dir = tmp("sweep-resume");
    std::fs::create_dir_all(&dir).unwrap();
    let pass = std::fs::read_to_string(fixtures().join("pass.ron")).unwrap();
    let long = pass.replace("duration: 0.01", "duration: 1.0").replace("interval: 0.002", "interval: 0.001");
    assert_ne!(long, pass, "the fixture's duration and interval were found");
    std::fs::write(dir.join("fall.ron"), long).unwrap();
    let sweep = dir.join("friction.sweep.ron");
    std::fs::write(
        &sweep,
        r#"(name: "friction", scenario: "fall.ron", parameter: "modules.hookean-coulomb.friction",
            values: [0.3, 0.5], label: "mu", observable: "kinetic_energy", observable_unit: "J")"#,
    )
    .unwrap();
    let run_sweep = |out: &Path, extra: &[&str]| {
        let mut c = esker();
        c.arg("sweep").arg(&sweep).arg("--out").arg(out).args(["--jobs", "1"]).args(extra);
        c
    };
    let whole = dir.join("whole");
    let o = output_within(&mut run_sweep(&whole, &[]), Duration::from_secs(300));
    assert!(o.status.success(), "{}", text(&o));
    let cut = dir.join("cut");
    let first = cut.join("runs/mu=3e-1");
    let mut child = run_sweep(&cut, &[]).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    while !first.join("restart.json").exists() {
        assert!(child.try_wait().unwrap().is_none(), "the sweep ended without leaving a checkpoint");
        std::thread::sleep(Duration::from_millis(1));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let checkpoint = std::fs::read(first.join("restart.json")).unwrap();
    let o = run_sweep(&cut, &[]).output().unwrap();
    let all = text(&o);
    assert!(!o.status.success() && all.contains("--resume") && all.contains("mu=3e-1"), "{all}");
    assert_eq!(std::fs::read(first.join("restart.json")).unwrap(), checkpoint, "the refused sweep left the checkpoint alone");
    let o = output_within(&mut run_sweep(&cut, &["--resume"]), Duration::from_secs(300));
    let all = text(&o);
    assert!(o.status.success() && all.contains("mu = 3e-1: resuming"), "{all}");
    for run in ["mu=3e-1", "mu=5e-1"] {
        for file in ["observables.csv", "restart.esk"] {
            let a = std::fs::read(whole.join("runs").join(run).join(file)).unwrap();
            let b = std::fs::read(cut.join("runs").join(run).join(file)).unwrap();
            assert!(a == b, "{run}/{file} differs from the uninterrupted sweep's");
        }
    }
    let before = std::fs::read(cut.join("runs/mu=5e-1/observables.csv")).unwrap();
    let o = output_within(&mut run_sweep(&cut, &["--resume"]), Duration::from_secs(120));
    let all = text(&o);
    assert!(o.status.success() && all.matches("completed earlier, kept").count() == 2, "{all}");
    assert_eq!(std::fs::read(cut.join("runs/mu=5e-1/observables.csv")).unwrap(), before);
    let _ = std::fs::remove_dir_all(&dir);
}
