//! The wet channel against the dry one (paper §3, Figs 6, 10, 11). Heavy: each run is
//! minutes of CPU (the first one also prepares and caches the dry channel), so the tests
//! are ignored by default; run them with
//! `cargo test --release -p esker-tests --test darcy_channel -- --ignored --test-threads 1`
//! (`.ci/run` does so with `ESKER_HEAVY=1`). They are the only check of the README's wet
//! table; `quick_wet_channel_keeps_the_imposed_gradient_in_the_bed` runs by default.
//!
//! The wet scenario starts from the final state of the dry run at the same N, so the
//! first sample's `channel_width` and `channel_area` are the dry steady state's.

use esker_core::assemble::build_model;
use esker_core::runner::{Executor, Observer, RunStatus, Sample};
use std::sync::{Arc, Mutex};

/// Records (channel_width, channel_area) at every sample.
struct Channel(Arc<Mutex<Vec<(f64, f64)>>>, usize, usize);

impl Observer for Channel {
    fn on_start(&mut self, info: &esker_core::runner::RunInfo) -> std::io::Result<()> {
        let find = |name: &str| info.observables.iter().position(|o| o.name == name).expect("observable");
        self.1 = find("channel_width");
        self.2 = find("channel_area");
        Ok(())
    }
    fn on_sample(&mut self, s: &Sample<'_>) -> std::io::Result<()> {
        self.0.lock().unwrap().push((s.values[self.1], s.values[self.2]));
        Ok(())
    }
}

/// The quick wet channel at dp/dx: its start (W, area) = the dry steady state, its end,
/// whether the stage became steady, and the final mean displacement (m).
struct WetRun {
    start: (f64, f64),
    end: (f64, f64),
    steady: bool,
    mean_displacement: f64,
}

fn wet_quick(dp_dx: f64) -> WetRun {
    wet_run("wet-channel-quick.ron", dp_dx, &[])
}

fn wet_run(file: &str, dp_dx: f64, extra: &[&str]) -> WetRun {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(file);
    let mut set = vec![format!("modules.channel-bc.gradient[0]={dp_dx}")];
    set.extend(extra.iter().map(|s| s.to_string()));
    let loaded = esker_core::scenario::load(&path, &esker_tests::registry(), &set).expect("scenario loads");
    let model = build_model(&loaded).expect("builds");
    let w = Arc::new(Mutex::new(Vec::new()));
    let mut ex = Executor::new(model, loaded.scenario.clone(), None);
    ex.observe(Box::new(Channel(w.clone(), 0, 0)));
    let out = ex.run();
    assert_eq!(out.status, RunStatus::Completed);
    let w = w.lock().unwrap();
    WetRun {
        start: w[0],
        end: *w.last().unwrap(),
        steady: out.stages.last().is_some_and(|s| s.steady.is_some()),
        mean_displacement: out.final_value("mean_displacement").expect("mean_displacement"),
    }
}

/// Mean grain diameter of the quick packing, m.
const D_MEAN: f64 = 0.02;

#[test]
#[ignore = "minutes of CPU; run with --ignored"]
fn wet_with_zero_gradient_keeps_the_dry_steady_width() {
    let r = wet_quick(0.0);
    let (dry, wet) = (r.start.0, r.end.0);
    assert!(dry > 0.1, "the dry run left a channel: W = {dry}");
    assert!((wet - dry).abs() <= D_MEAN, "W_wet = {wet} m vs W_dry = {dry} m");
    assert!(r.steady, "the zero-gradient run did not settle");
}

/// Fig 11: under -0.1 kPa/m the deformation decays and the channel stays (steady within
/// the stage, its cross-section within 2 %); under -10 kPa/m sediment is carried into the
/// channel (at least a tenth of the cross-section filled, grains moving ten times more).
/// The quick channel fills by about a sixth over 3.7 s and does not close
/// (docs/darcy.md), so closure is not asserted. Before the wet runs' steady tolerance
/// matched the paper-scale one (0.5 mm instead of 2 mm of mean displacement per 0.3 s),
/// the -10 kPa/m run stopped at 0.5 s with 6 % filled and failed this test.
#[test]
#[ignore = "minutes of CPU; run with --ignored"]
fn small_gradient_leaves_the_channel_and_a_large_one_flushes_it() {
    let small = wet_quick(-0.1e3);
    let (w0, a0) = small.start;
    assert!((small.end.0 - w0).abs() <= D_MEAN, "dp/dx = -0.1 kPa/m: W = {} m vs W_dry = {w0} m", small.end.0);
    assert!((small.end.1 / a0 - 1.0).abs() < 0.02, "dp/dx = -0.1 kPa/m: area {} m² vs dry {a0} m²", small.end.1);
    assert!(small.steady, "dp/dx = -0.1 kPa/m: the deformation did not decay");
    let large = wet_quick(-10e3);
    assert!(large.end.1 < 0.9 * a0, "dp/dx = -10 kPa/m: area {} m² vs dry {a0} m² (want < 90 %)", large.end.1);
    assert!(
        large.mean_displacement > 10.0 * small.mean_displacement,
        "mean displacement {} m at -10 kPa/m vs {} m at -0.1",
        large.mean_displacement,
        small.mean_displacement
    );
}

/// The wider quick channel (scenarios/studies/wet-channel-wide.ron, half-width 1.0 m
/// instead of 0.43 m): -10 kPa/m piles the flushed floor up at the channel's axis until
/// it closes (W = 0 from 0.69 s); -0.1 kPa/m leaves it.
#[test]
#[ignore = "minutes of CPU (and the wide dry channel's preparation on a fresh clone); run with --ignored"]
fn a_large_gradient_closes_the_wide_channel() {
    let small = wet_run("studies/wet-channel-wide.ron", -0.1e3, &[]);
    assert!(small.start.0 > 1.5, "the wide dry channel: W = {} m", small.start.0);
    assert!((small.end.0 - small.start.0).abs() <= D_MEAN, "dp/dx = -0.1 kPa/m: W {} -> {} m", small.start.0, small.end.0);
    let large = wet_run("studies/wet-channel-wide.ron", -10e3, &["stages[0].duration=1.0", "stages[0].steady.min_time=1.0"]);
    assert_eq!(large.end.0, 0.0, "dp/dx = -10 kPa/m did not close the wide channel: W = {} m", large.end.0);
}

/// The values of the array named `name` (`Points` for the points) of a VTK file's bytes.
fn vtk_array(bytes: &[u8], name: &str) -> Vec<f64> {
    let arrays = esker_core::vtk::read_arrays(bytes).unwrap();
    arrays.into_iter().find(|a| a.name == name).unwrap_or_else(|| panic!("no array {name}")).values
}

/// The cheap check of the wet channel's boundary conditions in the real scene (a few
/// seconds in release once the dry state is cached): 0.02 s (~40 bed diffusion times
/// over a cell) of the quick wet channel at dp/dx = −10 kPa/m with the porosity source
/// off (`forcing: Off`: the grains' motion would add pressure noise of ~1 kPa at the
/// start of the run), then the fluid grid of the last frame (`snapshots/fluid_*.vti`)
/// and the grains' Eq 12 forces. In the bed more than two sediment thicknesses from the
/// channel's symmetry plane, the pressure gradient and the fluid force per grain volume
/// stay the imposed −10 kPa/m (they would collapse if the held top short-circuited the
/// gradient), and the grains keep the buoyancy ρ_f g vertically.
#[test]
fn quick_wet_channel_keeps_the_imposed_gradient_in_the_bed() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/wet-channel-quick.ron");
    let set = vec![
        "modules.channel-bc.gradient[0]=-10e3".to_string(),
        "modules.darcy.forcing=Off".to_string(),
        "stages[0].duration=0.02".to_string(),
        "output.fields_interval=0.02".to_string(),
    ];
    let loaded = esker_core::scenario::load(&path, &esker_tests::registry(), &set).expect("scenario loads");
    let model = build_model(&loaded).expect("builds");
    let dir = std::env::temp_dir().join(format!("esker-wet-gradient-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut ex = Executor::new(model, loaded.scenario.clone(), Some(dir.clone()));
    let out = ex.run();
    assert_eq!(out.status, RunStatus::Completed);
    let snaps = dir.join("snapshots");
    let mut fluid: Vec<_> = std::fs::read_dir(&snaps).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "vti")).collect();
    fluid.sort();
    assert!(fluid.len() >= 2, "fluid frames: {fluid:?}");
    let last = fluid.last().unwrap();
    let bytes = std::fs::read(last).unwrap();
    let xml = String::from_utf8_lossy(&bytes);
    let attr = |key: &str| -> Vec<f64> {
        let s = &xml[xml.find(&format!("{key}=\"")).unwrap() + key.len() + 2..];
        s[..s.find('"').unwrap()].split_whitespace().map(|v| v.parse().unwrap()).collect()
    };
    let ext = attr("WholeExtent");
    let (nx, ny, nz) = (ext[1] as usize, ext[3] as usize, ext[5] as usize);
    let (origin, h) = (attr("Origin"), attr("Spacing"));
    let lx = origin[0] + nx as f64 * h[0];
    let grad = vtk_array(&bytes, "pressure_gradient");
    let (p, held) = (vtk_array(&bytes, "fluid_pressure"), vtk_array(&bytes, "prescribed_pressure"));
    assert_eq!((p.len(), held.len(), grad.len()), (nx * ny * nz, nx * ny * nz, 3 * nx * ny * nz));
    let height = nz as f64 * h[2];
    let far = lx - 2.0 * height;
    let (mut sum, mut n) = (0.0, 0);
    for c in 0..nx * ny * nz {
        let x = origin[0] + ((c % nx) as f64 + 0.5) * h[0];
        if x < far {
            sum += grad[3 * c];
            n += 1;
        }
    }
    let g = sum / n as f64;
    eprintln!("bed ∂p/∂x = {g:.1} Pa/m over {n} cells");
    assert!(n > 0 && (g / -10e3 - 1.0).abs() < 0.1, "bed ∂p/∂x = {g} Pa/m over {n} cells (imposed −10 kPa/m)");
    // The grains of the same frame.
    let frame = last.file_stem().unwrap().to_str().unwrap().trim_start_matches("fluid_").to_string();
    let vtu = std::fs::read(snaps.join(format!("grains_{frame}.vtu"))).unwrap();
    let pts = vtk_array(&vtu, "Points");
    let (r, fx, fz) = (vtk_array(&vtu, "radius"), vtk_array(&vtu, "fluid_force_x"), vtk_array(&vtu, "fluid_force_z"));
    let (mut jx, mut jz, mut m) = (0.0, 0.0, 0);
    for i in 0..r.len() {
        if pts[3 * i] < far {
            let v = 4.0 / 3.0 * std::f64::consts::PI * r[i].powi(3);
            jx += fx[i] / v;
            jz += fz[i] / v;
            m += 1;
        }
    }
    let (jx, jz) = (jx / m as f64, jz / m as f64);
    eprintln!("bed grains ({m}): mean fluid force/V = ({jx:.1}, {jz:.1}) N/m³");
    assert!((jx / 10e3 - 1.0).abs() < 0.1, "bed grains: mean fluid force/V along x = {jx} N/m³ (want 10 kPa/m)");
    assert!((jz / (1000.0 * 9.81) - 1.0).abs() < 0.2, "bed grains: mean fluid force/V along z = {jz} N/m³ (buoyancy 9810)");
    let _ = std::fs::remove_dir_all(&dir);
}
