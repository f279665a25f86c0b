//! The figures esker draws: `esker render` (a run's or a sweep's cross-section, Fig 6),
//! the unit table behind the axis labels of `esker plot` and `esker sweep`, and their
//! legends (see also the unit tests in `src/figures.rs`).

use std::path::{Path, PathBuf};
use std::process::Command;

use esker_core::DVec3;

fn esker() -> Command {
    Command::new(env!("CARGO_BIN_EXE_esker"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("esker-figures-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios")
}

/// A grain of a hand-made frame: centre, radius, vertical displacement.
type Grain = ([f64; 3], f64, f64);

/// A run folder with one frame at t = 0.5 s written by esker's own VTU writer, its
/// series.pvd, and an observables.csv whose ice wall is at 0.5 m at t = 0 and at `wall`
/// at t = 0.5 s.
fn fake_run(dir: &Path, grains: &[Grain], wall: f64) {
    std::fs::create_dir_all(dir.join("snapshots")).unwrap();
    let points: Vec<DVec3> = grains.iter().map(|g| DVec3::from(g.0)).collect();
    let dz: Vec<DVec3> = grains.iter().map(|g| DVec3::new(0.0, 0.0, g.2)).collect();
    let mut f = std::io::BufWriter::new(std::fs::File::create(dir.join("snapshots/grains_00000.vtu")).unwrap());
    esker_core::output::write_vtu_points(
        &mut f,
        &points,
        &[("radius".into(), grains.iter().map(|g| g.1).collect()), ("vertical_displacement".into(), grains.iter().map(|g| g.2).collect())],
        &[("displacement", &dz)],
    )
    .unwrap();
    drop(f);
    std::fs::write(
        dir.join("series.pvd"),
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\"><Collection>\n<DataSet timestep=\"5e-1\" part=\"0\" file=\"snapshots/grains_00000.vtu\"/>\n</Collection></VTKFile>\n",
    )
    .unwrap();
    std::fs::write(dir.join("observables.csv"), format!("time,stage,wall_position\n0e0,main,5e-1\n5e-1,main,{wall:e}\n")).unwrap();
}

/// Runs `esker render ARGS` and returns its stdout; panics with stderr if it fails.
fn render(args: &[&std::ffi::OsStr]) -> String {
    let o = esker().arg("render").args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// A panel's plot as `esker render` reports it: (left, top, right, bottom) px and
/// (x0, x1, z0, z1) m.
type Layout = ((f64, f64, f64, f64), (f64, f64, f64, f64));

/// The plot rectangles and data ranges `esker render` reports, one per panel.
fn layouts(stdout: &str) -> Vec<Layout> {
    let num = |s: &str| s.trim_matches(|c: char| !c.is_ascii_digit() && c != '-' && c != '.').parse::<f64>().unwrap();
    stdout
        .lines()
        .filter_map(|l| l.trim().strip_prefix("plot pixels x "))
        .map(|l| {
            // `L..R, y T..B: x X0 to X1 m, z Z0 to Z1 m (S px/m)`
            let w: Vec<&str> = l.split_whitespace().collect();
            let (lr, tb) = (w[0].split_once("..").unwrap(), w[2].split_once("..").unwrap());
            ((num(lr.0), num(tb.0), num(lr.1), num(tb.1)), (num(w[4]), num(w[6]), num(w[9]), num(w[11])))
        })
        .collect()
}

fn pixel_at(img: &image::RgbImage, lay: Layout, x: f64, z: f64) -> [u8; 3] {
    let ((l, t, r, b), (x0, x1, z0, z1)) = lay;
    let px = l + (x - x0) / (x1 - x0) * (r - l);
    let py = b - (z - z0) / (z1 - z0) * (b - t);
    img.get_pixel(px as u32, py as u32).0
}

/// Viridis at 0, 1/2 and 1 (matplotlib's table).
const LOW: [u8; 3] = [68, 1, 84];
const MID: [u8; 3] = [33, 144, 141];
const HIGH: [u8; 3] = [253, 231, 37];

/// A hand-made frame: each grain's centre pixel has the colour map's colour for its
/// value, a nearer grain (smaller y) hides the one behind it, the vector field is drawn
/// by its length, and the ice wall is the one at the frame's time.
#[test]
fn render_draws_each_grain_in_its_colour_at_its_place() {
    let run = tmp("run");
    let grains: [Grain; 5] = [
        ([0.1, 0.0, 0.1], 0.05, 0.0),
        ([0.3, 0.0, 0.1], 0.05, 0.5),
        ([0.5, 0.0, 0.1], 0.05, 1.0),
        // In front of the middle grain: its centre shows this grain's value.
        ([0.3, -0.1, 0.1], 0.02, 1.0),
        // Behind the last grain: hidden.
        ([0.5, 0.1, 0.1], 0.02, 0.0),
    ];
    fake_run(&run, &grains, 0.3);
    let png = run.join("fig.png");
    let out = render(&[run.as_os_str(), "--range".as_ref(), "0,1".as_ref(), "--width".as_ref(), "900".as_ref(), "--out".as_ref(), png.as_os_str()]);
    assert!(out.contains("frame 0, t = 0.500 s, 5 grains, ice wall at z = 0.3000 m"), "{out}");
    let img = image::open(&png).unwrap().to_rgb8();
    let lay = layouts(&out);
    assert_eq!(lay.len(), 1, "{out}");
    assert!(out.contains(&format!("({} × {} px, 1 panel)", img.width(), img.height())), "{out}");
    assert_eq!(img.width(), 900);
    let at = |x, z| pixel_at(&img, lay[0], x, z);
    assert_eq!(at(0.1, 0.1), LOW);
    assert_eq!(at(0.3, 0.1), HIGH, "the nearer grain is drawn over the one behind");
    assert_eq!(at(0.3 + 0.035, 0.1), MID);
    assert_eq!(at(0.5, 0.1), HIGH, "the grain behind stays hidden");
    // The ice above the wall is neither white nor a grain's colour.
    let ice = at(0.2, 0.32);
    assert!(ice != [255, 255, 255] && ice[2] > ice[0], "{ice:?}");
    // A vector field: its length, labelled so.
    let out = render(&[run.as_os_str(), "--field".as_ref(), "displacement".as_ref(), "--range".as_ref(), "0,1".as_ref(), "--out".as_ref(), png.as_os_str()]);
    assert!(out.contains("|displacement| [m]"), "{out}");
    let img = image::open(&png).unwrap().to_rgb8();
    assert_eq!(pixel_at(&img, layouts(&out)[0], 0.5 - 0.035, 0.1), HIGH);
    let _ = std::fs::remove_dir_all(&run);
}

/// A real run of the tiny box, drawn at its last frame by default: a PNG of the default
/// width, not one colour; a missing field, frame or folder is an error naming it.
#[test]
fn render_draws_a_real_run_and_names_what_is_missing() {
    let run = tmp("tiny");
    let o = esker()
        .args(["run", "--quiet", "--threads", "1", "--set", "output.fields_interval=0.05", "--out"])
        .arg(&run)
        .arg(scenarios().join("tiny-box.ron"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = render(&[run.as_os_str()]);
    assert!(out.contains("tiny-box") && out.contains("frame 3, t = 0.100 s, 100 grains, ice wall at z = "), "{out}");
    let img = image::open(run.join("section_vertical_displacement.png")).unwrap().to_rgb8();
    assert_eq!(img.width(), 1400);
    let colours: std::collections::HashSet<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    assert!(colours.len() > 50, "{} colours", colours.len());
    let fails = |args: &[&std::ffi::OsStr]| {
        let o = esker().arg("render").args(args).output().unwrap();
        assert!(!o.status.success());
        String::from_utf8(o.stderr).unwrap()
    };
    let e = fails(&[run.as_os_str(), "--field".as_ref(), "pressure".as_ref()]);
    assert!(e.contains("grains_00003.vtu: no point field `pressure`; fields: radius, id, vertical_displacement"), "{e}");
    let e = fails(&[run.as_os_str(), "--frame".as_ref(), "9".as_ref()]);
    assert!(e.contains("snapshots: no frame 9 (frames: 0, 1, 2, 3)"), "{e}");
    let missing = tmp("nothing");
    let e = fails(&[missing.as_os_str()]);
    assert!(e.contains(&format!("{}: no such folder", missing.display())), "{e}");
    // A truncated frame is an error naming the file, not a panic.
    let frame = run.join("snapshots/grains_00003.vtu");
    let bytes = std::fs::read(&frame).unwrap();
    std::fs::write(&frame, &bytes[..bytes.len() / 2]).unwrap();
    let e = fails(&[run.as_os_str()]);
    assert!(e.contains("grains_00003.vtu") && e.contains("truncated file?"), "{e}");
    let _ = std::fs::remove_dir_all(&run);
}

/// A sweep folder: one panel per run, ordered by the swept value, titled with the
/// sweep table's value and unit.
#[test]
fn render_of_a_sweep_draws_one_panel_per_run() {
    let sweep = tmp("sweep");
    fake_run(&sweep.join("runs/N=1e4"), &[([0.1, 0.0, 0.1], 0.05, 0.0), ([0.3, 0.0, 0.1], 0.05, 1.0)], 0.2);
    fake_run(&sweep.join("runs/N=5e3"), &[([0.1, 0.0, 0.1], 0.05, 1.0), ([0.3, 0.0, 0.1], 0.05, 0.0)], 0.25);
    std::fs::write(sweep.join("sweep.csv"), "N_kPa,channel_width_m,time_to_steady_s,steady,wall_time_s,status\n5,0.1,,false,1,completed\n10,0.2,,false,1,completed\n").unwrap();
    let out = render(&[sweep.as_os_str(), "--width".as_ref(), "800".as_ref()]);
    let lay = layouts(&out);
    assert_eq!(lay.len(), 2, "{out}");
    let five = out.find("N = 5 kPa (").expect("a panel titled N = 5 kPa");
    let ten = out.find("N = 10 kPa (").expect("a panel titled N = 10 kPa");
    assert!(five < ten, "{out}");
    // Common axes, stacked: the second panel is the first moved down.
    assert_eq!((lay[0].1, lay[0].0 .0, lay[0].0 .2), (lay[1].1, lay[1].0 .0, lay[1].0 .2));
    assert!(lay[1].0 .1 > lay[0].0 .3);
    let img = image::open(sweep.join("section_vertical_displacement.png")).unwrap().to_rgb8();
    assert_eq!((pixel_at(&img, lay[0], 0.1, 0.1), pixel_at(&img, lay[1], 0.1, 0.1)), (HIGH, LOW));
    let _ = std::fs::remove_dir_all(&sweep);
}

/// The unit table behind the axis labels says what the modules declare, for every
/// observable of every built-in module (the DEM modules at once, and the continuum
/// model).
#[test]
fn units_match_the_modules_declarations() {
    let registry = esker_plugins::builtin_registry();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for scene in [scenarios().join("all-modules.ron"), root.join("scenarios/continuum-channel.ron")] {
        let loaded = esker_core::scenario::load(&scene, &registry, &[]).unwrap_or_else(|e| panic!("{}: {e}", scene.display()));
        let model = esker_core::build::build_model(&loaded).unwrap_or_else(|e| panic!("{}: {e}", scene.display()));
        let names = model.observable_names();
        assert!(names.len() > 20, "{}: {} observables", scene.display(), names.len());
        for o in names {
            assert_eq!(esker_analysis::units::observable_unit(&o.name), Some(o.unit), "unit of `{}` ({})", o.name, scene.display());
        }
    }
}

/// `esker plot` draws one observable a figure: no legend strip, the plot's own size.
#[test]
fn plot_of_one_observable_has_no_legend_strip() {
    let run = tmp("plot");
    fake_run(&run, &[([0.1, 0.0, 0.1], 0.05, 0.0)], 0.3);
    let o = esker().arg("plot").arg(&run).arg("wall_position").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(run.join("wall_position.png")).unwrap().to_rgb8();
    assert_eq!((img.width(), img.height()), (900, 600));
    let _ = std::fs::remove_dir_all(&run);
}

/// A fresh folder `name` holding the falling-grains scene (`tests/cli/pass.ron`) as
/// `fall.ron`, for sweep files over it.
fn sweep_folder(name: &str) -> PathBuf {
    let dir = tmp(name);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cli/pass.ron"), dir.join("fall.ron")).unwrap();
    dir
}

/// Fig 7's comparison line: a sweep file's `reference` (the paper's fit) is drawn beside
/// esker's own fit, printed, and copied into fit.json; a reference without its slope is
/// refused naming the field.
#[test]
fn a_sweep_draws_and_records_its_reference_line() {
    let dir = sweep_folder("sweep-reference");
    let sweep = |reference: &str| {
        format!(
            r#"(name: "g", scenario: "fall.ron", parameter: "modules.hookean-coulomb.friction", values: [0.3, 0.5],
                label: "mu", observable: "kinetic_energy", observable_unit: "J", fit: true, reference: {reference})"#
        )
    };
    let file = dir.join("g.sweep.ron");
    std::fs::write(&file, sweep(r#"Some((label: "the paper's fit", b: 0.2))"#)).unwrap();
    let o = esker().arg("sweep").arg(&file).arg("--out").arg(dir.join("bad")).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success() && err.contains("g.sweep.ron:2:") && err.contains("(field `reference`)") && err.contains("missing field `a`"), "{err}");
    std::fs::write(&file, sweep(r#"Some((label: "the paper's fit", a: -0.25, b: 0.2))"#)).unwrap();
    let out = dir.join("out");
    let o = esker().arg("sweep").arg(&file).arg("--out").arg(&out).args(["--jobs", "1"]).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("reference, the paper's fit: a = -2.5000e-1 J, b = 0.2000 J"), "{stdout}");
    let fit: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
    assert_eq!(fit["reference"]["a"], -0.25);
    assert_eq!(fit["reference"]["b"], 0.2);
    assert_eq!(fit["reference"]["label"], "the paper's fit");
    assert!(fit["a"].as_f64().unwrap().is_finite(), "esker's own fit is there as well: {fit}");
    let png = image::open(out.join("kinetic_energy.png")).unwrap();
    assert!(png.width() > 100 && png.height() > 100);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--merge --partial`, the first look at a campaign still under way: the runs that
/// completed make the table and the fit, the missing and unfinished ones are listed and
/// left out, and fit.json says it is partial; a plain `--merge` of the same folder is
/// refused, and `--partial` alone is refused.
#[test]
fn a_partial_merge_takes_the_completed_runs_and_lists_the_rest() {
    let dir = sweep_folder("sweep-partial");
    let file = dir.join("g.sweep.ron");
    std::fs::write(
        &file,
        r#"(name: "g", scenario: "fall.ron", parameter: "modules.hookean-coulomb.friction", values: [0.3, 0.4, 0.5, 0.6],
            label: "mu", observable: "kinetic_energy", observable_unit: "J", fit: true)"#,
    )
    .unwrap();
    let out = dir.join("out");
    let o = esker().arg("sweep").arg(&file).arg("--out").arg(&out).args(["--jobs", "1"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // One run is gone, one is "still running".
    std::fs::remove_dir_all(out.join("runs/mu=6e-1")).unwrap();
    let summary = out.join("runs/mu=5e-1/summary.json");
    let text = std::fs::read_to_string(&summary).unwrap();
    std::fs::write(&summary, text.replace("\"status\": \"completed\"", "\"status\": \"stopped\"")).unwrap();

    let o = esker().arg("sweep").arg(&file).arg("--out").arg(&out).arg("--merge").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success() && err.contains("missing or unreadable runs") && err.contains("mu=6e-1"), "{err}");

    let o = esker().arg("sweep").arg(&file).arg("--out").arg(&out).args(["--merge", "--partial"]).output().unwrap();
    let (stdout, err) = (String::from_utf8_lossy(&o.stdout).to_string(), String::from_utf8_lossy(&o.stderr).to_string());
    assert!(o.status.success(), "{stdout}{err}");
    assert!(err.contains("mu=5e-1: not finished (status `stopped`") && err.contains("mu=6e-1: not run yet (no folder)"), "{err}");
    assert!(err.contains("partial merge: 2 of the sweep's 4 values"), "{err}");
    let table = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let rows: Vec<&str> = table.lines().skip(1).collect();
    assert_eq!(rows.len(), 2, "{table}");
    assert!(rows[0].starts_with("0.3,") && rows[1].starts_with("0.4,"), "{table}");
    let fit: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
    assert_eq!((fit["points"].as_u64(), fit["partial"]["values_taken"].as_u64(), fit["partial"]["values_in_sweep"].as_u64()), (Some(2), Some(2), Some(4)), "{fit}");
    assert_eq!(fit["partial"]["left_out"].as_array().map(Vec::len), Some(2), "{fit}");

    let o = esker().arg("sweep").arg(&file).arg("--out").arg(&out).arg("--partial").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success() && err.contains("--merge"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--label`: one title per run, in the order drawn (two single runs of the same
/// scenario would otherwise share its name); a count that does not match is refused.
#[test]
fn render_labels_title_each_run_and_must_match_the_runs() {
    let dir = tmp("render-labels");
    let (a, b) = (dir.join("a"), dir.join("b"));
    fake_run(&a, &[([0.1, 0.0, 0.1], 0.05, 0.0)], 0.2);
    fake_run(&b, &[([0.1, 0.0, 0.1], 0.05, 1.0)], 0.2);
    let out = dir.join("two.png");
    let stdout = render(&[a.as_os_str(), b.as_os_str(), "--label".as_ref(), "N = 2.5 kPa".as_ref(), "--label".as_ref(), "N = 20 kPa".as_ref(), "--out".as_ref(), out.as_os_str()]);
    let (first, second) = (stdout.find("N = 2.5 kPa (").expect("the first run's title"), stdout.find("N = 20 kPa (").expect("the second run's title"));
    assert!(first < second, "{stdout}");
    let o = esker().arg("render").arg(&a).arg(&b).args(["--label", "only one"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success() && err.contains("1 --label for 2 runs"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
