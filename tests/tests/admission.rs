//! What `esker validate` refuses before a run (issue 18): everything the run would
//! refuse or get wrong, numbers that are not finite, checkpoint settings kept out of the
//! run's key, and a bounded fuzz of the scenario loader (no panic, no hang, every
//! refusal names a position).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use esker_core::error::ScenarioError;
use esker_core::scenario::{load_str, LoadedScenario};

const GOOD: &str = r#"(
    name: "t",
    grains: Some(Lattice((lo: (0.0, 0.0, 0.0), counts: (2, 2, 2), spacing: 0.03, radius: (0.008, 0.012)))),
    domain: Some((lo: (0.0, 0.0, 0.0), hi: (0.1, 0.1, 0.2))),
    modules: [
        (plugin: "hookean-coulomb", params: (youngs_modulus: 7e8)),
        (plugin: "gravity"),
        (plugin: "ice-wall", params: (normal_stress: 10e3)),
    ],
    stages: [(name: "main", duration: 0.01)],
    expect: [Final(observable: "wall_stress", min: 0.0, max: 1e6)],
)"#;

fn load(text: &str, sets: &[&str]) -> Result<LoadedScenario, ScenarioError> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    load_str(text, Path::new("scenarios/bad.ron"), &esker_tests::registry(), &sets)
}

/// What `esker validate` checks: loading (with validation), admission and the probe build.
fn validate(text: &str, sets: &[&str]) -> Result<(), ScenarioError> {
    let l = load(text, sets)?;
    esker_core::admission::admit(&l)?;
    esker_core::assemble::check_build(&l)
}

fn refusal(text: &str, sets: &[&str]) -> String {
    match validate(text, sets) {
        Ok(()) => panic!("validate let it pass: {sets:?}\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_good_scenario_passes() {
    validate(GOOD, &[]).expect("passes");
}

/// Issue 18, defect 6: each of these passed `validate`, and the run then refused it late,
/// misleadingly, or not at all (gravity twice doubled gravity silently; an expectation on
/// an unknown observable failed only after the run).
#[test]
fn validate_refuses_what_the_run_would_refuse() {
    let cases: [(&str, &str, &str, &str); 7] = [
        ("spacing: 0.03", "spacing: NaN", "grains.spacing", "NaN is not a number"),
        ("counts: (2, 2, 2)", "counts: (2, 0, 2)", "grains.counts", "has no grains"),
        ("(plugin: \"gravity\"),", "(plugin: \"gravity\"), (plugin: \"gravity\"),", "modules[2]", "listed twice"),
        ("observable: \"wall_stress\"", "observable: \"wall_stres\"", "expect[0].observable", "no observable `wall_stres`"),
        ("counts: (2, 2, 2)", "counts: (2, 2, 20)", "grains.lo", "outside the box"),
        (
            "grains: Some(Lattice((lo: (0.0, 0.0, 0.0), counts: (2, 2, 2), spacing: 0.03, radius: (0.008, 0.012))))",
            "grains: Some(Random((count: 0, lo: (0.0, 0.0, 0.0), hi: (0.1, 0.1, 0.1), radius: (0.008, 0.012))))",
            "grains.count",
            "places no grains",
        ),
        (
            "grains: Some(Lattice((lo: (0.0, 0.0, 0.0), counts: (2, 2, 2), spacing: 0.03, radius: (0.008, 0.012))))",
            "grains: Some(Explicit((grains: [])))",
            "grains.grains",
            "empty",
        ),
    ];
    for (from, to, field, words) in cases {
        assert!(GOOD.contains(from), "{from}");
        let e = refusal(&GOOD.replace(from, to), &[]);
        assert!(e.contains(&format!("field `{field}`")) && e.contains(words), "{field}: {e}");
        assert!(e.starts_with("scenarios/bad.ron:"), "no position: {e}");
        let pos: Vec<&str> = e.split(':').take(3).collect();
        assert!(pos[1].parse::<usize>().is_ok() && pos[2].split(' ').next().unwrap().parse::<usize>().is_ok(), "no line:column: {e}");
    }
    // A steady test on an observable the scene lacks would never hold.
    let steady = GOOD.replace(
        "duration: 0.01)",
        "duration: 0.01, steady: Some((window: 0.005, tolerances: [(\"chanel_width\", 0.01)])))",
    );
    let e = refusal(&steady, &[]);
    assert!(e.contains("stages[0].steady.tolerances[0]") && e.contains("chanel_width"), "{e}");
}

/// Issue 18, defect 8: `--set x=NaN`, `inf` or `1e400` were reported as "invalid type:
/// null, expected f64", and `inf` in a file as "must be ≥ 0". Each names the field and
/// says the number is not finite.
#[test]
fn numbers_that_are_not_finite_are_named_as_such() {
    for v in ["NaN", "inf", "-inf", "1e400"] {
        let e = refusal(GOOD, &[&format!("modules.ice-wall.normal_stress={v}")]);
        assert!(e.contains("normal_stress") && e.contains("not a finite number") && !e.contains("null"), "{v}: {e}");
    }
    for v in ["inf", "1e400", "NaN"] {
        let e = refusal(&GOOD.replace("normal_stress: 10e3", &format!("normal_stress: {v}")), &[]);
        assert!(e.contains("modules[2].params.normal_stress") && e.contains("scenarios/bad.ron:8:"), "{v}: {e}");
        assert!(e.contains(if v == "NaN" { "NaN is not a number" } else { "not a finite number" }) && !e.contains("≥ 0"), "{v}: {e}");
    }
    // An expectation's bound may be infinite (no bound).
    validate(&GOOD.replace("max: 1e6", "max: inf"), &[]).expect("an infinite bound is allowed");
}

/// Issue 18, defect 5: a sweep file read as a scenario gave "Unexpected field named
/// `scenario`in `Scenario`" (ron's message lacks the space).
#[test]
fn ron_field_messages_have_their_space() {
    let e = load("(name: \"s\", scenario: \"x.ron\", modules: [], stages: [])", &[]).unwrap_err().to_string();
    assert!(e.contains("`scenario` in `Scenario`") && !e.contains("`in `"), "{e}");
}

/// Issue 18, defect 7: the checkpoint interval (wall clock) was part of the run's key, so
/// a run with `--set output.checkpoint_interval=10` could not be resumed with another
/// interval nor adopted, although its state is the default run's bit for bit. Checkpoint
/// settings, as overrides or in the text, change neither key; anything else still does,
/// and a text without them hashes as before.
#[test]
fn checkpoint_settings_are_not_part_of_the_keys() {
    use esker_core::prepare::{cache_key, run_key};
    let base = load(GOOD, &[]).unwrap();
    for sets in [&["output.checkpoint_interval=10"][..], &["output.checkpoint_count=3", "output.checkpoint_interval=null"][..]] {
        let l = load(GOOD, sets).unwrap();
        assert_eq!(run_key(&l).unwrap(), run_key(&base).unwrap(), "{sets:?}");
        assert_eq!(cache_key(&l).unwrap(), cache_key(&base).unwrap(), "{sets:?}");
    }
    let plain = load(&GOOD.replace("stages:", "output: (interval: 0.002),\n    stages:"), &[]).unwrap();
    for with in [
        "output: (interval: 0.002, checkpoint_interval: Some(5.0), checkpoint_count: 4),",
        "output: (checkpoint_count: 2, interval: 0.002),",
        "output: (interval: 0.002, checkpoint_interval: None),",
    ] {
        let l = load(&GOOD.replace("stages:", &format!("{with}\n    stages:")), &[]).unwrap();
        assert_eq!(run_key(&l).unwrap(), run_key(&plain).unwrap(), "{with}");
        assert_eq!(cache_key(&l).unwrap(), cache_key(&plain).unwrap(), "{with}");
    }
    let other = load(GOOD, &["seed=2"]).unwrap();
    assert_ne!(run_key(&other).unwrap(), run_key(&base).unwrap());
    let other = load(&GOOD.replace("stages:", "output: (interval: 0.001),\n    stages:"), &[]).unwrap();
    assert_ne!(cache_key(&other).unwrap(), cache_key(&base).unwrap());
    assert_eq!(esker_core::scenario::without_checkpoint_settings(GOOD), GOOD);
}

// ---------------------------------------------------------------------------------------
// A bounded fuzz of the scenario loader.

/// A small deterministic generator (SplitMix64), so a failure replays with its case number.
struct Gen(u64);

impl Gen {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Every shipped scenario (and test scene), with its path: mutations are read relative to
/// the original's folder, so preparations resolve.
fn shipped() -> Vec<(PathBuf, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf();
    let mut out = Vec::new();
    let mut stack = vec![root.join("scenarios"), root.join("tests/scenarios"), root.join("tui/tests/cli")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "ron") {
                out.push((p.clone(), std::fs::read_to_string(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

const TOKENS: &[&str] = &[
    "NaN", "inf", "-inf", "1e400", "-1", "0", "0.0", "8000000000", "18446744073709551615", "-0.0", "1e-300", "\"\"", "\"x\"",
    "None", "Some(", "(", ")", "[", "]", ",", ":", "true", "Lattice", "Random", "\"gravity\"", "\"ice-wall\"", "//", "/*", "\u{feff}",
    "é", "\"\\u{0}\"", "r#\"", "#",
];

/// One mutation of `text`: a byte flipped, a span deleted or duplicated, a token
/// inserted, or a number replaced by an extreme one.
fn mutate(text: &str, g: &mut Gen) -> String {
    let mut b = text.as_bytes().to_vec();
    for _ in 0..1 + g.below(3) {
        if b.is_empty() {
            break;
        }
        let at = g.below(b.len());
        match g.below(6) {
            0 => b[at] = (g.next() & 0x7f) as u8,
            1 => {
                let len = 1 + g.below(40);
                b.drain(at..(at + len).min(b.len()));
            }
            2 => {
                let len = 1 + g.below(80);
                let span: Vec<u8> = b[at..(at + len).min(b.len())].to_vec();
                b.splice(at..at, span);
            }
            3 => {
                let t = TOKENS[g.below(TOKENS.len())];
                b.splice(at..at, t.bytes());
            }
            _ => {
                // Replace the number that starts at or after `at`.
                if let Some(k) = b[at..].iter().position(|c| c.is_ascii_digit()) {
                    let s = at + k;
                    let e = s + b[s..].iter().position(|c| !(c.is_ascii_digit() || b".eE-+".contains(c))).unwrap_or(b.len() - s);
                    let t = ["NaN", "inf", "1e400", "-1", "0", "8000000000", "1e-320", "3.5", "-7e9"][g.below(9)];
                    b.splice(s..e, t.bytes());
                }
            }
        }
    }
    String::from_utf8_lossy(&b).into_owned()
}

/// Issue 18 ("faults tested"): 10,000 mutated copies of the shipped scenarios through the
/// loader and `validate`'s checks: no panic, none takes more than 5 s (a hang bound, not a
/// speed test: each takes well under a millisecond to tens of milliseconds), and every
/// refusal of the text names a line:column. The counts are printed for the README.
#[test]
fn fuzzed_scenarios_never_panic_or_hang_and_every_refusal_names_a_position() {
    let cases: usize = std::env::var("ESKER_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(10_000);
    let sources = shipped();
    assert!(sources.len() >= 20, "{} scenarios found", sources.len());
    let registry = esker_tests::registry();
    // A mutated count that the machine could hold is still not built in a test process
    // (the probe builds a continuum model's grid whole): a limit of 200 MB for this binary.
    std::env::set_var("ESKER_MEMORY_LIMIT", "200M");
    let mut g = Gen(0x5eed_0018);
    let (mut accepted, mut refused, mut panics) = (0usize, 0usize, 0usize);
    let mut unplaced = Vec::new();
    let mut slowest = Duration::ZERO;
    let started = Instant::now();
    let quiet = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for case in 0..cases {
        let (path, text) = &sources[g.below(sources.len())];
        let mutated = mutate(text, &mut g);
        let t0 = Instant::now();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            load_str(&mutated, path, &registry, &[]).and_then(|l| {
                esker_core::admission::admit(&l)?;
                esker_core::assemble::check_build(&l)
            })
        }));
        let took = t0.elapsed();
        slowest = slowest.max(took);
        assert!(took < Duration::from_secs(5), "case {case} ({}) took {took:?}:\n{mutated}", path.display());
        match r {
            Err(_) => {
                panics += 1;
                unplaced.push(format!("case {case} ({}): PANIC\n{mutated}", path.display()));
            }
            Ok(Ok(())) => accepted += 1,
            Ok(Err(e)) => {
                refused += 1;
                // Every refusal says where (a preparation that does not parse, by its own
                // file's position).
                let placed = e.location().is_some_and(|l| l.line_col.is_some());
                if !placed {
                    unplaced.push(format!("case {case} ({}): {e}", path.display()));
                }
            }
        }
    }
    std::panic::set_hook(quiet);
    println!(
        "fuzz: {cases} mutated scenarios in {:.1} s (slowest {:.0} ms): {accepted} accepted, {refused} refused, {panics} panics, {} refusals without a position",
        started.elapsed().as_secs_f64(),
        slowest.as_secs_f64() * 1e3,
        unplaced.len() - panics
    );
    assert!(unplaced.is_empty(), "{} of {cases} cases:\n{}", unplaced.len(), unplaced[..unplaced.len().min(8)].join("\n---\n"));
    assert!(refused > cases / 4 && accepted > cases / 20, "the mutations are too weak or too strong: {accepted} accepted, {refused} refused");
}
