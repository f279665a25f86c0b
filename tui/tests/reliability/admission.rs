//! Admission before work (issue 18): what would run for hours, allocate past the
//! machine or read without end is refused at once, by `validate` as by `run`, naming the
//! file, the field and the reason; an output folder that cannot be written is refused
//! before a preparation runs; and `validate` checks sweep and study files as `esker
//! sweep` and `esker study` would, with `--set`. Each refusal is bounded by a generous
//! time (10 to 60 s), stated at the test.

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use super::{esker, fixtures, output_within, pass_with, prepared_scene, random_scene, repo, text, tmp};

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
    prepared_scene(&dir, "uses-prep", "long-prep.ron");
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
