//! Bad scenarios get clear errors naming the file, the line:column and the field.

use std::path::Path;

use esker_core::error::ScenarioError;
use esker_core::scenario::load_str;

const GOOD: &str = r#"(
    name: "t",
    grains: Some(Lattice((lo: (0.0, 0.0, 0.0), counts: (2, 2, 2), spacing: 0.03, radius: (0.008, 0.012)))),
    domain: Some((lo: (0.0, 0.0, 0.0), hi: (0.1, 0.1, 0.2))),
    modules: [
        (plugin: "hookean-coulomb", params: (youngs_modulus: 7e8)),
        (plugin: "ice-wall", params: (normal_stress: 10e3)),
    ],
    stages: [(name: "main", duration: 0.01)],
)"#;

fn load(text: &str) -> Result<esker_core::scenario::LoadedScenario, ScenarioError> {
    load_str(text, Path::new("scenarios/bad.ron"), &esker_tests::registry(), &[])
}

fn err(text: &str) -> String {
    match load(text) {
        Ok(_) => panic!("the scenario should have been refused"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_good_scenario_loads() {
    let l = load(GOOD).expect("loads");
    assert_eq!(l.scenario.modules.len(), 2);
}

#[test]
fn malformed_ron_names_file_line_and_column() {
    let text = GOOD.replace("stages: [(name: \"main\", duration: 0.01)],", "stages: [(name: \"main\" duration: 0.01)],");
    let e = err(&text);
    assert!(e.starts_with("scenarios/bad.ron:9:"), "{e}");
    assert!(!e.contains(".?"), "{e}");
    assert!(e.contains("field `stages[0]"), "{e}");
}

#[test]
fn unknown_field_is_refused_with_its_path() {
    let text = GOOD.replace("(youngs_modulus: 7e8)", "(youngs_modulus: 7e8, youngs_modulos: 1.0)");
    let e = err(&text);
    assert!(e.contains("scenarios/bad.ron:6:"), "{e}");
    assert!(e.contains("modules[0].params"), "{e}");
    assert!(e.contains("youngs_modulos"), "{e}");
    let text = GOOD.replace("name: \"t\",", "name: \"t\", colour: 3,");
    let e = err(&text);
    assert!(e.contains("colour") && e.contains("scenarios/bad.ron:2:"), "{e}");
}

#[test]
fn unknown_plugin_lists_the_registered_ones() {
    let text = GOOD.replace("\"ice-wall\"", "\"ice-wal\"");
    match load(&text) {
        Err(ScenarioError::UnknownPlugin { location, name, known }) => {
            assert_eq!(name, "ice-wal");
            assert_eq!(location.line_col.map(|l| l.0), Some(7));
            assert!(known.contains("ice-wall") && known.contains("hookean-coulomb"), "{known}");
            let msg = ScenarioError::UnknownPlugin { location, name, known }.to_string();
            assert!(msg.contains("unknown plugin `ice-wal`") && msg.contains("scenarios/bad.ron:7:"), "{msg}");
        }
        other => panic!("expected UnknownPlugin, got {other:?}"),
    }
}

#[test]
fn unphysical_values_are_refused_before_the_run() {
    let cases = [
        ("(normal_stress: 10e3)", "(normal_stress: -5e3)", "modules[1].params.normal_stress", 7, "≥ 0"),
        ("radius: (0.008, 0.012)", "radius: (-0.008, 0.012)", "grains.radius", 3, "positive"),
        ("(youngs_modulus: 7e8)", "(youngs_modulus: 0.0)", "modules[0].params.youngs_modulus", 6, "positive"),
        ("duration: 0.01", "duration: -1.0", "stages[0].duration", 9, "positive"),
    ];
    for (from, to, field, line, words) in cases {
        let e = err(&GOOD.replace(from, to));
        assert!(e.contains(&format!("field `{field}`")), "{e}");
        assert!(e.contains(&format!("scenarios/bad.ron:{line}:")), "{field}: {e}");
        assert!(e.contains(words), "{e}");
    }
    // ε ≥ 1 is refused.
    let text = GOOD.replace("stages:", "integration: (safety_factor: 1.0),\n    stages:");
    let e = err(&text);
    assert!(e.contains("integration.safety_factor") && e.contains("(0, 1)"), "{e}");
}

#[test]
fn overrides_are_applied_and_checked() {
    let reg = esker_tests::registry();
    let p = Path::new("x.ron");
    let l = load_str(GOOD, p, &reg, &["modules.ice-wall.normal_stress=5e3".into(), "stages[0].duration=0.5".into()])
        .expect("overrides apply");
    assert_eq!(l.scenario.stages[0].duration, 0.5);
    let json = serde_json::to_value(&l.scenario).unwrap();
    assert_eq!(json["modules"][1]["params"]["normal_stress"], 5e3);
    // An override that makes the scene unphysical is refused like the file would be.
    let e = load_str(GOOD, p, &reg, &["modules.ice-wall.normal_stress=-1".into()]).unwrap_err().to_string();
    assert!(e.contains("normal_stress") && e.contains("≥ 0"), "{e}");
    // An unknown path names what exists.
    let e = load_str(GOOD, p, &reg, &["modules.ice-wall.normal_stres=1".into()]).unwrap_err().to_string();
    assert!(e.contains("no field `normal_stres`") && e.contains("normal_stress"), "{e}");
}
