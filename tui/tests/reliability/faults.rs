//! Fault tests (issue 18): runs killed outright (a short one with no checkpoint interval
//! set, a quick one at twenty random points, a sweep in the middle of its first run) and
//! a run that fills its disk, each resumed to the bits of an uninterrupted run. The kill
//! points are random in progress, not in wall time, so that they land in stepping,
//! sampling and writing alike; the full-disk test needs root to mount a tmpfs and says
//! "skipped" where it cannot.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use super::{esker, fixtures, heavy, output_within, text, tmp};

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
