//! The paper's figures beyond Fig 6 from hand-made run folders: Fig 10 (`esker render
//! --arrows fluid_force --background fluid_pressure`), Fig 11 (`esker render --time` over
//! a sweep: a grid of panels), Fig 12 (`esker plot --profile --compare`), and the errors
//! that name what is missing.

use std::path::{Path, PathBuf};
use std::process::Command;

use esker_core::vtk::{write_image, Array, Attributes, Image};
use esker_core::DVec3;

fn esker() -> Command {
    Command::new(env!("CARGO_BIN_EXE_esker"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("esker-paper-figures-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A grain of a hand-made frame: centre, radius, fluid force (N).
type Grain = ([f64; 3], f64, [f64; 3]);

/// Writes frame `k` of a run: the grains (radius, vertical_displacement = their x,
/// displacement, fluid_force_x/y/z) with esker's own VTU writer.
fn write_frame(dir: &Path, k: usize, grains: &[Grain]) {
    std::fs::create_dir_all(dir.join("snapshots")).unwrap();
    let points: Vec<DVec3> = grains.iter().map(|g| DVec3::from(g.0)).collect();
    let disp: Vec<DVec3> = grains.iter().map(|g| DVec3::new(g.0[0], 0.0, 0.0)).collect();
    let f = |c: usize| grains.iter().map(|g| g.2[c]).collect::<Vec<f64>>();
    let mut w = std::io::BufWriter::new(std::fs::File::create(dir.join(format!("snapshots/grains_{k:05}.vtu"))).unwrap());
    esker_core::output::write_vtu_points(
        &mut w,
        &points,
        &[
            ("radius".into(), grains.iter().map(|g| g.1).collect()),
            ("vertical_displacement".into(), grains.iter().map(|g| g.0[0]).collect()),
            ("fluid_force_x".into(), f(0)),
            ("fluid_force_y".into(), f(1)),
            ("fluid_force_z".into(), f(2)),
        ],
        &[("displacement", &disp)],
    )
    .unwrap();
}

/// Writes the fluid grid of frame `k`: 4 × 1 × 2 cells of 0.25 × 0.1 × 0.15 m from the
/// origin, pressure 1000 · (cell's column i).
fn write_grid(dir: &Path, k: usize) {
    let image = Image { cells: [4, 1, 2], origin: DVec3::ZERO, spacing: DVec3::new(0.25, 0.1, 0.15) };
    let p: Vec<f64> = (0..8).map(|c| 1000.0 * (c % 4) as f64).collect();
    let mut w = std::io::BufWriter::new(std::fs::File::create(dir.join(format!("snapshots/fluid_{k:05}.vti"))).unwrap());
    write_image(&mut w, &image, &Attributes { scalars: Some("fluid_pressure"), vectors: None, arrays: &[Array::scalar("fluid_pressure", &p)] }).unwrap();
}

/// series.pvd and observables.csv for frames at `times` (frame k at times[k]), the ice
/// wall at 0.3 m throughout.
fn write_index(dir: &Path, times: &[f64]) {
    let sets: String = times
        .iter()
        .enumerate()
        .map(|(k, t)| format!("<DataSet timestep=\"{t:e}\" part=\"0\" file=\"snapshots/grains_{k:05}.vtu\"/>\n"))
        .collect();
    std::fs::write(dir.join("series.pvd"), format!("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\"><Collection>\n{sets}</Collection></VTKFile>\n")).unwrap();
    let rows: String = times.iter().map(|t| format!("{t:e},wet,3e-1\n")).collect();
    std::fs::write(dir.join("observables.csv"), format!("time,stage,wall_position\n{rows}")).unwrap();
}

/// The grains of the Fig 10 run: one pushed along +x (1 N), one along +z (2 N), one only
/// along y (no arrow in the x-z view), one with no force, and one pushed along +x (3 N)
/// hidden behind the second (larger y).
const WET: [Grain; 5] = [
    ([0.2, 0.0, 0.1], 0.03, [1.0, 0.0, 0.0]),
    ([0.5, 0.0, 0.1], 0.03, [0.0, 0.0, 2.0]),
    ([0.8, 0.0, 0.1], 0.03, [0.0, 5.0, 0.0]),
    ([0.95, 0.0, 0.1], 0.03, [0.0, 0.0, 0.0]),
    ([0.5, 0.05, 0.1], 0.02, [3.0, 0.0, 0.0]),
];

/// Runs `esker ARGS` and returns its stdout; panics with stderr if it fails.
fn ok(args: &[&std::ffi::OsStr]) -> String {
    let o = esker().args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Runs `esker ARGS`, which must fail without a panic; returns its stderr.
fn fails(args: &[&std::ffi::OsStr]) -> String {
    let o = esker().args(args).output().unwrap();
    let e = String::from_utf8(o.stderr).unwrap();
    assert!(!o.status.success(), "should fail");
    assert!(!e.contains("panicked"), "{e}");
    e
}

fn os(s: &str) -> &std::ffi::OsStr {
    s.as_ref()
}

/// A panel's plot as `esker render` reports it: (left, top, right, bottom) px and
/// (x0, x1, z0, z1) m.
type Layout = ((f64, f64, f64, f64), (f64, f64, f64, f64));

fn num(s: &str) -> f64 {
    s.trim_matches(|c: char| !c.is_ascii_digit() && c != '-' && c != '.').parse().unwrap()
}

/// The plot rectangles and data ranges `esker render` reports, one per panel.
fn layouts(stdout: &str) -> Vec<Layout> {
    stdout
        .lines()
        .filter_map(|l| l.trim().strip_prefix("plot pixels x "))
        .map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            let (lr, tb) = (w[0].split_once("..").unwrap(), w[2].split_once("..").unwrap());
            ((num(lr.0), num(tb.0), num(lr.1), num(tb.1)), (num(w[4]), num(w[6]), num(w[9]), num(w[11])))
        })
        .collect()
}

/// The colour bar's pixels as `esker render` reports them: left, top, right, bottom.
fn colour_bar(stdout: &str) -> (u32, u32, u32, u32) {
    let l = stdout.lines().find_map(|l| l.strip_prefix("colour bar pixels x ")).expect("a colour bar line");
    let w: Vec<&str> = l.split_whitespace().collect();
    let (lr, tb) = (w[0].split_once("..").unwrap(), w[2].split_once("..").unwrap());
    (num(lr.0) as u32, num(tb.0) as u32, num(lr.1) as u32, num(tb.1) as u32)
}

fn pixel_at(img: &image::RgbImage, lay: Layout, x: f64, z: f64) -> [u8; 3] {
    let ((l, t, r, b), (x0, x1, z0, z1)) = lay;
    let px = l + (x - x0) / (x1 - x0) * (r - l);
    let py = b - (z - z0) / (z1 - z0) * (b - t);
    img.get_pixel(px as u32, py as u32).0
}

/// Viridis as `esker render` draws it (matplotlib's table at 0, 1/8, ..., 1).
fn viridis(t: f64) -> [u8; 3] {
    const STOPS: [(u8, u8, u8); 9] =
        [(68, 1, 84), (71, 44, 122), (59, 81, 139), (44, 113, 142), (33, 144, 141), (39, 173, 129), (92, 200, 99), (170, 220, 50), (253, 231, 37)];
    let s = t.clamp(0.0, 1.0) * 8.0;
    let k = (s.floor() as usize).min(7);
    let f = s - k as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    [mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2)]
}

/// Where a colour lies on the colour map: the t in [0, 1] whose colour is nearest.
fn viridis_t(c: [u8; 3]) -> f64 {
    let d = |t: f64| viridis(t).iter().zip(c).map(|(a, b)| (*a as i32 - b as i32).pow(2)).sum::<i32>();
    (0..=1000).map(|k| k as f64 / 1000.0).min_by_key(|t| d(*t)).unwrap()
}

/// Fig 10: the x-z fluid force of each grain is an arrow from its centre, of the length
/// the scale gives, black over a white halo; a grain whose force has no x-z part gets
/// none; the pore pressure of the fluid grid fills the space between the grains (drawn
/// as outlines) and the colour bar is the pressure's, with its unit, monotonic from the
/// lowest value at the bottom to the highest at the top.
#[test]
fn fluid_force_arrows_are_drawn_over_the_pressure_field() {
    let run = tmp("fig10");
    write_frame(&run, 0, &WET);
    write_grid(&run, 0);
    write_index(&run, &[1.5]);
    let png = run.join("fig10.png");
    let out = ok(&[
        os("render"),
        run.as_os_str(),
        os("--arrows"),
        os("fluid_force"),
        os("--arrow-scale"),
        os("0.05"),
        os("--background"),
        os("fluid_pressure"),
        os("--width"),
        os("1000"),
        os("--out"),
        png.as_os_str(),
    ]);
    assert!(
        out.contains("5 grains, ice wall at z = 0.3000 m, `fluid_pressure` of 8 fluid cells, 2 arrows (the seen grains with a non-zero x-z `fluid_force`; 1 more behind nearer grains)"),
        "{out}"
    );
    assert!(out.contains("arrows: 5.0000e-2 m per N (fluid_force), legend arrow 2 N (fluid_force)"), "{out}");
    assert!(out.contains("fluid_pressure [Pa] from 0.0000e0 to 3.0000e3"), "{out}");
    let img = image::open(&png).unwrap().to_rgb8();
    assert_eq!(img.width(), 1000);
    let lay = layouts(&out)[0];
    let at = |x, z| pixel_at(&img, lay, x, z);
    // Whether a pixel within one of (x, z) is black (an arrow is one pixel wide).
    let black = |x: f64, z: f64| {
        let ((l, t, r, b), (x0, x1, z0, z1)) = lay;
        let (px, py) = (l + (x - x0) / (x1 - x0) * (r - l), b - (z - z0) / (z1 - z0) * (b - t));
        (-1..=1).any(|i| (-1..=1).any(|j| img.get_pixel((px as i32 + i) as u32, (py as i32 + j) as u32).0 == [0, 0, 0]))
    };
    // 1 N along x: 0.05 m long; 2 N along z: 0.1 m.
    assert!(black(0.2 + 0.04, 0.1), "the x arrow's shaft");
    assert!(black(0.5, 0.1 + 0.07), "the z arrow's shaft");
    assert!(!black(0.2 + 0.06, 0.1), "the x arrow ends at 0.05 m");
    assert!(!black(0.2, 0.1 + 0.02), "no arrow along z from the x-pushed grain");
    assert!(!black(0.5 + 0.02, 0.1) && !black(0.5 + 0.1, 0.1), "no arrow along x from the z-pushed grain, nor from the one behind it");
    // The grain pushed only along y, and the one without force: no arrow, the field shows.
    for x in [0.8, 0.95] {
        assert!(!black(x + 0.02, 0.1) && !black(x, 0.1 + 0.02) && !black(x, 0.1));
    }
    // Inside an outlined grain and between grains: the cell's pressure (columns of
    // 0.25 m: 0, 1, 2, 3 kPa over a 0-3 kPa colour bar).
    assert_eq!(at(0.8, 0.1 - 0.01), viridis(1.0), "grain at x = 0.8 m, cell 3 (3 kPa)");
    assert_eq!(at(0.2, 0.22), viridis(0.0), "cell 0 (0 kPa), in a gap");
    assert_eq!(at(0.35, 0.22), viridis(1.0 / 3.0), "cell 1 (1 kPa)");
    // The colour bar: from viridis(1) at its top to viridis(0) at its bottom, monotonic.
    let (x0, t, x1, b) = colour_bar(&out);
    let ts: Vec<f64> = (t + 1..b - 1).map(|y| viridis_t(img.get_pixel((x0 + x1) / 2, y).0)).collect();
    assert!(ts.windows(2).all(|w| w[1] <= w[0]), "not monotonic: {ts:?}");
    assert!(ts[0] > 0.98 && *ts.last().unwrap() < 0.02, "{} .. {}", ts[0], ts.last().unwrap());
    // The default scale: the 95th percentile (3 N) drawn one mean diameter (0.056 m) long.
    let out = ok(&[os("render"), run.as_os_str(), os("--arrows"), os("fluid_force"), os("--out"), png.as_os_str()]);
    assert!(out.contains("arrows: 1.8667e-2 m per N (fluid_force), legend arrow 2 N (fluid_force)"), "{out}");
    assert!(out.contains("vertical_displacement [m]"), "{out}");
    let _ = std::fs::remove_dir_all(&run);
}

/// Fig 11: a sweep of three runs at two times gives a grid, a row per time and a column
/// per run, on common axes; each panel is the frame nearest the time asked for.
#[test]
fn several_times_of_a_sweep_give_a_row_per_time_and_a_column_per_run() {
    let sweep = tmp("fig11");
    for g in ["-1e2", "-1e3", "-1e4"] {
        let run = sweep.join(format!("runs/dp_dx={g}"));
        write_frame(&run, 0, &WET);
        write_frame(&run, 1, &WET[..2]);
        write_frame(&run, 2, &WET[..3]);
        write_index(&run, &[0.0, 0.5, 1.0]);
    }
    let png = sweep.join("fig11.png");
    let out = ok(&[os("render"), sweep.as_os_str(), os("--field"), os("displacement"), os("--time"), os("0.4,1.2"), os("--width"), os("1500"), os("--out"), png.as_os_str()]);
    let lay = layouts(&out);
    assert_eq!(lay.len(), 6, "{out}");
    let frames: Vec<&str> = out.lines().filter(|l| l.contains("): frame ")).map(|l| l.split("): ").nth(1).unwrap()).collect();
    assert_eq!(frames.iter().map(|f| &f[..13]).collect::<Vec<_>>(), ["frame 1, t = "; 3].iter().chain(&["frame 2, t = "; 3]).copied().collect::<Vec<_>>(), "{out}");
    assert!(out.lines().filter(|l| l.starts_with("dp/dx = ") || l.starts_with("dp_dx = ")).count() == 6, "{out}");
    // Ordered by the swept value: -10, -1, -0.1 kPa/m left to right.
    let titles: Vec<&str> = out.lines().filter(|l| l.contains("): frame 1")).collect();
    assert!(titles[0].starts_with("dp_dx = -10000") && titles[2].starts_with("dp_dx = -100 "), "{titles:?}");
    // Rows share a top; columns share a left edge and the data ranges.
    assert_eq!((lay[0].0 .1, lay[1].0 .1, lay[2].0 .1), (lay[0].0 .1, lay[0].0 .1, lay[0].0 .1));
    assert!(lay[0].0 .2 < lay[1].0 .0 && lay[1].0 .2 < lay[2].0 .0);
    assert_eq!((lay[3].0 .0, lay[4].0 .0), (lay[0].0 .0, lay[1].0 .0));
    assert!(lay[3].0 .1 > lay[0].0 .3);
    assert!(lay.iter().all(|l| l.1 == lay[0].1));
    let img = image::open(&png).unwrap().to_rgb8();
    assert_eq!(img.width(), 1500);
    assert!(img.height() as f64 >= lay[5].0 .3);
    // |displacement| = x: the grain at 0.8 m (only in frame 2) is the brightest.
    assert_eq!(pixel_at(&img, lay[3], 0.8, 0.1), viridis(1.0));
    assert_ne!(pixel_at(&img, lay[0], 0.8, 0.1), viridis(1.0), "frame 1 has no grain there");
    // --columns overrides; --frame and --time exclude each other.
    let out = ok(&[os("render"), sweep.as_os_str(), os("--frame"), os("0,2"), os("--columns"), os("2"), os("--out"), png.as_os_str()]);
    let lay = layouts(&out);
    assert_eq!(lay.len(), 6);
    assert_eq!(lay[2].0 .0, lay[0].0 .0);
    let e = fails(&[os("render"), sweep.as_os_str(), os("--frame"), os("0"), os("--time"), os("1")]);
    assert!(e.contains("cannot be used with"), "{e}");
    let _ = std::fs::remove_dir_all(&sweep);
}

/// Bad input is an error that names the file and the field and lists what there is,
/// never a panic.
#[test]
fn render_errors_name_the_missing_field_frame_or_grid() {
    let run = tmp("errors");
    write_frame(&run, 0, &WET);
    write_grid(&run, 0);
    write_index(&run, &[0.5]);
    let e = fails(&[os("render"), run.as_os_str(), os("--arrows"), os("drag")]);
    assert!(e.contains("grains_00000.vtu: no vector field `drag` (nor `drag_x` and `drag_z`) for the arrows; fields: radius, vertical_displacement, fluid_force_x"), "{e}");
    let e = fails(&[os("render"), run.as_os_str(), os("--arrows"), os("radius")]);
    assert!(e.contains("point field `radius` has 1 components; arrows need a vector"), "{e}");
    let e = fails(&[os("render"), run.as_os_str(), os("--background"), os("porosity")]);
    assert!(e.contains("fluid_00000.vti: no cell field `porosity`; fields: fluid_pressure"), "{e}");
    let e = fails(&[os("render"), run.as_os_str(), os("--field"), os("pressure")]);
    assert!(e.contains("no point field `pressure`; fields: radius, vertical_displacement, fluid_force_x, fluid_force_y, fluid_force_z, displacement"), "{e}");
    let e = fails(&[os("render"), run.as_os_str(), os("--frame"), os("0,4")]);
    assert!(e.contains("snapshots: no frame 4 (frames: 0)"), "{e}");
    let e = fails(&[os("render"), run.as_os_str(), os("--arrow-scale"), os("1")]);
    assert!(e.contains("--arrows"), "{e}");
    let e = fails(&[os("render"), run.as_os_str(), os("--arrows"), os("fluid_force"), os("--arrow-scale"), os("-1")]);
    assert!(e.contains("--arrow-scale -1: the arrows' length per unit must be a positive number of metres"), "{e}");
    let e = fails(&[os("render"), run.as_os_str(), os("--columns"), os("0")]);
    assert!(e.contains("--columns 0"), "{e}");
    // A dry run has no fluid grid; a run without series.pvd has no frame times.
    std::fs::remove_file(run.join("snapshots/fluid_00000.vti")).unwrap();
    let e = fails(&[os("render"), run.as_os_str(), os("--background"), os("fluid_pressure")]);
    assert!(e.contains("fluid_00000.vti: no fluid grid for frame 0 (a run without the darcy module has none)"), "{e}");
    std::fs::remove_file(run.join("series.pvd")).unwrap();
    let e = fails(&[os("render"), run.as_os_str(), os("--time"), os("1")]);
    assert!(e.contains("series.pvd: no grain frame times"), "{e}");
    // A run folder without snapshots.
    std::fs::remove_dir_all(run.join("snapshots")).unwrap();
    let e = fails(&[os("render"), run.as_os_str()]);
    assert!(e.contains("snapshots") && e.contains("fields_interval"), "{e}");
    let _ = std::fs::remove_dir_all(&run);
}

/// A continuum run folder: summary.json naming the scenario, profiles.csv with two times
/// (S = k · s at t = 0, and 2k · s at the end), S_max = 1, P_c = 100 Pa.
fn continuum_run(dir: &Path, k: f64) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("summary.json"), r#"{"scenario":"continuum-channel","status":"completed"}"#).unwrap();
    let mut csv = String::from("time,s,Q,P_c,P_i,P_w,Q_s,S,S_max,dS_dt\n");
    for (t, f) in [(0.0, 1.0), (172800.0, 2.0)] {
        for s in 0..=10 {
            let s = s as f64 * 100.0;
            csv += &format!("{t},{s},0,100,200,100,0,{},1,0\n", f * k * s);
        }
    }
    std::fs::write(dir.join("profiles.csv"), csv).unwrap();
}

/// Fig 12 beside the paper's closure: two continuum runs' profiles on one figure, one
/// legend entry per run and column below the plot, at the last profile by default or at
/// the one nearest --time; an unknown column lists the columns there are.
#[test]
fn profiles_of_two_runs_are_drawn_on_one_figure() {
    let dir = tmp("fig12");
    let (paper, own) = (dir.join("paper"), dir.join("own"));
    continuum_run(&paper, 1e-3);
    continuum_run(&own, 2e-3);
    let figs = dir.join("figs");
    let out = ok(&[os("plot"), paper.as_os_str(), os("S"), os("S_max"), os("--compare"), own.as_os_str(), os("--profile"), os("--together"), os("--out"), figs.as_os_str()]);
    assert!(out.contains("profile_S+S_max.png (4 curves, 44 points)"), "{out}");
    assert!(out.contains("continuum-channel (paper): profile at t = 172800 s (2.000 d)"), "{out}");
    let img = image::open(figs.join("profile_S+S_max.png")).unwrap().to_rgb8();
    assert_eq!(img.width(), 900);
    assert!(img.height() > 600, "a legend strip below the plot");
    // Four colours in the legend strip, none of them in the strip's share of the plot.
    const PALETTE: [[u8; 3]; 4] = [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40]];
    for c in PALETTE {
        assert!((600..img.height()).any(|y| (0..img.width()).any(|x| img.get_pixel(x, y).0 == c)), "{c:?} not in the legend");
    }
    // One figure per column without --together, labelled by the given names.
    let out = ok(&[
        os("plot"),
        paper.as_os_str(),
        os("S"),
        os("P_c"),
        os("--compare"),
        own.as_os_str(),
        os("--profile"),
        os("--time"),
        os("1"),
        os("--label"),
        os("paper's a, b"),
        os("--label"),
        os("esker's fit"),
        os("--out"),
        figs.as_os_str(),
    ]);
    assert!(out.contains("profile_S.png (2 curves, 22 points)") && out.contains("profile_P_c.png (2 curves"), "{out}");
    assert!(out.contains("esker's fit: profile at t = 0 s"), "{out}");
    // A log scale leaves out the zeros (S = 0 at s = 0 in both frames of both runs).
    let out = ok(&[os("plot"), paper.as_os_str(), os("S"), os("--compare"), own.as_os_str(), os("--profile"), os("--log-y"), os("--out"), figs.as_os_str()]);
    assert!(out.contains("profile_S.png (2 curves, 22 points; 2 values ≤ 0 left out of the log scale)"), "{out}");
    let e = fails(&[os("plot"), paper.as_os_str(), os("W"), os("--profile")]);
    assert!(e.contains("profiles.csv: no profile column `W`; available: Q, P_c, P_i, P_w, Q_s, S, S_max, dS_dt"), "{e}");
    let e = fails(&[os("plot"), paper.as_os_str(), os("S"), os("--profile"), os("--compare"), own.as_os_str(), os("--label"), os("one")]);
    assert!(e.contains("1 --label for 2 runs"), "{e}");
    let e = fails(&[os("plot"), dir.as_os_str(), os("S"), os("--profile")]);
    assert!(e.contains("profiles.csv (profiles are written by the continuum model)"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Observables of two runs on one figure (e.g. mean displacement of two N, Fig 5):
/// one curve per run, the legend below the plot.
#[test]
fn observables_of_two_runs_are_compared() {
    let dir = tmp("compare");
    let (a, b) = (dir.join("a"), dir.join("b"));
    for (d, w) in [(&a, "1e-1"), (&b, "2e-1")] {
        std::fs::create_dir_all(d).unwrap();
        std::fs::write(d.join("observables.csv"), format!("time,stage,channel_width\n0e0,main,{w}\n1e0,main,{w}\n")).unwrap();
    }
    let out = ok(&[os("plot"), a.as_os_str(), os("channel_width"), os("--compare"), b.as_os_str()]);
    assert!(out.contains("channel_width.png (2 curves, 4 points)"), "{out}");
    let img = image::open(a.join("channel_width.png")).unwrap().to_rgb8();
    assert!(img.height() > 600);
    let e = fails(&[os("plot"), a.as_os_str(), os("width")]);
    assert!(e.contains("observables.csv: no observable `width`; available: channel_width"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Fig 10 on a real wet run (the darcy module's own binary `.vti` and the grains'
/// `fluid_force_*`): every grain with a non-zero x-z force is counted once, drawn or
/// hidden; the field under the grains is the grid's, column for column; and the forces
/// point down the drawn pressure gradient (Eq 12: f = −V ∇p + buoyancy), so the field
/// is not drawn mirrored.
#[test]
fn a_real_wet_run_draws_its_fluid_forces_over_its_pressure() {
    let run = tmp("tiny-wet");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/tiny-wet.ron");
    ok(&[os("run"), os("--quiet"), os("--threads"), os("1"), os("--out"), run.as_os_str(), scene.as_os_str()]);
    let png = run.join("fig10.png");
    let out = ok(&[os("render"), run.as_os_str(), os("--arrows"), os("fluid_force"), os("--background"), os("fluid_pressure"), os("--out"), png.as_os_str()]);
    // Its pressures, 14-20 kPa, are labelled in kPa.
    assert!(out.contains("fluid_pressure [kPa] from 1"), "{out}");
    let frame = esker_analysis::frames::read_frame(&run.join("snapshots/grains_00002.vtu"), esker_analysis::frames::Fields::All).unwrap();
    let (fx, fz) = (frame.scalar("fluid_force_x").unwrap(), frame.scalar("fluid_force_z").unwrap());
    let nonzero = fx.iter().zip(fz).filter(|(x, z)| **x != 0.0 || **z != 0.0).count();
    assert!(nonzero > 0);
    let line = out.lines().find(|l| l.contains(" arrows (the seen grains")).expect("an arrow count");
    // "... 96 grains, ..., N arrows (the seen grains ...; M more behind nearer grains)"
    let drawn: usize = line.split(" arrows (the seen grains").next().unwrap().rsplit(", ").next().unwrap().parse().unwrap();
    let hidden: usize = line.rsplit("; ").next().unwrap().split(' ').next().unwrap().parse().unwrap();
    assert_eq!(drawn + hidden, nonzero, "{line}");
    assert!(drawn > 0 && hidden > 0, "{line}");
    // The grid, as the figure should show it: columns of cells along x.
    let grid = esker_analysis::fluid_grid::read_fluid_grid(&run.join("snapshots/fluid_00002.vti")).unwrap();
    let cells = grid.xz_mean("fluid_pressure").unwrap();
    let nx = grid.cells[0];
    let (lo, hi) = cells.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), c| (l.min(c.value), h.max(c.value)));
    assert!(hi > lo, "a pressure gradient");
    let img = image::open(&png).unwrap().to_rgb8();
    let lay = layouts(&out)[0];
    // The pixel just under the ice wall at each column's centre, if no grain outline or
    // arrow is there: the column's top cell colour.
    let top = cells.len() - nx;
    let mut checked = 0;
    for c in &cells[top..] {
        let x = 0.5 * (c.x.0 + c.x.1);
        let z = c.z.0 + 0.2 * (c.z.1 - c.z.0);
        let want = viridis((c.value - lo) / (hi - lo));
        let got = pixel_at(&img, lay, x, z);
        if got == want {
            checked += 1;
        } else {
            assert!(got == [70, 70, 70] || got == [0, 0, 0] || got == [255, 255, 255], "cell at x = {x}: {got:?}, want {want:?}");
        }
    }
    assert!(checked > 0, "no cell's colour seen");
    // Eq 12: the mean horizontal force points from the high-pressure side to the low one.
    let dp = cells[top + nx - 1].value - cells[top].value;
    let mean_fx = fx.iter().sum::<f64>() / fx.len() as f64;
    assert!(dp * mean_fx < 0.0, "dp = {dp} Pa across the grid, mean f_x = {mean_fx} N");
    let _ = std::fs::remove_dir_all(&run);
}
