//! The grain frames of a real scene (issue 15): what `write_fields` writes reads back bit
//! for bit (points and every field), and, `#[ignore]`d, the size and write time of a
//! 57,618-grain frame of the paper-scale dry channel, binary against the ASCII writer
//! esker had before.
//!
//! ```text
//! CARGO_BUILD_JOBS=1 cargo test --release -p esker-tests --test vtk_frames -- --ignored --nocapture
//! ```

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use esker_core::assemble::build_model;
use esker_core::dem::DemScene;
use esker_core::model::Model;
use esker_core::DVec3;

fn scene(file: &str, set: &[&str]) -> Box<dyn Model> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(file);
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let loaded = esker_core::scenario::load(&path, &esker_tests::registry(), &set).expect("scenario loads");
    let mut model = build_model(&loaded).expect("builds");
    model.begin_stage(&loaded.scenario.stages[0], 0).unwrap();
    // A few steps, so velocities and displacements are not all zero.
    model.advance(f64::INFINITY, 5).unwrap();
    model
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("esker-vtk-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn bits(v: impl IntoIterator<Item = f64>) -> Vec<u64> {
    v.into_iter().map(f64::to_bits).collect()
}

/// The point-data arrays of a grain frame, as the grain scene's `write_fields` builds
/// them (dry scene: no fluid fields).
fn grain_arrays(s: &DemScene) -> (Vec<(String, Vec<f64>)>, Vec<(&'static str, &[DVec3])>) {
    let g = &s.world.grains;
    let scalars = vec![
        ("radius".into(), g.radius.clone()),
        ("id".into(), g.id.iter().map(|&i| i as f64).collect()),
        ("vertical_displacement".into(), g.displacement.iter().map(|d| d.z).collect()),
        (
            "contact_pressure".into(),
            g.normal_force_sum.iter().zip(&g.radius).map(|(f, r)| f / (4.0 * std::f64::consts::PI * r * r)).collect(),
        ),
    ];
    let vectors: Vec<(&str, &[DVec3])> =
        vec![("velocity", &g.velocity), ("displacement", &g.displacement), ("angular_velocity", &g.angular_velocity)];
    (scalars, vectors)
}

#[test]
fn a_grain_frame_reads_back_bit_for_bit() {
    let model = scene("scenarios/settled-box-quick.ron", &[]);
    let s = model.as_any().and_then(|a| a.downcast_ref::<DemScene>()).expect("a grain scene");
    let dir = tmp("roundtrip");
    let files = model.write_fields(&dir, 7).unwrap();
    assert_eq!(files, [PathBuf::from("snapshots/grains_00007.vtu")]);
    let arrays = esker_core::vtk::read_arrays(&std::fs::read(dir.join(&files[0])).unwrap()).unwrap();
    let names: Vec<&str> = arrays.iter().filter(|a| a.section == "PointData").map(|a| a.name.as_str()).collect();
    assert_eq!(names, ["radius", "id", "vertical_displacement", "contact_pressure", "velocity", "displacement", "angular_velocity"]);
    let g = &s.world.grains;
    assert!(g.len() > 100 && g.velocity.iter().any(|v| v.length() > 0.0));
    assert_eq!(bits(arrays[0].values.iter().copied()), bits(g.position.iter().flat_map(|p| p.to_array())));
    let (scalars, vectors) = grain_arrays(s);
    let data = &arrays[4..];
    for ((name, values), a) in scalars.iter().zip(data) {
        assert_eq!((a.name.as_str(), a.components), (name.as_str(), 1));
        assert_eq!(bits(a.values.iter().copied()), bits(values.iter().copied()), "{name}");
    }
    for ((name, values), a) in vectors.iter().zip(&data[4..]) {
        assert_eq!((a.name.as_str(), a.components), (*name, 3));
        assert_eq!(bits(a.values.iter().copied()), bits(values.iter().flat_map(|v| v.to_array())), "{name}");
    }
    // The cells: one vertex per grain.
    let n = g.len() as f64;
    assert_eq!(arrays[1].values, (0..g.len()).map(|i| i as f64).collect::<Vec<_>>());
    assert_eq!(arrays[2].values.last(), Some(&n));
    assert!(arrays[3].values.iter().all(|&t| t == 1.0));
    let _ = std::fs::remove_dir_all(&dir);
}

/// esker's grain writer before issue 15 (`esker_core::output::write_vtu_points` on main
/// at 3164634, verbatim): ASCII, shortest round-trip decimals.
fn write_ascii(w: &mut impl Write, points: &[DVec3], scalars: &[(String, Vec<f64>)], vectors: &[(&str, &[DVec3])]) -> std::io::Result<()> {
    let n = points.len();
    writeln!(w, "<?xml version=\"1.0\"?>")?;
    writeln!(w, "<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">")?;
    writeln!(w, "<UnstructuredGrid><Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">")?;
    writeln!(w, "<Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">")?;
    for p in points {
        writeln!(w, "{} {} {}", p.x, p.y, p.z)?;
    }
    writeln!(w, "</DataArray></Points>")?;
    writeln!(w, "<Cells><DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">")?;
    for i in 0..n {
        write!(w, "{i} ")?;
    }
    writeln!(w, "\n</DataArray><DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">")?;
    for i in 0..n {
        write!(w, "{} ", i + 1)?;
    }
    writeln!(w, "\n</DataArray><DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">")?;
    for _ in 0..n {
        write!(w, "1 ")?;
    }
    writeln!(w, "\n</DataArray></Cells>")?;
    writeln!(w, "<PointData Scalars=\"radius\">")?;
    for (name, values) in scalars {
        writeln!(w, "<DataArray type=\"Float64\" Name=\"{name}\" format=\"ascii\">")?;
        for v in values {
            writeln!(w, "{v}")?;
        }
        writeln!(w, "</DataArray>")?;
    }
    for (name, values) in vectors {
        writeln!(w, "<DataArray type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"3\" format=\"ascii\">")?;
        for v in values.iter() {
            writeln!(w, "{} {} {}", v.x, v.y, v.z)?;
        }
        writeln!(w, "</DataArray>")?;
    }
    writeln!(w, "</PointData></Piece></UnstructuredGrid></VTKFile>")?;
    Ok(())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Size and write time of one 57,618-grain frame (scenarios/dry-channel-paper.ron from
/// its shipped packing, after 5 steps): the ASCII writer of before and the binary one,
/// each written 9 times alternately into a BufWriter on a file (as `write_fields` does,
/// create + write + flush), median wall time.
#[test]
#[ignore = "loads the 57,618-grain paper packing (seconds) and writes 18 frames; run with --ignored --nocapture"]
fn paper_frame_size_and_write_time() {
    let model = scene("scenarios/dry-channel-paper.ron", &[]);
    let s = model.as_any().and_then(|a| a.downcast_ref::<DemScene>()).expect("a grain scene");
    let g = &s.world.grains;
    assert_eq!(g.len(), 57_618);
    let dir = tmp("paper");
    let (mut ascii, mut binary) = (Vec::new(), Vec::new());
    for k in 0..9 {
        let path = dir.join("ascii.vtu");
        let t = Instant::now();
        let mut w = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let (scalars, vectors) = grain_arrays(s);
        write_ascii(&mut w, &g.position, &scalars, &vectors).unwrap();
        w.flush().unwrap();
        drop(w);
        ascii.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        model.write_fields(&dir, k).unwrap();
        binary.push(t.elapsed().as_secs_f64());
    }
    let size = |p: PathBuf| std::fs::metadata(p).unwrap().len();
    let (a, b) = (size(dir.join("ascii.vtu")), size(dir.join("snapshots/grains_00000.vtu")));
    println!("57,618 grains, median of {} writes each:", ascii.len());
    println!("  ascii  (before): {:>10} bytes ({:.1} MB), {:.1} ms  (all: {:?})", a, a as f64 / 1e6, 1e3 * median(ascii.clone()), ascii.iter().map(|t| (t * 1e4).round() / 10.0).collect::<Vec<_>>());
    println!("  binary (after) : {:>10} bytes ({:.1} MB), {:.1} ms  (all: {:?})", b, b as f64 / 1e6, 1e3 * median(binary.clone()), binary.iter().map(|t| (t * 1e4).round() / 10.0).collect::<Vec<_>>());
    println!("  ratio: {:.2}× smaller, {:.1}× faster", a as f64 / b as f64, median(ascii) / median(binary));
    // The binary frame's size is fixed by the layout: 8 bytes per value, 145 per grain.
    assert!(b > 145 * 57_618 && b < 145 * 57_618 + 4096, "{b}");
    assert!(b < a);
    let _ = std::fs::remove_dir_all(&dir);
}
