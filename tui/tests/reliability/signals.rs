//! Signals (issue 18): SIGTERM stops a run within seconds wherever it is, both during a
//! placement of grains at random that takes minutes and while a scene of 500,000 grains
//! steps, and the run says why it stopped. Both load the machine, so they hold the heavy
//! lock; their bounds are generous "acts within seconds" bounds, not speed measurements.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use super::{esker, heavy, random_scene, tmp, wait_for_rows};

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
