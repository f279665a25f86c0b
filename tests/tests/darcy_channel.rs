//! The wet channel against the dry one (paper §3, Figs 6, 10, 11). Heavy: each run is
//! minutes of CPU (the first one also prepares and caches the dry channel), so the tests
//! are ignored by default; run them with
//! `cargo test --release -p esker-tests --test darcy_channel -- --ignored --test-threads 1`.
//!
//! The wet scenario starts from the final state of the dry run at the same N, so the
//! first sample's `channel_width` is the dry steady width W_dry.

use esker_core::build::build_model;
use esker_core::runner::{Executor, Observer, RunStatus, Sample};
use std::sync::{Arc, Mutex};

struct Widths(Arc<Mutex<Vec<f64>>>, usize);

impl Observer for Widths {
    fn on_start(&mut self, info: &esker_core::runner::RunInfo) -> std::io::Result<()> {
        self.1 = info.observables.iter().position(|o| o.name == "channel_width").expect("channel_width observable");
        Ok(())
    }
    fn on_sample(&mut self, s: &Sample<'_>) -> std::io::Result<()> {
        self.0.lock().unwrap().push(s.values[self.1]);
        Ok(())
    }
}

/// (W at the start = dry steady width, W at the end) of the quick wet channel at dp/dx.
fn wet_quick(dp_dx: f64) -> (f64, f64) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/wet-channel-quick.ron");
    let set = vec![format!("modules.channel-bc.gradient[0]={dp_dx}")];
    let loaded = esker_core::scenario::load(&path, &esker_tests::registry(), &set).expect("scenario loads");
    let model = build_model(&loaded).expect("builds");
    let w = Arc::new(Mutex::new(Vec::new()));
    let mut ex = Executor::new(model, loaded.scenario.clone(), None);
    ex.observe(Box::new(Widths(w.clone(), 0)));
    let out = ex.run();
    assert_eq!(out.status, RunStatus::Completed);
    let w = w.lock().unwrap();
    (w[0], *w.last().unwrap())
}

/// Mean grain diameter of the quick packing, m.
const D_MEAN: f64 = 0.02;

#[test]
#[ignore = "minutes of CPU; run with --ignored"]
fn wet_with_zero_gradient_keeps_the_dry_steady_width() {
    let (dry, wet) = wet_quick(0.0);
    assert!(dry > 0.1, "the dry run left a channel: W = {dry}");
    assert!((wet - dry).abs() <= D_MEAN, "W_wet = {wet} m vs W_dry = {dry} m");
}

#[test]
#[ignore = "minutes of CPU; run with --ignored"]
fn small_gradient_leaves_the_channel_and_a_large_one_flushes_it() {
    let (dry, small) = wet_quick(-0.1e3);
    assert!((small - dry).abs() <= D_MEAN, "dp/dx = -0.1 kPa/m: W = {small} m vs W_dry = {dry} m");
    let (_, large) = wet_quick(-10e3);
    assert!(large < 0.5 * dry, "dp/dx = -10 kPa/m should flush the channel: W = {large} m vs W_dry = {dry} m");
}

/// The values of the `DataArray` named `name` in a VTK XML file.
fn vtk_array(xml: &str, name: &str) -> Vec<f64> {
    let start = xml.find(&format!("Name=\"{name}\"")).unwrap_or_else(|| panic!("no array {name}"));
    let body = &xml[start..];
    let body = &body[body.find('>').unwrap() + 1..body.find("</DataArray>").unwrap()];
    body.split_whitespace().map(|v| v.parse::<f64>().expect("a number")).collect()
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
    let xml = std::fs::read_to_string(last).unwrap();
    let attr = |key: &str| -> Vec<f64> {
        let s = &xml[xml.find(&format!("{key}=\"")).unwrap() + key.len() + 2..];
        s[..s.find('"').unwrap()].split_whitespace().map(|v| v.parse().unwrap()).collect()
    };
    let ext = attr("WholeExtent");
    let (nx, ny, nz) = (ext[1] as usize, ext[3] as usize, ext[5] as usize);
    let (origin, h) = (attr("Origin"), attr("Spacing"));
    let lx = origin[0] + nx as f64 * h[0];
    let grad = vtk_array(&xml, "pressure_gradient");
    let (p, held) = (vtk_array(&xml, "fluid_pressure"), vtk_array(&xml, "prescribed_pressure"));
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
    let vtu = std::fs::read_to_string(snaps.join(format!("grains_{frame}.vtu"))).unwrap();
    let pts = {
        let s = &vtu[vtu.find("<Points>").unwrap()..];
        let s = &s[s.find('>').unwrap() + 1..];
        let s = &s[s.find('>').unwrap() + 1..s.find("</DataArray>").unwrap()];
        s.split_whitespace().map(|v| v.parse::<f64>().unwrap()).collect::<Vec<_>>()
    };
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
