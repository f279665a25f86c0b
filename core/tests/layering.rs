//! The layering of esker-core's modules: every module imports only modules of its own
//! layer or below, and no chain of imports comes back to where it started. Read from the
//! `crate::` paths of the sources (comments and `#[cfg(test)]` tails left out), so it
//! runs with `cargo test` and in CI, and fails when a change imports upward.
//!
//! The upward imports that remain (see issue 15) are listed in [`KNOWN_UPWARD`], each
//! with the change that removes it; the list may only shrink.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// core's top-level modules, bottom layer first.
const LAYERS: &[&[&str]] = &[
    // Foundations: values, errors, messages and the stop flag; import nothing of the crate.
    &["error", "finite", "fluid", "geometry", "grains", "rng", "log", "stage", "stop", "vtk"],
    // Neighbour search, grain placement, the output-folder lock.
    &["neighbors", "packing", "lock"],
    // The DEM kernel's hot state and passes.
    &["kernel"],
    // The model trait (DEM, continuum).
    &["model"],
    // Plugin traits and the registry of named factories.
    &["plugin"],
    // The scenario schema, loading, `--set` overrides, validation (no library loading).
    &["scenario"],
    // Plugin libraries loaded at run time (feature `dynamic`), registered by the front end
    // from a scenario's library list before the scenario is parsed.
    &["dynamic"],
    // Grain files of other codes (LAMMPS/LIGGGHTS data files, CSV tables): read and written.
    &["interop"],
    // The events of a run.
    &["observer"],
    // The DEM scene; the file writers.
    &["dem", "output"],
    // The executor.
    &["runner"],
    // What a scene will need, checked against the machine.
    &["admission"],
    // The preparation cache: keys, entries, shipped packings.
    &["prepare"],
    // Scene assembly (scenario → model), running the preparations it needs.
    &["assemble"],
];

/// Upward imports that exist today, with the change that removes each.
const KNOWN_UPWARD: &[(&str, &str, &str)] = &[
    ("kernel", "plugin", "the batch types (GrainArrays, PairBlock, PairContext, PairInput, PairLaw, PairResult, WallContact) move into kernel; plugin re-exports them"),
    ("packing", "scenario", "the generators take their own spec structs (LatticeSpec, RandomSpec) from a module below packing; GrainSource stays in scenario"),
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

/// The code of a source file without comments and without the `#[cfg(test)]` part at its end.
fn code(text: &str) -> String {
    let text = match text.find("#[cfg(test)]") {
        Some(i) => &text[..i],
        None => text,
    };
    text.lines().map(|l| l.find("//").map_or(l, |i| &l[..i])).collect::<Vec<_>>().join("\n")
}

/// The top-level modules named by `crate::` paths in `code`, including `crate::{a, b::c}`.
fn imports(code: &str) -> BTreeSet<String> {
    let mut found = BTreeSet::new();
    let ident = |s: &str| s.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect::<String>();
    for (i, _) in code.match_indices("crate::") {
        let rest = &code[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let group = &group[..group.find('}').unwrap_or(group.len())];
            found.extend(group.split(',').map(|p| ident(p.trim())).filter(|m| !m.is_empty()));
        } else {
            let m = ident(rest);
            if !m.is_empty() {
                found.insert(m);
            }
        }
    }
    found
}

/// module → the modules it imports, for every file under `src`.
fn graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut stack = vec![src.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            if p.extension().is_none_or(|x| x != "rs") {
                continue;
            }
            let rel = p.strip_prefix(src).unwrap();
            let top = rel.components().next().unwrap().as_os_str().to_string_lossy().trim_end_matches(".rs").to_string();
            if top == "lib" {
                continue;
            }
            let mut deps = imports(&code(&std::fs::read_to_string(&p).unwrap()));
            deps.remove(&top);
            g.entry(top).or_default().extend(deps);
        }
    }
    g
}

/// A cycle in `g` (a list of modules), if there is one.
fn find_cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        m: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(m.to_string(), 1);
        path.push(m.to_string());
        for d in g.get(m).into_iter().flatten() {
            match state.get(d.as_str()).copied().unwrap_or(0) {
                1 => {
                    let start = path.iter().position(|p| p == d).unwrap();
                    let mut c = path[start..].to_vec();
                    c.push(d.clone());
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(d, g, state, path) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        path.pop();
        state.insert(m.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for m in g.keys() {
        if state.get(m.as_str()).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(m, g, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn core_modules_import_only_downward_and_without_cycles() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut g = graph(&src);
    let mut problems = Vec::new();
    for m in g.keys() {
        if layer_of(m).is_none() {
            problems.push(format!("module `{m}` is in no layer: add it to LAYERS in core/tests/layering.rs"));
        }
    }
    for (from, deps) in &g {
        let Some(lf) = layer_of(from) else { continue };
        for to in deps {
            let Some(lt) = layer_of(to) else { continue };
            let known = KNOWN_UPWARD.iter().any(|(a, b, _)| a == from && b == to);
            if lt > lf && !known {
                problems.push(format!("`{from}` (layer {lf}) imports `{to}` (layer {lt}): an upward import"));
            }
        }
    }
    for (a, b, fix) in KNOWN_UPWARD {
        if !g.get(*a).is_some_and(|d| d.contains(*b)) {
            eprintln!("note: the known upward import {a} → {b} is gone ({fix}); remove it from KNOWN_UPWARD");
        }
    }
    // Without the known upward imports, no chain of imports may come back.
    for (a, b, _) in KNOWN_UPWARD {
        if let Some(d) = g.get_mut(*a) {
            d.remove(*b);
        }
    }
    if let Some(c) = find_cycle(&g) {
        problems.push(format!("import cycle: {}", c.join(" → ")));
    }
    assert!(problems.is_empty(), "core's layering is broken:\n{}", problems.join("\n"));
}

#[test]
fn the_reader_sees_paths_groups_and_skips_comments_and_tests() {
    let text = "use crate::a::B;\n// crate::commented\nfn f() { crate::b::g(); }\nuse crate::{c, d::E};\n#[cfg(test)]\nmod tests { use crate::t; }\n";
    let found: Vec<String> = imports(&code(text)).into_iter().collect();
    assert_eq!(found, ["a", "b", "c", "d"]);
    let mut g = BTreeMap::new();
    g.insert("x".to_string(), BTreeSet::from(["y".to_string()]));
    g.insert("y".to_string(), BTreeSet::from(["x".to_string()]));
    assert_eq!(find_cycle(&g).unwrap(), ["x", "y", "x"]);
}
