//! One writer per output folder (issue 18, "can't trample each other"): a second run
//! into a folder in use is refused naming the first's pid, a rerun into a folder that
//! holds results is refused unless `--force` (which leaves no stale frames), a lock left
//! by a killed run is taken over with a message, and two runs that need the same
//! preparation at once prepare it once.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use super::{esker, fixtures, output_within, prepared_scene, text, tmp, wait_for_rows};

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
    prepared_scene(&dir, "user", "shared-prep.ron");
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
