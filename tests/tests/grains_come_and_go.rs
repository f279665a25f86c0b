//! Grains that leave through the box's open faces (`domain.open_faces`): the scenes of
//! tests/scenarios/open/ run through the runner; the removed grains are counted
//! (`grains_lost`, summary.json), a face not declared open still stops the run, and a
//! stopped run resumes to the bits of a straight one.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use esker_core::assemble::build_model;
use esker_core::dem::DemScene;
use esker_core::grains::GrainFlags;
use glam::DVec3;
use esker_core::runner::{CheckpointSpec, Control, Executor, Observer, RunInfo, RunOutcome, RunStatus, Sample};

fn scene(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join("open").join(file)
}

fn fresh_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("grains-come-and-go").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Asks the run to stop once it has seen `after` samples.
struct StopAfter {
    control: Arc<Control>,
    after: usize,
    seen: usize,
}

impl Observer for StopAfter {
    fn on_start(&mut self, _info: &RunInfo) -> std::io::Result<()> {
        Ok(())
    }
    fn on_sample(&mut self, _s: &Sample<'_>) -> std::io::Result<()> {
        self.seen += 1;
        if self.seen == self.after {
            self.control.stop();
        }
        Ok(())
    }
}

/// What a run left: its outcome, the scene's final grains and the files.
struct Ran {
    outcome: RunOutcome,
    grains: usize,
    lost: u64,
    /// Position and velocity of every grain that is not fixed, m and m/s.
    free: Vec<(DVec3, DVec3)>,
    dir: PathBuf,
    wall_s: f64,
}

impl Ran {
    fn file(&self, name: &str) -> Vec<u8> {
        std::fs::read(self.dir.join(name)).unwrap_or_else(|e| panic!("{}: {e}", self.dir.join(name).display()))
    }
    fn error(&self) -> Option<&str> {
        match &self.outcome.status {
            RunStatus::Failed(e) => Some(e),
            _ => None,
        }
    }
    fn final_value(&self, name: &str) -> f64 {
        self.outcome.final_value(name).unwrap_or_else(|| panic!("no final `{name}`"))
    }
    /// The samples of one column of observables.csv (empty cells left out).
    #[allow(dead_code)]
    fn series(&self, name: &str) -> Vec<f64> {
        let text = String::from_utf8(self.file("observables.csv")).unwrap();
        let mut lines = text.lines();
        let col = lines.next().unwrap().split(',').position(|c| c == name).unwrap_or_else(|| panic!("no column {name}"));
        lines.filter_map(|l| l.split(',').nth(col).and_then(|v| v.parse().ok())).collect()
    }
}

/// Runs `file` with the `--set` overrides `sets` on `threads` threads into `dir`, with
/// checkpoints as `esker run` takes them; `resume` continues the run in `dir`, and
/// `stop_after` stops the run after that many samples.
fn run_in(file: &str, sets: &[&str], threads: usize, dir: &Path, resume: bool, stop_after: Option<usize>) -> Ran {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let loaded = esker_core::scenario::load(&scene(file), &esker_tests::registry(), &sets).expect("loads");
        let spec = CheckpointSpec {
            dir: dir.to_path_buf(),
            interval_s: None,
            resume,
            key: esker_core::prepare::run_key(&loaded).unwrap(),
            scenario_key: esker_core::prepare::cache_key(&loaded).unwrap(),
        };
        let model = build_model(&loaded).expect("builds");
        let mut ex = Executor::new(model, loaded.scenario.clone(), Some(dir.to_path_buf())).with_checkpoints(spec);
        if let Some(after) = stop_after {
            let control = ex.control();
            ex.observe(Box::new(StopAfter { control, after, seen: 0 }));
        }
        let started = std::time::Instant::now();
        let outcome = ex.run();
        let wall_s = started.elapsed().as_secs_f64();
        let s = ex.model().as_any().and_then(|a| a.downcast_ref::<DemScene>()).expect("a grain scene");
        let g = &s.world.grains;
        let free = (0..g.len()).filter(|&k| !g.flags[k].has(GrainFlags::FIXED)).map(|k| (g.position[k], g.velocity[k])).collect();
        Ran { outcome, grains: g.len(), lost: s.grains_lost(), free, dir: dir.to_path_buf(), wall_s }
    })
}

#[test]
fn a_collapsing_column_spills_over_an_open_face_and_reports_the_grains_lost() {
    let r = run_in("spill.ron", &[], 2, &fresh_dir("spill"), false, None);
    assert_eq!(r.outcome.status, RunStatus::Completed, "{:?}", r.outcome.status);
    let lost = r.final_value("grains_lost");
    assert!(lost >= 10.0, "only {lost} grains spilled over the open face");
    assert_eq!(lost as u64, r.lost);
    assert_eq!(r.grains as f64 + lost, 144.0, "grains kept + lost = the column's 144");
    assert_eq!(r.final_value("grains"), r.grains as f64);
    let summary: serde_json::Value = serde_json::from_slice(&r.file("summary.json")).unwrap();
    assert_eq!(summary["grains_lost"].as_f64(), Some(lost), "summary.json: {summary}");
    assert_eq!(summary["final"]["grains_lost"].as_f64(), Some(lost));
    let csv = String::from_utf8(r.file("observables.csv")).unwrap();
    assert!(csv.lines().next().unwrap().contains(",neighbor_rebuilds,grains,grains_lost,"), "{}", csv.lines().next().unwrap());
    eprintln!("spill: {lost} of 144 grains lost through x+, {} remain", r.grains);
}

#[test]
fn a_grain_leaving_through_a_face_not_declared_open_still_stops_the_run() {
    // The same column with only x- open: the spill over x+ is an error, as without
    // open faces.
    for open in [r#"domain.open_faces=["x-"]"#, "domain.open_faces=[]"] {
        let r = run_in("spill.ron", &[open, r#"modules.lateral-walls.faces=["y-", "y+", "z-"]"#], 1, &fresh_dir("closed"), false, None);
        let e = r.error().unwrap_or_else(|| panic!("{open}: a grain left through a closed face without an error"));
        assert!(e.contains("left the domain") && e.contains("close the box with walls"), "{open}: {e}");
    }
}

#[test]
fn open_faces_are_checked_with_the_field_named() {
    let reg = esker_tests::registry();
    for (set, want) in [
        (r#"domain.open_faces=["x+", "w+"]"#, "unknown face `w+`"),
        (r#"domain.open_faces=["x+", "x+"]"#, "listed twice"),
        (r#"domain.periodic=[true, false, false]"#, "periodic axis"),
    ] {
        let e = esker_core::scenario::load(&scene("spill.ron"), &reg, &[set.to_string()]).expect_err(set).to_string();
        assert!(e.contains(want) && e.contains("domain.open_faces["), "{set}: {e}");
    }
}

/// A spill stopped halfway and resumed ends with the bits of a straight run.
#[test]
fn a_spill_resumes_to_the_bits_of_a_straight_run() {
    let straight = run_in("spill.ron", &[], 2, &fresh_dir("spill-straight"), false, None);
    let dir = fresh_dir("spill-resumed");
    let stopped = run_in("spill.ron", &[], 2, &dir, false, Some(60));
    assert_eq!(stopped.outcome.status, RunStatus::Stopped);
    assert!(stopped.lost > 0 && stopped.lost < straight.lost, "stopped with {} of {} lost", stopped.lost, straight.lost);
    let resumed = run_in("spill.ron", &[], 2, &dir, true, None);
    assert_eq!(resumed.lost, straight.lost);
    assert!(straight.file("restart.esk") == resumed.file("restart.esk"), "spill: restart.esk differs after a resume");
    assert!(straight.file("observables.csv") == resumed.file("observables.csv"), "spill: observables.csv differs after a resume");
}
