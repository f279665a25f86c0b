//! The fluid grid in the VTK output (issue 4, Fig 10): `FluidCoupling::write_fields`
//! writes `snapshots/fluid_NNNNN.vti` with one value per cell of each field, and the grain
//! scene lists it after the grain snapshot.

use esker_core::dem::DemScene;
use esker_core::geometry::Domain;
use esker_core::grains::{GrainFlags, GrainSet};
use esker_core::model::Model;
use esker_core::plugin::{FluidCoupling, World};
use esker_darcy::DarcyParams;
use glam::DVec3;
use std::path::PathBuf;

mod common;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("esker-darcy-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A scene of fixed grains in a 0.3 × 0.1 × 0.2 m box (fluid cells 0.06 × 0.05 × 0.05 m) with `channel-bc` at −1 kPa/m.
fn scene() -> DemScene {
    let mut g = GrainSet::new();
    for k in 0..8 {
        for i in 0..12 {
            let x = DVec3::new(0.0125 + 0.025 * i as f64, 0.05, 0.0125 + 0.025 * k as f64);
            let id = g.push(x, 0.011, 2600.0);
            g.flags[id].set(GrainFlags::FIXED);
        }
    }
    let domain = Domain { lo: DVec3::ZERO, hi: DVec3::new(0.3, 0.1, 0.2), periodic: [false; 3] };
    let w = World { grains: g, domain, ..Default::default() };
    let mut s = common::wet_scene(w, |f| f);
    for _ in 0..20 {
        s.step().unwrap();
    }
    s
}

/// The values of the cell-data array named `name` of the file's `bytes`.
fn array(bytes: &[u8], name: &str) -> Vec<f64> {
    let arrays = esker_core::vtk::read_arrays(bytes).unwrap();
    let a = arrays.into_iter().find(|a| a.name == name).unwrap_or_else(|| panic!("no array {name}"));
    assert_eq!(a.section, "CellData", "{name}");
    a.values
}

#[test]
fn the_scene_writes_the_fluid_grid_next_to_the_grains_with_one_value_per_cell() {
    let s = scene();
    let dir = tmp("fields");
    let files = s.write_fields(&dir, 3).unwrap();
    assert_eq!(files, vec![PathBuf::from("snapshots/grains_00003.vtu"), PathBuf::from("snapshots/fluid_00003.vti")]);
    let bytes = std::fs::read(dir.join(&files[1])).unwrap();
    let xml = String::from_utf8_lossy(&bytes);
    assert!(xml.contains("<VTKFile type=\"ImageData\"") && xml.contains("<AppendedData encoding=\"raw\">"));
    // ⌊0.3/0.05⌋ = 5 (0.3/0.05 rounds below 6) × 2 × 4 cells from the origin.
    assert!(xml.contains("WholeExtent=\"0 5 0 2 0 4\""), "{}", &xml[..300]);
    assert!(xml.contains("Origin=\"0 0 0\"") && xml.contains("Spacing=\"0.06 0.05 0.05\""), "{}", &xml[..300]);
    let n = 5 * 2 * 4;
    let p = array(&bytes, "fluid_pressure");
    let phi = array(&bytes, "porosity");
    let k = array(&bytes, "permeability");
    let prescribed = array(&bytes, "prescribed_pressure");
    let grad = array(&bytes, "pressure_gradient");
    assert_eq!((p.len(), phi.len(), k.len(), prescribed.len(), grad.len()), (n, n, n, n, 3 * n));
    // The values are the solver's, cell by cell (x fastest, as VTK orders cells).
    let fields = s.fluids[0].module.grain_fields(&s.world);
    assert!(fields.iter().any(|(name, _)| name == "fluid_pressure"));
    for c in 0..n {
        let (i, kz) = (c % 5, c / 10);
        let x = 0.03 + 0.06 * i as f64;
        // The prescribed field: p = −1 kPa/m (x − 0.3 m).
        assert!((prescribed[c] - (-1e3) * (x - 0.3)).abs() < 1e-9, "cell {c}: {}", prescribed[c]);
        assert!(phi[c] > 0.0 && phi[c] <= 0.9, "cell {c}: φ = {}", phi[c]);
        let want = 3.5e-13 * phi[c].powi(3) / (1.0 - phi[c]).powi(2);
        assert!((k[c] / want - 1.0).abs() < 1e-12, "cell {c}: k = {} vs {want}", k[c]);
        assert!(p[c].is_finite() && p[c] >= -1.0 && p[c] <= 300.0 + 1.0, "cell {c} (z row {kz}): p = {}", p[c]);
    }
    // The pressure drops towards +x, as the held faces impose.
    assert!(p[0] > p[4]);
    // The grain frame holds the module's grain fields and the grains' own bits (binary
    // data: nothing lost to printing).
    let grains = esker_core::vtk::read_arrays(&std::fs::read(dir.join(&files[0])).unwrap()).unwrap();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for (name, values) in fields.iter().map(|(n, v)| (n.as_str(), v.as_slice())).chain([("radius", s.world.grains.radius.as_slice())]) {
        let a = grains.iter().find(|a| a.name == name && a.section == "PointData").unwrap_or_else(|| panic!("no grain field {name}"));
        assert_eq!(bits(&a.values), bits(values), "grain field {name}");
    }
    let points: Vec<f64> = s.world.grains.position.iter().flat_map(|p| p.to_array()).collect();
    assert_eq!(bits(&grains[0].values), bits(&points), "grain centres");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_fluid_module_without_a_grid_writes_nothing() {
    let d = esker_darcy::Darcy::new(DarcyParams::default());
    let dir = tmp("nogrid");
    assert!(d.write_fields(&World::default(), &dir, 0).unwrap().is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}
