//! Grains that leave through the box's open faces (`domain.open_faces`) and grains poured
//! into a running scene (the `pour` module): the scenes of tests/scenarios/open/ run
//! through the runner; the removed grains are counted (`grains_lost`, summary.json), a
//! face not declared open still stops the run, a heap poured on a rough base comes to
//! rest, and both kinds of scene resume from a stop to the bits of a straight run and
//! give the same bits on 1 and 2 threads.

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

/// The pour and an open face, stopped and resumed, end with the bits of a straight run;
/// the pour's scene gives the same bits on 1 and 2 threads.
#[test]
fn pouring_and_spilling_resume_to_the_bits_of_a_straight_run() {
    // The heap's first 0.3 s (about 1,200 grains poured onto the 1,600 of the base: more
    // than a grain chunk), with the far x+ face open.
    let short = ["stages[0].duration=0.3", r#"domain.open_faces=["x+"]"#];
    let straight = run_in("heap.ron", &short, 2, &fresh_dir("pour-straight"), false, None);
    assert_eq!(straight.outcome.status, RunStatus::Completed, "{:?}", straight.outcome.status);
    assert!(straight.final_value("grains_poured") > 1000.0);
    let dir = fresh_dir("pour-resumed");
    let stopped = run_in("heap.ron", &short, 2, &dir, false, Some(3));
    assert_eq!(stopped.outcome.status, RunStatus::Stopped, "{:?}", stopped.outcome.status);
    let resumed = run_in("heap.ron", &short, 2, &dir, true, None);
    assert_eq!(resumed.outcome.status, RunStatus::Completed, "{:?}", resumed.outcome.status);
    assert!(straight.file("restart.esk") == resumed.file("restart.esk"), "restart.esk differs after a resume");
    assert!(straight.file("observables.csv") == resumed.file("observables.csv"), "observables.csv differs after a resume");
    let one = run_in("heap.ron", &short, 1, &fresh_dir("pour-one-thread"), false, None);
    assert!(straight.file("restart.esk") == one.file("restart.esk"), "1 and 2 threads differ");

    // The spill, stopped halfway.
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

/// Issue: "grains cannot be poured into a running scene, so a heap cannot be built".
/// 5,000 grains poured on a rough base (tests/scenarios/open/heap.ron) form a heap, higher
/// at its axis than at its foot, and come to rest.
#[test]
fn a_heap_poured_from_five_thousand_grains_on_a_rough_base_forms_and_comes_to_rest() {
    let r = run_in("heap.ron", &[], 2, &fresh_dir("heap"), false, None);
    assert_eq!(r.outcome.status, RunStatus::Completed, "{:?}", r.outcome.status);
    assert_eq!(r.final_value("grains_poured"), 5000.0);
    assert_eq!(r.final_value("grains_not_placed"), 0.0);
    assert_eq!(r.free.len(), 5000);
    assert_eq!(r.grains, 5000 + 1444, "poured + base");
    // At rest: the kinetic energy fell three orders of magnitude below its peak during
    // the pour, and the median grain moves slower than 1 mm/s.
    let ke = r.series("kinetic_energy");
    let peak = ke.iter().cloned().fold(0.0, f64::max);
    let last = *ke.last().unwrap();
    let mut speed: Vec<f64> = r.free.iter().map(|(_, v)| v.length()).collect();
    speed.sort_by(f64::total_cmp);
    let median = speed[speed.len() / 2];
    // A heap: on the base (no grain fell through it), centred under the pour, its top
    // more than five grain diameters high, its axis higher than its foot.
    let axis = DVec3::new(0.494, 0.494, 0.0);
    let off = |x: DVec3| ((x - axis) * DVec3::new(1.0, 1.0, 0.0)).length();
    let mean_z = |lo: f64, hi: f64| {
        let z: Vec<f64> = r.free.iter().filter(|(x, _)| (lo..hi).contains(&off(*x))).map(|(x, _)| x.z).collect();
        (z.iter().sum::<f64>() / z.len().max(1) as f64, z.len())
    };
    let (z_axis, n_axis) = mean_z(0.0, 0.05);
    let (z_foot, n_foot) = mean_z(0.30, 0.40);
    let top = r.free.iter().filter(|(x, _)| off(*x) < 0.05).map(|(x, _)| x.z).fold(0.0, f64::max);
    let lowest = r.free.iter().map(|(x, _)| x.z).fold(f64::INFINITY, f64::min);
    let mut reach: Vec<f64> = r.free.iter().map(|(x, _)| off(*x)).collect();
    reach.sort_by(f64::total_cmp);
    let r90 = reach[reach.len() * 9 / 10];
    eprintln!(
        "heap: {:.1} s wall; KE peak {peak:.3e} J, final {last:.3e} J; median speed {median:.2e} m/s; top {top:.3} m on the axis, mean z {z_axis:.3} m on the axis ({n_axis}), {z_foot:.3} m at 0.30-0.40 m ({n_foot}); 90 % within {r90:.3} m",
        r.wall_s
    );
    assert!(last < 1e-3 * peak, "not at rest: KE {last:.3e} J against a peak of {peak:.3e} J");
    assert!(median < 1e-3, "not at rest: median speed {median:.2e} m/s");
    // (A grain nestled in a hollow of the base sits at z ≥ 14.8 mm; one on the floor under
    // it at z = r ≤ 11 mm.)
    assert!(lowest > 0.013, "a grain fell through the base (z = {lowest:.4} m)");
    assert!(top > 0.1, "no heap: its top on the axis at {top:.3} m");
    assert!(z_axis > z_foot + 0.03, "not a heap: a mean height of {z_axis:.3} m on the axis, {z_foot:.3} m at its foot");
    assert!(r90 < 0.45, "spread out: 90 % of the grains within {r90:.3} m of the axis");
}
