//! The headless command-line contract that scripts rely on: `esker run` outputs,
//! `esker test` lines and exit codes, `esker validate` errors.

use std::path::{Path, PathBuf};
use std::process::Command;

fn esker() -> Command {
    Command::new(env!("CARGO_BIN_EXE_esker"))
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cli")
}

/// Waits (at most 60 s) until a run has written `rows` lines of its CSV.
fn wait_for_rows(csv: &Path, rows: usize) {
    let started = std::time::Instant::now();
    while std::fs::read_to_string(csv).map(|s| s.lines().count()).unwrap_or(0) < rows {
        assert!(started.elapsed().as_secs() < 60, "the run did not start");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("esker-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn run_writes_csv_vtk_pvd_and_a_summary_with_the_csv_names() {
    let out = tmp("run");
    let o = esker().args(["run", "--quiet", "--threads", "1", "--out"]).arg(&out).arg(fixtures().join("pass.ron")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("observables.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(&header[..2], &["time", "stage"]);
    assert!(csv.lines().count() > 5);
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["scenario"], "cli-pass");
    assert_eq!(summary["status"], "completed");
    assert!(summary["steps"].as_u64().unwrap() > 0);
    assert!(summary["wall_time_s"].as_f64().unwrap() > 0.0);
    assert!(summary["particle_steps_per_s"].as_f64().unwrap() > 0.0);
    let fin = summary["final"].as_object().unwrap();
    for name in &header[2..] {
        assert!(fin.contains_key(*name), "summary.json final lacks `{name}`");
    }
    assert_eq!(fin.len(), header.len() - 2);
    let pvd = std::fs::read_to_string(out.join("series.pvd")).unwrap();
    let frames = pvd.matches("<DataSet").count();
    assert!(frames >= 3, "{pvd}");
    for line in pvd.lines().filter(|l| l.contains("file=")) {
        let file = line.split("file=\"").nth(1).unwrap().split('"').next().unwrap();
        let f = esker_analysis::frames::read_frame(&out.join(file), esker_analysis::frames::Fields::Only(&["contact_pressure"])).unwrap();
        assert_eq!((f.len(), f.scalar("contact_pressure").unwrap().len()), (20, 20), "{file}");
    }
    assert!(out.join("restart.esk").exists());
}

#[test]
fn test_command_prints_one_line_per_expectation_and_the_totals() {
    let out = tmp("test");
    let o = esker().args(["test", "--threads", "1", "--out"]).arg(&out).arg(fixtures()).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{stdout}");
    assert_eq!(stdout.lines().filter(|l| l.starts_with("PASS ")).count(), 5, "{stdout}");
    let fails: Vec<&str> = stdout.lines().filter(|l| l.starts_with("FAIL ")).collect();
    assert_eq!(fails.len(), 1, "{stdout}");
    assert!(fails[0].contains("cli-fail") && fails[0].contains("kinetic_energy"));
    assert_eq!(stdout.lines().last(), Some("5 passed, 1 failed"));
    // Only the passing file: exit 0.
    let o = esker().args(["test", "--threads", "1", "--out"]).arg(&out).arg(fixtures().join("pass.ron")).output().unwrap();
    assert!(o.status.success());
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().last(), Some("3 passed, 0 failed"));
}

#[test]
fn bad_input_exits_non_zero_with_one_paragraph() {
    let dir = tmp("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.ron");
    let text = std::fs::read_to_string(fixtures().join("pass.ron")).unwrap().replace("(plugin: \"gravity\")", "(plugin: \"gravty\")");
    std::fs::write(&bad, text).unwrap();
    for args in [vec!["validate"], vec!["run", "--quiet"]] {
        let o = esker().args(&args).arg(&bad).output().unwrap();
        assert!(!o.status.success());
        let all = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(all.contains("bad.ron:6:") && all.contains("unknown plugin `gravty`") && all.contains("gravity"), "{all}");
        assert!(!all.contains("panicked"), "{all}");
    }
    let o = esker().args(["run", "--quiet"]).arg(dir.join("missing.ron")).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.ron"));
    let o = esker().args(["run", "--quiet", "--set", "nonsense"]).arg(fixtures().join("pass.ron")).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--set nonsense: expected `path=value`"));
    let o = esker().args(["run", "--quiet", "--threads", "0"]).arg(fixtures().join("pass.ron")).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--threads must be at least 1"));
}

/// Ctrl-C / SIGTERM / SIGHUP on a long headless run stop it cleanly: it exits 1 with a
/// "stopped" summary, keeps the CSV written so far and leaves a restart file.
#[test]
fn a_signal_stops_a_headless_run_and_keeps_its_outputs_and_restart_file() {
    for sig in ["INT", "TERM", "HUP"] {
        let out = tmp(&format!("signal-{sig}"));
        let child = esker()
            .args(["run", "--quiet", "--threads", "1", "--set", "stages[0].duration=1000", "--out"])
            .arg(&out)
            .arg(fixtures().join("pass.ron"))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // Wait until the run is writing samples.
        let csv = out.join("observables.csv");
        wait_for_rows(&csv, 5);
        let ok = Command::new("kill").arg(format!("-{sig}")).arg(child.id().to_string()).status().unwrap();
        assert!(ok.success());
        let o = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "SIG{sig}: {stderr}");
        assert!(stderr.contains(&format!("SIG{sig}")) && stderr.contains("stopped at t ="), "SIG{sig}: {stderr}");
        let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["status"], "stopped", "SIG{sig}");
        let t = summary["time"].as_f64().unwrap();
        assert!(t > 0.0 && t < 1000.0, "SIG{sig}: stopped at {t}");
        assert!(std::fs::read_to_string(&csv).unwrap().lines().count() >= 5);
        assert!(out.join("restart.esk").exists(), "SIG{sig}: no restart file");
    }
}

/// `nohup esker run ...`: a SIGHUP that was ignored when esker started stays ignored (the
/// run goes on after the SSH session ends); SIGINT still stops it cleanly.
#[test]
fn an_ignored_hangup_stays_ignored() {
    let out = tmp("nohup");
    let cmd = format!(
        "trap '' HUP; exec '{}' run --quiet --threads 1 --set 'stages[0].duration=1000' --out '{}' '{}'",
        env!("CARGO_BIN_EXE_esker"),
        out.display(),
        fixtures().join("pass.ron").display()
    );
    let mut child = Command::new("sh").arg("-c").arg(&cmd).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped()).spawn().unwrap();
    let csv = out.join("observables.csv");
    let lines = || std::fs::read_to_string(&csv).map(|s| s.lines().count()).unwrap_or(0);
    wait_for_rows(&csv, 5);
    let pid = child.id().to_string();
    assert!(Command::new("kill").args(["-HUP", &pid]).status().unwrap().success());
    std::thread::sleep(std::time::Duration::from_millis(500));
    assert!(child.try_wait().unwrap().is_none(), "an ignored SIGHUP ended the run");
    let before = lines();
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(lines() > before, "the run stopped sampling after an ignored SIGHUP");
    assert!(Command::new("kill").args(["-INT", &pid]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("restart.esk").exists());
}

/// A stopped run continues with `esker run --resume` and ends exactly as the same run
/// without the interruption: the same CSV rows, bit for bit, and the same final state.
#[test]
fn a_stopped_run_resumes_to_the_same_bits_as_an_uninterrupted_one() {
    let scene = fixtures().join("pass.ron");
    let set = ["--set", "stages[0].duration=0.4", "--set", "output.interval=0.001"];
    let whole = tmp("resume-whole");
    let o = esker().args(["run", "--quiet", "--threads", "1"]).args(set).arg("--out").arg(&whole).arg(&scene).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!whole.join("restart.json").exists(), "a finished run leaves nothing to resume");

    let cut = tmp("resume-cut");
    let csv = cut.join("observables.csv");
    run_and_interrupt(&["--threads", "2", set[0], set[1], set[2], set[3]], &cut, &scene, 20);
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(cut.join("summary.json")).unwrap()).unwrap();
    let t_stop = summary["time"].as_f64().unwrap();
    assert!(summary["status"] == "stopped" && t_stop < 0.4, "{summary}");
    assert!(cut.join("restart.json").exists(), "a stop leaves a resumable checkpoint");

    // Other overrides (here the lattice's seed; only stop rules may change): refused,
    // nothing lost.
    let o = esker().args(["run", "--quiet", "--resume", "--set", "seed=99"]).args(set).arg("--out").arg(&cut).arg(&scene).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("another scenario or other overrides") && err.contains("stop rules"), "{err}");
    assert!(cut.join("restart.json").exists());

    let o = esker().args(["run", "--quiet", "--resume", "--threads", "1"]).args(set).arg("--out").arg(&cut).arg(&scene).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = std::fs::read_to_string(whole.join("observables.csv")).unwrap();
    let b = std::fs::read_to_string(&csv).unwrap();
    assert!(a.lines().count() > 300, "{} rows", a.lines().count());
    assert_eq!(a, b, "the resumed CSV differs from the uninterrupted run's");
    let fin = |d: &Path| -> serde_json::Value {
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()["final"].clone()
    };
    assert_eq!(fin(&whole), fin(&cut));
    assert_eq!(std::fs::read(whole.join("restart.esk")).unwrap(), std::fs::read(cut.join("restart.esk")).unwrap(), "final states differ");
    assert!(!cut.join("restart.json").exists());
    // Finished: nothing to resume.
    let o = esker().args(["run", "--quiet", "--resume"]).args(set).arg("--out").arg(&cut).arg(&scene).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("nothing to resume"));
}

/// A stopped run resumes with other stop rules (a longer stage, a steady test): it ends
/// as the run that had them from the start, bit for bit, and its summary carries that
/// run's scenario key (so `esker prepare --adopt` sees the rules it stopped by).
#[test]
fn a_stopped_run_resumes_with_other_stop_rules() {
    let scene = fixtures().join("pass.ron");
    let long = ["--set", "stages[0].duration=0.3", "--set", "output.interval=0.001"];
    let whole = tmp("stop-rules-whole");
    let o = esker().args(["run", "--quiet", "--threads", "1"]).args(long).arg("--out").arg(&whole).arg(&scene).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // Started for 100 s with a steady test that never holds, stopped early...
    let cut = tmp("stop-rules-cut");
    let steady = r#"stages[0].steady={"window": 0.1, "min_time": 0.0, "tolerances": [["kinetic_energy", 0.0]]}"#;
    let args = ["--threads", "1", "--set", "stages[0].duration=100", "--set", "output.interval=0.001", "--set", steady];
    run_and_interrupt(&args, &cut, &scene, 20);
    // ... and resumed with the whole run's rules: 0.3 s, no steady test.
    let o = esker().args(["run", "--quiet", "--resume", "--threads", "2"]).args(long).arg("--out").arg(&cut).arg(&scene).output().unwrap();
    assert!(o.status.success(), "a resume with other stop rules was refused: {}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(whole.join("observables.csv")).unwrap(),
        std::fs::read_to_string(cut.join("observables.csv")).unwrap(),
        "the resumed CSV differs from the run that had the rules from the start"
    );
    assert_eq!(std::fs::read(whole.join("restart.esk")).unwrap(), std::fs::read(cut.join("restart.esk")).unwrap(), "final states differ");
    let key = |d: &Path| -> serde_json::Value {
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()["key"].clone()
    };
    assert!(key(&whole).is_string());
    assert_eq!(key(&whole), key(&cut), "the summary does not carry the rules the run stopped by");
}

/// Runs `esker run --quiet ARGS --out OUT SCENE`, interrupts it (SIGINT) once its CSV
/// has `rows` rows and asserts that it stopped with exit status 1.
fn run_and_interrupt(args: &[&str], out: &Path, scene: &Path, rows: usize) {
    let mut child = esker()
        .args(["run", "--quiet"])
        .args(args)
        .arg("--out")
        .arg(out)
        .arg(scene)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    wait_for_rows(&out.join("observables.csv"), rows);
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    assert_eq!(child.wait().unwrap().code(), Some(1));
}

/// Runs `scene` whole and again stopped (SIGINT) after `rows` CSV rows and resumed on
/// another thread count; asserts both end with the same CSV and final state. Returns
/// the stopped run's restart.json as it was at the stop.
fn stop_resume_matches(scene: &Path, name: &str, rows: usize) -> String {
    let whole = tmp(&format!("{name}-whole"));
    let o = esker().args(["run", "--quiet", "--threads", "1"]).arg("--out").arg(&whole).arg(scene).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cut = tmp(&format!("{name}-cut"));
    run_and_interrupt(&["--threads", "1"], &cut, scene, rows);
    let progress = std::fs::read_to_string(cut.join("restart.json")).unwrap();
    let o = esker().args(["run", "--quiet", "--resume", "--threads", "2"]).arg("--out").arg(&cut).arg(scene).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(whole.join("observables.csv")).unwrap(),
        std::fs::read_to_string(cut.join("observables.csv")).unwrap(),
        "the resumed CSV differs from the uninterrupted run's"
    );
    assert_eq!(std::fs::read(whole.join("restart.esk")).unwrap(), std::fs::read(cut.join("restart.esk")).unwrap(), "final states differ");
    progress
}

/// A run stopped in a stage where some observables are not available (NaN, which JSON
/// cannot hold) resumes too: its checkpoint used to be unreadable.
#[test]
fn a_run_stopped_where_observables_are_nan_resumes() {
    let progress = stop_resume_matches(&fixtures().join("two-stage.ron"), "nan", 20);
    let p: serde_json::Value = serde_json::from_str(&progress).unwrap();
    assert_eq!(p["stage_index"], 0, "stopped in the first stage: {progress}");
    assert!(progress.contains("null"), "the first stage has no wall observables: {progress}");
}

/// Modules whose observables derive from grain flags (frozen-layers) report the same
/// after a resume: `frozen_grains` used to read 0.
#[test]
fn a_resumed_run_reports_its_frozen_grains() {
    stop_resume_matches(&fixtures().join("frozen.ron"), "frozen", 20);
}

/// A run killed outright (power cut, OOM killer) resumes from its last periodic
/// checkpoint and still ends with the uninterrupted run's bits.
#[test]
fn a_killed_run_resumes_from_its_periodic_checkpoint() {
    let scene = fixtures().join("pass.ron");
    let set = ["--set", "stages[0].duration=0.3", "--set", "output.interval=0.001", "--set", "output.checkpoint_interval=0.02"];
    let whole = tmp("kill-whole");
    let o = esker().args(["run", "--quiet", "--threads", "1"]).args(set).arg("--out").arg(&whole).arg(&scene).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cut = tmp("kill-cut");
    let mut child = esker()
        .args(["run", "--quiet", "--threads", "1"])
        .args(set)
        .arg("--out")
        .arg(&cut)
        .arg(&scene)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while !cut.join("restart.json").exists() {
        assert!(started.elapsed().as_secs() < 60, "no periodic checkpoint");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!cut.join("summary.json").exists() || cut.join("restart.json").exists());
    let o = esker().args(["run", "--quiet", "--resume", "--threads", "2"]).args(set).arg("--out").arg(&cut).arg(&scene).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("resuming"), "{err}");
    assert_eq!(
        std::fs::read_to_string(whole.join("observables.csv")).unwrap(),
        std::fs::read_to_string(cut.join("observables.csv")).unwrap(),
        "the resumed CSV differs from the uninterrupted run's"
    );
    assert_eq!(std::fs::read(whole.join("restart.esk")).unwrap(), std::fs::read(cut.join("restart.esk")).unwrap(), "final states differ");
}

/// A corrupt checkpoint is refused with a message naming the file; the outputs of the
/// interrupted run stay as they were.
#[test]
fn a_corrupt_checkpoint_is_refused_and_nothing_is_overwritten() {
    let scene = fixtures().join("pass.ron");
    let out = tmp("corrupt-resume");
    let mut child = esker()
        .args(["run", "--quiet", "--threads", "1", "--set", "stages[0].duration=1000", "--out"])
        .arg(&out)
        .arg(&scene)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let csv = out.join("observables.csv");
    wait_for_rows(&csv, 5);
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    child.wait().unwrap();
    let before = std::fs::read(&csv).unwrap();
    let resume = || {
        esker()
            .args(["run", "--quiet", "--resume", "--set", "stages[0].duration=1000", "--out"])
            .arg(&out)
            .arg(&scene)
            .output()
            .unwrap()
    };
    let json = out.join("restart.json");
    let good = std::fs::read_to_string(&json).unwrap();
    std::fs::write(&json, &good[..good.len() / 2]).unwrap();
    let o = resume();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("restart.json") && err.contains("not a run checkpoint"), "{err}");
    // A damaged model file: the checksum catches it.
    std::fs::write(&json, &good).unwrap();
    let esk = out.join("restart.esk");
    let mut bytes = std::fs::read(&esk).unwrap();
    let k = bytes.len() - 3;
    bytes[k] ^= 0xff;
    std::fs::write(&esk, &bytes).unwrap();
    let o = resume();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("restart.esk") && err.contains("corrupt"), "{err}");
    assert_eq!(std::fs::read(&csv).unwrap(), before, "a refused resume must not touch the CSV");
}

/// `esker plot` draws a run's observables against time; an unknown observable or a folder
/// without a CSV is an error that names the file (and lists what there is).
#[test]
fn plot_draws_observables_of_a_finished_run() {
    let out = tmp("plot-run");
    let o = esker().args(["run", "--quiet"]).arg("--out").arg(&out).arg(fixtures().join("pass.ron")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let figs = tmp("plot-figs");
    let o = esker().arg("plot").arg(&out).args(["kinetic_energy", "max_overlap", "--out"]).arg(&figs).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for n in ["kinetic_energy", "max_overlap"] {
        let png = std::fs::read(figs.join(format!("{n}.png"))).unwrap();
        assert!(png.len() > 1000 && png.starts_with(b"\x89PNG"), "{n}.png is not a PNG");
    }
    let o = esker().arg("plot").arg(&out).arg("channel_widht").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("observables.csv") && err.contains("`channel_widht`") && err.contains("kinetic_energy"), "{err}");
    let o = esker().arg("plot").arg(tmp("plot-nothing")).arg("kinetic_energy").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("observables.csv"), "{err}");
}

/// `esker width` measures a run's final state with the channel-width module's own code:
/// the default definition gives the run's final `channel_width` bit for bit; on a flank
/// of known column heights (tui/tests/cli/flank.csv, a few steps under the ice wall) W
/// is the count of columns whose top lies below the wall by more than the threshold;
/// W is a whole number of bins on each side, a deeper threshold never widens the channel,
/// one deeper than the channel closes it, and bad lengths or a folder without a state are
/// refused with the value or the file named.
#[test]
fn width_remeasures_a_final_state_and_the_default_is_the_runs_own() {
    let out = tmp("width");
    let o = esker().args(["run", "--quiet", "--threads", "1", "--out"]).arg(&out).arg(fixtures().join("flank.ron")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let recorded = summary["final"]["channel_width"].as_f64().unwrap();
    // The flank's column tops (m), from the fixture: the grains move micrometres in 1 ms.
    let mut tops = std::collections::BTreeMap::<i64, f64>::new();
    for l in std::fs::read_to_string(fixtures().join("flank.csv")).unwrap().lines().filter(|l| !l.starts_with('#')).skip(1) {
        let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
        let top = tops.entry((v[0] * 1e3).round() as i64).or_insert(0.0);
        *top = top.max(v[2] + v[3]);
    }
    let wall = tops.values().cloned().fold(0.0, f64::max);
    let column = 0.02;
    let expected = |t: f64| 2.0 * column * tops.values().filter(|&&top| top < wall - t).count() as f64;
    let csv = out.join("width.csv");
    let o = esker()
        .arg("width")
        .arg(&out)
        .args(["--bin-width", "1d,0.5d", "--depth-threshold", "0.5d,1d,1.5d,2.5d,100", "--csv"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("restart.esk: 290 grains") && stdout.contains("W [m]"), "{stdout}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap_or_else(|| panic!("no column {n}: {header:?}"));
    let rows: Vec<Vec<f64>> = text.lines().skip(1).map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 10, "2 bin widths × 5 thresholds");
    let get = |r: &Vec<f64>, n: &str| r[col(n) - 1];
    // The default pair (1d, 1d) is the run's own number, bit for bit.
    assert_eq!(get(&rows[1], "channel_width_m"), recorded);
    let reference = get(&rows[0], "reference_m");
    assert!((reference - wall).abs() < 1e-4, "the ice wall sits on the highest grain: {reference} m, tops {wall} m");
    // Thresholds between whole grains: the columns below the wall by more than t.
    for (k, t) in [(0, 0.5), (2, 1.5), (3, 2.5)] {
        let w = get(&rows[k], "channel_width_m");
        assert!((w - expected(t * column)).abs() < 1e-9, "threshold {t} d: W = {w}, columns give {}", expected(t * column));
    }
    assert!(expected(0.5 * column) > expected(2.5 * column), "a flank, not a step");
    for bins in rows.chunks(5) {
        let w: Vec<f64> = bins.iter().map(|r| get(r, "channel_width_m")).collect();
        assert!(w.windows(2).all(|p| p[1] <= p[0]), "a deeper threshold widened the channel: {w:?}");
        assert_eq!(w[4], 0.0, "a threshold of 100 m leaves no open bin");
        for r in bins {
            let n = get(r, "channel_width_m") / (2.0 * get(r, "bin_width_m"));
            assert!((n - n.round()).abs() < 1e-9, "W is not a whole number of bins per side: {n}");
        }
    }
    // Refusals name what is wrong.
    let o = esker().args(["width", "--depth-threshold", "abc"]).arg(&out).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("`abc` is not a length"));
    let empty = tmp("width-empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = esker().arg("width").arg(&empty).output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("restart.esk") && e.contains("cannot read"), "{e}");
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&empty);
}
