//! The dry channel's pieces: flank failure against the angle of repose, the channel-width
//! observer on a hand-built geometry, and the preparation cache.

use std::path::{Path, PathBuf};

use esker_channel_width::{ChannelWidth, ChannelWidthParams};
use esker_core::assemble::build_model;
use esker_core::prepare::cache_path;
use esker_core::dem::DemScene;
use esker_core::geometry::{Domain, Wall, WallMotion};
use esker_core::grains::GrainSet;
use esker_core::plugin::World;
use esker_core::runner::{Executor, RunStatus};
use glam::DVec3;

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios")
}

/// What a flank run did: its face's slope before and after, and the transport.
struct Flank {
    /// Least-squares slope angle of the sediment surface over the face, degrees, at the
    /// start and at the end.
    angle0: f64,
    angle1: f64,
    /// Flank grains (started above the foot), and how many moved more than one mean
    /// diameter (0.02 m) towards the channel (+x).
    grains: usize,
    moved: usize,
}

/// Surface height (highest grain top) in 0.02 m x-bins over [x0, x1], and the
/// least-squares slope angle of it against x, degrees (positive: falling towards +x).
fn surface_angle(x: &[DVec3], r: &[f64], x0: f64, x1: f64) -> f64 {
    let bin = 0.02;
    let nb = ((x1 - x0) / bin).floor() as usize;
    let mut top = vec![f64::NEG_INFINITY; nb];
    for i in 0..x.len() {
        if x[i].x >= x0 && x[i].x < x0 + nb as f64 * bin {
            let k = ((x[i].x - x0) / bin) as usize;
            top[k] = top[k].max(x[i].z + r[i]);
        }
    }
    let pts: Vec<(f64, f64)> = (0..nb).filter(|&k| top[k].is_finite()).map(|k| (x0 + (k as f64 + 0.5) * bin, top[k])).collect();
    let n = pts.len() as f64;
    let (mx, mz) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let sxz: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - mz)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    (-sxz / sxx).atan().to_degrees()
}

/// Runs a flank scene with a face of `angle` degrees whose foot is at `foot_x` (foot_z =
/// 0.03 m), and measures the face over its initial extent, crest to foot.
fn run_flank(file: &str, angle: f64, foot_x: f64) -> Flank {
    let path = scenarios().join("flank").join(file);
    let sets = [format!("grains.cut.angle={angle}"), format!("grains.cut.foot_x={foot_x}")];
    let loaded = esker_core::scenario::load(&path, &esker_tests::registry(), &sets).expect("loads");
    let model = build_model(&loaded).expect("builds");
    let mut ex = Executor::new(model, loaded.scenario.clone(), None);
    let out = ex.run();
    assert_eq!(out.status, RunStatus::Completed);
    let scene = ex.model().as_any().and_then(|a| a.downcast_ref::<DemScene>()).expect("a DEM scene");
    let g = &scene.world.grains;
    let start: Vec<DVec3> = (0..g.len()).map(|i| g.position[i] - g.displacement[i]).collect();
    let flank: Vec<usize> = (0..g.len()).filter(|&i| start[i].z > 0.03).collect();
    assert!(flank.len() > 50, "no flank in {file}");
    let crest_z = (0..g.len()).map(|i| start[i].z + g.radius[i]).fold(0.0, f64::max);
    // The face spans crest to foot; measure over it and one bin beyond each end.
    let crest_x = foot_x - (crest_z - 0.03) / angle.to_radians().tan();
    let (x0, x1) = (crest_x - 0.02, foot_x + 0.02);
    assert!(x1 - x0 >= 0.06, "{file}: the {angle}° face spans only [{x0}, {x1}] m");
    let angle0 = surface_angle(&start, &g.radius, x0, x1);
    let angle1 = surface_angle(&g.position, &g.radius, x0, x1);
    let moved = flank.iter().filter(|&&i| g.displacement[i].x > 0.02).count();
    eprintln!(
        "{file}: {angle}° face over x in [{x0:.3}, {x1:.3}] m: surface slope {angle0:.1}° -> {angle1:.1}°; {moved} of {} flank grains moved > 1 d towards the channel",
        flank.len()
    );
    Flank { angle0, angle1, grains: flank.len(), moved }
}

#[test]
fn a_flank_steeper_than_the_angle_of_repose_fails_and_a_gentle_one_stands() {
    // Faces cut at 45° and 15° bracket the repose angle of μ = 0.5 spheres in this model:
    // 45° and 60° faces both relax to 27-28°, a 35° face barely moves (28.8° -> 25.8°
    // measured), so 35° is too close to bracket it. Both carry only their own weight
    // (under N > 0 even a gentle flank yields at its crest, which is the N sweep's subject).
    // The surface (highest grain tops in 0.02 m bins) of the cut face is measured over it
    // and a bin beyond each end: the steep one above the repose band, the gentle one below.
    let steep = run_flank("steep.ron", 45.0, 0.62);
    assert!(steep.angle0 > 35.0, "the steep face is cut at {:.1}°", steep.angle0);
    // Failure: the steep face slumps by more than 8° to a slope in the repose band.
    assert!(
        steep.angle1 < steep.angle0 - 8.0 && (20.0..=32.0).contains(&steep.angle1),
        "steep flank: its face went from {:.1}° to {:.1}° (expected a slump to 20-32°)",
        steep.angle0,
        steep.angle1
    );
    let gentle = run_flank("gentle.ron", 15.0, 0.62);
    assert!(gentle.angle0 < 18.0, "the gentle face is cut at {:.1}°", gentle.angle0);
    // Stability: the gentle face only settles: by less than 4° and by less than half the
    // steep face's slump, with fewer than 2 % of its grains sliding a diameter (a few
    // surface grains settle; which ones depends on the last bits of the trajectory:
    // 0 of 434 under the earlier summation order, 4 of 434 (0.9 %, 13.4° -> 10.7°)
    // under the kernel's cell order, against 15 of 549 and 12° on the steep face).
    let (slump, settle) = (steep.angle0 - steep.angle1, gentle.angle0 - gentle.angle1);
    assert!(
        settle.abs() < 4.0 && settle < 0.5 * slump,
        "gentle flank: its face went from {:.1}° to {:.1}° (the steep one slumped {slump:.1}°)",
        gentle.angle0,
        gentle.angle1
    );
    assert!(
        (gentle.moved as f64) < 0.02 * gentle.grains as f64,
        "gentle flank: {} of {} grains slid more than a diameter, expected it to stand",
        gentle.moved,
        gentle.grains
    );
}

fn grain_row(g: &mut GrainSet, x0: f64, x1: f64, z: f64, r: f64) {
    let mut x = x0 + r;
    while x <= x1 - r + 1e-12 {
        g.push(DVec3::new(x, 0.05, z), r, 2600.0);
        x += 2.0 * r;
    }
}

#[test]
fn channel_width_matches_a_hand_built_geometry() {
    let r = 0.01;
    let mut g = GrainSet::new();
    // A bed of one layer over x in [0, 1] m, and a flank 10 layers high over [0, 0.4] m.
    // (The bed row is spaced at one radius so that no one-diameter bin is left empty.)
    let mut x = r;
    while x <= 1.0 - r + 1e-9 {
        g.push(DVec3::new(x, 0.05, r), r, 2600.0);
        x += r;
    }
    for k in 1..10 {
        grain_row(&mut g, 0.0, 0.4, r + 2.0 * r * k as f64, r);
    }
    let domain = Domain { lo: DVec3::ZERO, hi: DVec3::new(1.0, 0.1, 0.5), periodic: [false, true, false] };
    let mut world = World { grains: g, domain, ..Default::default() };
    let p = ChannelWidthParams::default();
    let bin = 2.0 * r;
    // Without an ice wall the reference is the flank crest: half-width 0.6 m, W = 1.2 m.
    let m = ChannelWidth::measure(&p, &world);
    assert!((m.width - 1.2).abs() <= 2.0 * bin + 1e-9, "W = {} m, expected 1.2 m", m.width);
    assert!((m.depth - 18.0 * r).abs() < 1e-9, "depth {} m (reference {})", m.depth, m.reference);
    // The cross-section: the open bins (x from the first bin past the flank to 1 m) lie
    // 18 r below the crest; the area is their extent × 18 r, doubled by the mirror.
    assert!((m.area - m.width * 18.0 * r).abs() < 1e-9, "area {} m², W × depth {}", m.area, m.width * 18.0 * r);
    // Without mirroring the width is the extent.
    let half = ChannelWidth::measure(&ChannelWidthParams { mirror: false, ..p.clone() }, &world);
    assert!((half.width - 0.6).abs() <= bin + 1e-9);
    // The ice wall is the reference when present; lowering it below the flank crest does
    // not change the open extent, raising the bed to it closes the channel.
    let mut wall = Wall::fixed("ice", DVec3::new(0.0, 0.0, -1.0), DVec3::new(0.0, 0.0, 0.2), 0.1);
    wall.motion = WallMotion::Dynamic { mass: 1.0 };
    world.walls.add(wall);
    let m = ChannelWidth::measure(&p, &world);
    assert!((m.width - 1.2).abs() <= 2.0 * bin + 1e-9 && (m.reference - 0.2).abs() < 1e-12);
    let k = world.walls.find("ice").unwrap();
    // Under the ice at z = 0.2 m the open bins are 0.2 − 2 r deep.
    assert!((m.area - m.width * (0.2 - 2.0 * r)).abs() < 1e-9, "area {} m² under the ice", m.area);
    // Infill: raise the bed surface of the channel's last 0.1 m by 5 r; the area shrinks by
    // exactly 2 × 0.1 m × 5 r, while W does not change.
    let before = m;
    grain_row(&mut world.grains, 0.9, 1.0, 6.0 * r, r);
    let filled = ChannelWidth::measure(&p, &world);
    assert_eq!(filled.width, before.width);
    assert!((before.area - filled.area - 2.0 * 0.1 * 5.0 * r).abs() < 1e-9, "area {} → {} m²", before.area, filled.area);
    world.walls.walls[k].offset = -0.03; // wall at z = 0.03, within a diameter of the bed
    assert_eq!(ChannelWidth::measure(&p, &world).width, 0.0);
    assert_eq!(ChannelWidth::measure(&p, &world).area, 0.0);
}

#[test]
fn the_preparation_cache_is_reused_and_invalidated() {
    let dir = std::env::temp_dir().join(format!("esker-cache-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let prep = r#"(
        name: "prep",
        grains: Some(Lattice((lo: (0.0, 0.0, 0.0), counts: (3, 3, 3), spacing: 0.025, radius: (0.008, 0.012)))),
        domain: Some((lo: (0.0, 0.0, 0.0), hi: (0.075, 0.075, 0.2))),
        modules: [(plugin: "hookean-coulomb"), (plugin: "gravity"), (plugin: "lateral-walls")],
        stages: [(name: "settle", duration: 0.002)],
        output: (interval: 0.001, fields: false),
    )"#;
    let main = r#"(
        name: "main",
        grains: Some(Prepared((scenario: "prep.ron"))),
        modules: [(plugin: "hookean-coulomb"), (plugin: "gravity"), (plugin: "lateral-walls")],
        stages: [(name: "run", duration: 0.0005)],
        output: (interval: 0.0005, fields: false),
    )"#;
    std::fs::write(dir.join("prep.ron"), prep).unwrap();
    std::fs::write(dir.join("main.ron"), main).unwrap();
    let reg = esker_tests::registry();
    let grains_of = |model: &dyn esker_core::model::Model| -> Vec<DVec3> {
        let s = model.as_any().and_then(|a| a.downcast_ref::<DemScene>()).unwrap();
        let mut v: Vec<(u32, DVec3)> = s.world.grains.id.iter().copied().zip(s.world.grains.position.iter().copied()).collect();
        v.sort_by_key(|p| p.0);
        v.into_iter().map(|p| p.1).collect()
    };
    let build = || {
        let l = esker_core::scenario::load(&dir.join("main.ron"), &reg, &[]).unwrap();
        build_model(&l).unwrap()
    };
    // First build: the preparation runs and is cached.
    let cache = cache_path(&dir.join("prep.ron"), &reg).unwrap();
    assert!(!cache.exists());
    let first = grains_of(&*build());
    assert!(cache.exists(), "no cache file at {}", cache.display());
    // Reuse: tamper with the cached state; a rebuild must read it, not recompute.
    let bytes = std::fs::read(&cache).unwrap();
    let payload = esker_core::dem::decode_checkpoint("dem", &bytes).unwrap();
    let mut world = esker_core::dem::world_from_checkpoint(payload).unwrap();
    for p in world.grains.position.iter_mut() {
        p.x += 1e-4;
    }
    let mut scene = DemScene::new(
        world,
        Box::new(esker_hookean_coulomb::HookeanCoulomb::new(Default::default())),
        vec![],
        vec![],
        Default::default(),
    );
    scene.world.time = 0.0;
    std::fs::write(&cache, esker_core::model::Model::checkpoint(&scene).unwrap()).unwrap();
    let second = grains_of(&*build());
    let shift = second[0].x - first[0].x;
    assert!((shift - 1e-4).abs() < 1e-9, "the cache was not reused (shift {shift:e})");
    // Invalidation: any change to the preparation changes the key and reruns it.
    std::fs::write(dir.join("prep.ron"), prep.replace("duration: 0.002", "duration: 0.003")).unwrap();
    let cache2 = cache_path(&dir.join("prep.ron"), &reg).unwrap();
    assert_ne!(cache, cache2);
    let third = grains_of(&*build());
    assert!(cache2.exists());
    assert!((third[0].x - second[0].x).abs() > 1e-6, "a changed preparation reused the stale cache");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The state of a scene after `steps` steps of its first stage, as checkpoint bytes.
fn state_after(model: &mut dyn esker_core::model::Model, stage: &esker_core::scenario::StageSpec, steps: u64) -> Vec<u8> {
    model.begin_stage(stage, 0).unwrap();
    model.advance(f64::INFINITY, steps).unwrap();
    model.checkpoint().unwrap()
}

/// A small preparation: 27 grains settle for 10 ms.
const PREP: &str = r#"(
    name: "prep",
    grains: Some(Lattice((lo: (0.0, 0.0, 0.0), counts: (3, 3, 3), spacing: 0.025, radius: (0.008, 0.012), jitter: 0.3))),
    domain: Some((lo: (0.0, 0.0, 0.0), hi: (0.075, 0.075, 0.2))),
    modules: [(plugin: "hookean-coulomb"), (plugin: "gravity"), (plugin: "lateral-walls")],
    stages: [(name: "settle", duration: 0.01)],
    output: (interval: 0.005, fields: false),
)"#;

/// An empty temporary folder for the test `name`.
fn fresh_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("esker-{name}-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn a_shipped_packing_replaces_the_preparation_bit_for_bit() {
    let dir = fresh_dir("packing");
    let prep = PREP;
    let main = r#"(
        name: "main",
        grains: Some(Prepared((scenario: "prep.ron"))),
        modules: [(plugin: "hookean-coulomb"), (plugin: "gravity"), (plugin: "lateral-walls"),
                  (plugin: "ice-wall", params: (normal_stress: 10e3))],
        stages: [(name: "run", duration: 0.01)],
        output: (interval: 0.005, fields: false),
    )"#;
    std::fs::write(dir.join("prep.ron"), prep).unwrap();
    std::fs::write(dir.join("main.ron"), main).unwrap();
    let reg = esker_tests::registry();
    let run = || {
        let l = esker_core::scenario::load(&dir.join("main.ron"), &reg, &[]).unwrap();
        let mut m = build_model(&l).unwrap();
        state_after(&mut *m, &l.scenario.stages[0], 500)
    };
    let cache = cache_path(&dir.join("prep.ron"), &reg).unwrap();
    let reference = run();
    assert!(cache.exists());

    // Ship the prepared grains, drop the cache: the scene reads the packing (the
    // preparation does not run again, so no cache appears) and steps to the same bits.
    let world = esker_core::assemble::prepared_world(&dir.join("prep.ron"), &reg).unwrap();
    let shipped = esker_core::prepare::packing_path(&dir.join("prep.ron"), &reg).unwrap();
    assert_eq!(shipped.parent().unwrap(), dir.join("packings"));
    std::fs::create_dir_all(shipped.parent().unwrap()).unwrap();
    let bytes = esker_core::prepare::encode_packing(&world).unwrap();
    std::fs::write(&shipped, &bytes).unwrap();
    std::fs::remove_file(&cache).unwrap();
    assert!(run() == reference, "the shipped packing gave other bits than the preparation");
    assert!(!cache.exists(), "the preparation ran although a shipped packing matched its key");

    // A corrupt packing is ignored (with a message) and the preparation runs again.
    let mut bad = bytes.clone();
    let k = bad.len() / 2;
    bad[k] ^= 0x40;
    std::fs::write(&shipped, &bad).unwrap();
    assert!(esker_core::prepare::decode_packing(&bad).is_err());
    assert!(run() == reference);
    assert!(cache.exists(), "a corrupt shipped packing was used instead of preparing again");

    // A changed preparation has another key: the old packing no longer applies.
    std::fs::write(dir.join("prep.ron"), prep.replace("duration: 0.01", "duration: 0.011")).unwrap();
    assert_ne!(esker_core::prepare::packing_path(&dir.join("prep.ron"), &reg).unwrap(), shipped);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every packing shipped with the repository's scenarios (`scenarios/prep/packings/`,
/// `scenarios/packings/`) belongs to the current text of its preparation (a stale one
/// would be dead weight that no run reads) and decodes; and the paper's relaxed packing
/// is among them.
#[test]
fn shipped_packings_match_their_preparations() {
    let reg = esker_tests::registry();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("scenarios");
    let mut checked = Vec::new();
    for dir in [root.join("prep"), root.clone()] {
        let Ok(entries) = std::fs::read_dir(dir.join("packings")) else { continue };
        for e in entries {
            let path = e.unwrap().path();
            if path.extension().and_then(|x| x.to_str()) != Some("packing") {
                continue;
            }
            let name = path.file_name().unwrap().to_str().unwrap().to_string();
            let scenario_name = name.rsplit_once('-').unwrap().0;
            let scenario = dir.join(format!("{scenario_name}.ron"));
            assert!(scenario.exists(), "{name}: no preparation {} for this packing", scenario.display());
            let expected = esker_core::prepare::packing_path(&scenario, &reg).unwrap();
            assert_eq!(
                expected.file_name().unwrap().to_str().unwrap(),
                name,
                "{name} is stale: {} changed (or esker's version); regenerate it with `esker prepare {} --ship` or delete it",
                scenario.display(),
                scenario.display()
            );
            let world = esker_core::prepare::decode_packing(&std::fs::read(&path).unwrap()).unwrap();
            assert!(!world.grains.is_empty(), "{name} holds no grains");
            checked.push(name);
        }
    }
    assert!(
        checked.iter().any(|n| n.starts_with("dry-channel-paper-relax-")),
        "the paper's relaxed packing is not shipped in {} (checked: {checked:?})",
        root.join("prep/packings").display()
    );
}

/// A completed `esker run` of a preparation scenario becomes its cache entry with the same
/// bytes as preparing it; a stopped run, a run of another text, another scenario or a
/// corrupt state is refused with the field named, and nothing is written.
#[test]
fn a_finished_run_is_adopted_as_the_preparation_bit_for_bit() {
    let dir = fresh_dir("adopt");
    let prep = PREP;
    let path = dir.join("prep.ron");
    std::fs::write(&path, prep).unwrap();
    let reg = esker_tests::registry();
    // Preparing it: the reference bytes.
    let cache = cache_path(&path, &reg).unwrap();
    esker_core::assemble::prepared_world(&path, &reg).unwrap();
    let reference = std::fs::read(&cache).unwrap();
    std::fs::remove_file(&cache).unwrap();

    // Running it as `esker run` does, into its own folder.
    let run = dir.join("run");
    let loaded = esker_core::scenario::load(&path, &reg, &[]).unwrap();
    let spec = esker_core::runner::CheckpointSpec {
        dir: run.clone(),
        interval_s: None,
        resume: false,
        key: esker_core::prepare::run_key(&loaded).unwrap(),
        scenario_key: esker_core::prepare::cache_key(&loaded).unwrap(),
    };
    let mut ex = Executor::new(build_model(&loaded).unwrap(), loaded.scenario.clone(), Some(run.clone())).with_checkpoints(spec);
    assert_eq!(ex.run().status, RunStatus::Completed);
    let summary = std::fs::read_to_string(run.join("summary.json")).unwrap();

    let refused = |why: &str| {
        let e = esker_core::prepare::adopt_run(&path, &run, &reg).expect_err(why).to_string();
        assert!(!cache.exists(), "{why}: a cache entry was written although adopting failed");
        e
    };
    // Stopped, not completed.
    std::fs::write(run.join("summary.json"), summary.replace("\"completed\"", "\"stopped\"")).unwrap();
    let e = refused("a stopped run");
    assert!(e.contains("summary.json") && e.contains("`status`") && e.contains("--resume"), "{e}");
    // Another scenario.
    std::fs::write(run.join("summary.json"), summary.replace("\"prep\"", "\"other\"")).unwrap();
    let e = refused("another scenario");
    assert!(e.contains("`scenario`") && e.contains("`other`"), "{e}");
    // No key (an older esker's summary).
    let no_key: String = summary.lines().filter(|l| !l.contains("\"key\"")).collect::<Vec<_>>().join("\n");
    std::fs::write(run.join("summary.json"), no_key).unwrap();
    let e = refused("a summary without key");
    assert!(e.contains("`key`") && e.contains("missing"), "{e}");
    std::fs::write(run.join("summary.json"), &summary).unwrap();
    // A corrupt state.
    let good = std::fs::read(run.join("restart.esk")).unwrap();
    let mut bad = good.clone();
    let k = bad.len() / 2;
    bad[k] ^= 0x10;
    std::fs::write(run.join("restart.esk"), &bad).unwrap();
    let e = refused("a corrupt restart.esk");
    assert!(e.contains("restart.esk"), "{e}");
    std::fs::write(run.join("restart.esk"), &good).unwrap();
    // The preparation's text changed since the run.
    std::fs::write(&path, prep.replace("duration: 0.01", "duration: 0.011")).unwrap();
    let e = esker_core::prepare::adopt_run(&path, &run, &reg).expect_err("a changed preparation").to_string();
    assert!(e.contains("`key`"), "{e}");
    std::fs::write(&path, prep).unwrap();

    // The real thing: the same bytes as preparing, and a scene reads it without preparing.
    let file = esker_core::prepare::adopt_run(&path, &run, &reg).unwrap();
    assert_eq!(file, cache);
    assert!(std::fs::read(&cache).unwrap() == reference, "the adopted run differs from the prepared state");
    let _ = std::fs::remove_dir_all(&dir);
}
