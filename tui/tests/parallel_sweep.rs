//! The GNU parallel recipe (`scripts/parallel/sweep.sh`): the tiny sweep
//! (`tests/scenarios/tiny.sweep.ron`, three runs of about a second) in 2 shards run by
//! GNU parallel and merged gives the unsharded `esker sweep`'s table (every column but the
//! wall time), fit.json and run files, byte for byte; run again, it keeps every run.
//!
//! Needs GNU parallel (`apt-get install -y parallel`). Without it the test writes "skipped:
//! GNU parallel not found" to the terminal and passes, except under CI (`CI=true`, which
//! `.ci/run` sets and where it installs parallel), where it fails.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Whether GNU parallel is installed; without it, a panic under CI, elsewhere a visible
/// skip notice and false.
fn parallel_or_skip(test: &str) -> bool {
    let found = Command::new("parallel").arg("--version").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("GNU parallel"));
    if found {
        return true;
    }
    if std::env::var("CI").is_ok_and(|v| v == "true" || v == "1") {
        panic!("GNU parallel is not installed, and CI=true: install it (`apt-get install -y parallel`) so the recipe is tested");
    }
    // Past the harness's capture, so that the skip shows on a passing run.
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "{test}: skipped: GNU parallel not found (apt-get install -y parallel)");
    false
}

/// sweep.csv without its wall_time_s column.
fn table_without_wall_time(dir: &Path) -> Vec<Vec<String>> {
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let wall = header.iter().position(|h| *h == "wall_time_s").expect("sweep.csv has a wall_time_s column");
    std::iter::once(header.iter().map(|s| s.to_string()).collect::<Vec<_>>())
        .chain(lines.map(|l| l.split(',').map(str::to_string).collect()))
        .map(|mut row: Vec<String>| {
            row.remove(wall);
            row
        })
        .collect()
}

fn assert_same_sweep(whole: &Path, sharded: &Path) {
    let a = table_without_wall_time(whole);
    assert_eq!(a.len(), 4, "a header and three runs: {a:?}");
    assert_eq!(a, table_without_wall_time(sharded), "sweep.csv differs from the unsharded sweep's");
    assert_eq!(std::fs::read(whole.join("fit.json")).unwrap(), std::fs::read(sharded.join("fit.json")).unwrap(), "fit.json differs");
    for run in ["N=5e3", "N=1e4", "N=1.5e4"] {
        for file in ["observables.csv", "restart.esk"] {
            let a = std::fs::read(whole.join("runs").join(run).join(file)).unwrap();
            assert!(a == std::fs::read(sharded.join("runs").join(run).join(file)).unwrap(), "{run}/{file} differs from the unsharded sweep's");
        }
    }
}

#[test]
fn gnu_parallel_shards_merge_to_the_unsharded_sweep() {
    if !parallel_or_skip("GNU parallel sweep recipe") {
        return;
    }
    let dir = std::env::temp_dir().join(format!("esker-parallel-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let sweep = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/tiny.sweep.ron");
    let bin = env!("CARGO_BIN_EXE_esker");

    let whole = dir.join("whole");
    let o = Command::new(bin).arg("sweep").arg(&sweep).arg("--out").arg(&whole).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));

    let sharded = dir.join("sharded");
    let recipe = || {
        let mut c = Command::new("bash");
        c.arg(repo().join("scripts/parallel/sweep.sh")).arg(&sweep).args(["2", "2"]).arg(&sharded).env("ESKER", bin);
        c.output().unwrap()
    };
    let o = recipe();
    let all = text(&o);
    assert!(o.status.success() && all.contains("shard 1/2 on CPUs") && all.contains("shard 2/2 on CPUs"), "{all}");
    assert_same_sweep(&whole, &sharded);
    let logs = || ["shard-1.log", "shard-2.log"].map(|f| std::fs::read_to_string(sharded.join("parallel").join(f)).unwrap()).concat();
    assert_eq!(logs().matches("completed earlier, kept").count(), 0, "{}", logs());

    // Again: --resume keeps the three completed runs; the merge is unchanged.
    let o = recipe();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(logs().matches("completed earlier, kept").count(), 3, "{}", logs());
    assert_same_sweep(&whole, &sharded);
    let _ = std::fs::remove_dir_all(&dir);
}
