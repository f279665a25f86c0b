//! `esker bench --scenario S --replicate K / --crop-x L`: the same bed in a bigger or a
//! smaller box, for the cost per grain-step against the number of grains.

use std::path::PathBuf;
use std::process::Command;

/// A 4 × 4 × 3 lattice, periodic in y with a period of exactly four spacings, walls on
/// x and z.
const SCENE: &str = r#"(
    name: "bench-resize",
    grains: Some(Lattice((lo: (0.0, 0.0, 0.0), counts: (4, 4, 3), spacing: 0.025, radius: (0.01, 0.011), density: 2600.0))),
    domain: Some((lo: (0.0, 0.0, 0.0), hi: (0.1, 0.1, 0.2), periodic: (false, true, false))),
    integration: (safety_factor: 0.07),
    modules: [
        (plugin: "hookean-coulomb", params: (youngs_modulus: 7e8, friction: 0.5)),
        (plugin: "gravity"),
        (plugin: "lateral-walls", params: (faces: ["x-", "x+", "z-", "z+"])),
    ],
    stages: [(name: "run", duration: 1.0)],
)"#;

fn scene(name: &str, text: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("esker-bench-resize-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join("scene.ron");
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs the bench on `path` with `extra` options; (exit ok, stdout, stderr).
fn bench(path: &PathBuf, extra: &[&str]) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_esker"))
        .args(["bench", "--steps", "5", "--repeats", "1", "--threads", "1", "--scenario"])
        .arg(path)
        .args(extra)
        .output()
        .unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into(), String::from_utf8_lossy(&o.stderr).into())
}

/// The grain count of the `threads 1:` line.
fn grains(out: &str) -> usize {
    let line = out.lines().find(|l| l.starts_with("threads 1:")).unwrap_or_else(|| panic!("no result line in\n{out}"));
    let before = line.split(" grains,").next().unwrap();
    before.rsplit(' ').next().unwrap().parse().unwrap()
}

#[test]
fn replicate_multiplies_the_bed_and_crop_keeps_the_grains_inside_the_cut() {
    let p = scene("ok", SCENE);
    let (ok, base, err) = bench(&p, &[]);
    assert!(ok, "{err}");
    assert_eq!(grains(&base), 48);
    let (ok, three, err) = bench(&p, &["--replicate", "3"]);
    assert!(ok, "{err}");
    assert_eq!(grains(&three), 144);
    assert!(three.contains("resized"), "{three}");
    // Columns at x = 0.0125, 0.0375, 0.0625, 0.0875 with r ≤ 0.011: a cut at 0.05 keeps
    // the first two.
    let (ok, cut, err) = bench(&p, &["--crop-x", "0.05"]);
    assert!(ok, "{err}");
    assert_eq!(grains(&cut), 24);
    let (ok, both, err) = bench(&p, &["--crop-x", "0.05", "--replicate", "2"]);
    assert!(ok, "{err}");
    assert_eq!(grains(&both), 48);
}

#[test]
fn resizing_refuses_what_it_cannot_do() {
    let closed = scene("closed", &SCENE.replace("periodic: (false, true, false)", "periodic: (false, false, false)").replace(r#"faces: ["x-", "x+", "z-", "z+"]"#, r#"faces: ["x-", "x+", "y-", "y+", "z-", "z+"]"#));
    let (ok, _, err) = bench(&closed, &["--replicate", "2"]);
    assert!(!ok);
    assert!(err.contains("no periodic axis") && err.contains("scene.ron"), "{err}");
    let p = scene("bad", SCENE);
    for (args, says) in [
        (&["--crop-x", "0.001"][..], "no grain"),
        (&["--crop-x=-1"][..], "positive length"),
        (&["--replicate", "0"][..], "at least 1"),
    ] {
        let (ok, _, err) = bench(&p, args);
        assert!(!ok, "{args:?}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let (ok, _, err) = Command::new(env!("CARGO_BIN_EXE_esker"))
        .args(["bench", "--grains", "10", "--replicate", "2"])
        .output()
        .map(|o| (o.status.success(), (), String::from_utf8_lossy(&o.stderr).to_string()))
        .unwrap();
    assert!(!ok);
    assert!(err.contains("give --scenario"), "{err}");
}
