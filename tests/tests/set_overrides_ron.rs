//! `--set path=value` values written as RON (`Some("x")`, `None`, variants, structs) are
//! read as RON, plain words stay strings, and a value the scenario does not take is
//! refused naming its assignment.

use std::path::Path;

use esker_core::scenario::load_str;

const CHANNEL: &str = r#"(
    name: "t",
    modules: [(plugin: "continuum-channel", params: (nodes: 20, length: 100.0))],
    stages: [(name: "main", duration: 10.0)],
)"#;

fn load(overrides: &[&str]) -> Result<serde_json::Value, String> {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    load_str(CHANNEL, Path::new("x.ron"), &esker_tests::registry(), &overrides)
        .map(|l| serde_json::to_value(&l.scenario).unwrap())
        .map_err(|e| e.to_string())
}

fn closure(json: &serde_json::Value) -> &serde_json::Value {
    &json["modules"][0]["params"]["closure"]
}

#[test]
fn an_option_field_takes_some_as_ron() {
    let json = load(&[r#"modules.continuum-channel.closure.fit_file=Some("fit.json")"#]).expect("applies");
    assert_eq!(closure(&json)["Plastic"]["fit_file"], "fit.json");
    // Back to None.
    let json = load(&[r#"modules.continuum-channel.closure.fit_file=Some("fit.json")"#, "modules.continuum-channel.closure.fit_file=None"])
        .expect("applies");
    assert_eq!(closure(&json)["Plastic"]["fit_file"], serde_json::Value::Null);
    // A JSON string is taken as it was.
    let json = load(&[r#"modules.continuum-channel.closure.fit_file="fit.json""#]).expect("applies");
    assert_eq!(closure(&json)["Plastic"]["fit_file"], "fit.json");
}

#[test]
fn variants_and_structs_are_read_as_ron() {
    // A unit variant, then a whole struct variant with a field left to its default.
    let json = load(&["modules.continuum-channel.closure.overpressure=Extrapolate"]).expect("applies");
    assert_eq!(closure(&json)["Plastic"]["overpressure"], "Extrapolate");
    let json = load(&["modules.continuum-channel.closure=Viscous(viscosity: 2e10, exponent: 3)"]).expect("applies");
    assert_eq!(closure(&json)["Viscous"]["viscosity"], 2e10);
    assert_eq!(closure(&json)["Viscous"]["exponent"], 3.0);
    assert_eq!(closure(&json)["Viscous"]["max_area"], 10.0);
    // A variant with an Option inside, written as the scenario file writes it.
    let json = load(&[r#"modules.continuum-channel.closure=Plastic(fit_file: Some("f.json"), overpressure: Clamp)"#]).expect("applies");
    assert_eq!(closure(&json)["Plastic"]["fit_file"], "f.json");
    assert_eq!(closure(&json)["Plastic"]["overpressure"], "Clamp");
}

#[test]
fn plain_words_stay_strings() {
    let json = load(&["name=foo"]).expect("applies");
    assert_eq!(json["name"], "foo");
    // A word that reads as RON (`None`) where the field takes a string.
    let json = load(&["name=None", "stages[0].name=(a: 1)"]).expect("applies");
    assert_eq!(json["name"], "None");
    assert_eq!(json["stages"][0]["name"], "(a: 1)");
    let json = load(&["name=a run, the second"]).expect("applies");
    assert_eq!(json["name"], "a run, the second");
}

#[test]
fn a_value_the_field_does_not_take_names_its_assignment() {
    let e = load(&["name=ok", r#"modules.continuum-channel.closure.fit_file=Some(3)"#, "stages[0].duration=5"]).unwrap_err();
    assert!(e.starts_with("--set modules.continuum-channel.closure.fit_file=Some(3):"), "{e}");
    assert!(e.contains("fit_file") && e.contains("read as RON"), "{e}");
    let e = load(&["modules.continuum-channel.closure=Plastic(fit_file: Some(1e400))"]).unwrap_err();
    assert!(e.contains("closure") && e.contains("finite"), "{e}");
}
