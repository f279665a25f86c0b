//! With no path set, the pair loop times every path the CPU has on the first large
//! block and keeps the fastest; the timing runs on copies, so the trajectory is the one
//! of a run on a set path, bit for bit. One test in its own binary, since the choice is
//! made once per process.

use esker_core::kernel::pairs::{calibration, set_vector_path, vector_path, VectorPath, CALIBRATION_PAIRS};
use esker_core::model::Model;
use esker_tests::*;

/// The falling box on the full pair list: its active pairs (the pairs that may touch)
/// come in blocks under [`CALIBRATION_PAIRS`] while the grains fall apart, which would
/// put the calibration later than these 300 steps.
fn run() -> Vec<u8> {
    let mut s = falling_box();
    s.active_pairs = false;
    s.advance(f64::INFINITY, 300).expect("stable");
    s.checkpoint().expect("checkpoint")
}

#[test]
fn the_calibrated_path_is_the_fastest_measured_and_leaves_the_bits_alone() {
    assert!(std::env::var("ESKER_VECTOR_PATH").is_err(), "unset ESKER_VECTOR_PATH to run this test");
    assert!(calibration().is_none(), "no block has run yet");
    let calibrated = run();
    let c = calibration().expect("a block of at least CALIBRATION_PAIRS pairs ran, so the paths were timed");
    println!("{c:?}");
    assert!(!c.forced);
    assert!(c.pairs >= CALIBRATION_PAIRS);
    for (p, t) in VectorPath::ALL.iter().zip(c.ns_per_pair) {
        assert_eq!(t.is_some(), p.supported(), "{}: timed only where the CPU has it", p.name());
        if let Some(t) = t {
            assert!(t.is_finite() && t > 0.0, "{}: {t} ns per pair", p.name());
        }
    }
    let best = VectorPath::ALL
        .into_iter()
        .zip(c.ns_per_pair)
        .filter_map(|(p, t)| t.map(|t| (p, t)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap()
        .0;
    assert_eq!(c.chosen, best, "the chosen path is the fastest one timed");
    assert_eq!(vector_path(), c.chosen, "the pair loop now runs on the chosen path");
    // The same scene on the scalar path, set for the process: the same bits, so the
    // timing runs changed neither springs nor results.
    assert_eq!(set_vector_path(VectorPath::Scalar), VectorPath::Scalar);
    assert!(run() == calibrated, "the run that calibrated differs from a scalar run");
}
