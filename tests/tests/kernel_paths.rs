//! The pair loop's vector paths (scalar, AVX2, AVX-512) give the same bits: the physics
//! uses no fused multiply-add and every lane does the scalar loop's operations. One test
//! in its own binary, since the path is chosen for the whole process.

use esker_core::kernel::pairs::{set_vector_path, VectorPath};
use esker_tests::*;

fn run() -> Vec<u8> {
    falling_box_checkpoint(500)
}

#[test]
fn scalar_and_vector_pair_loops_give_the_same_bits() {
    assert_eq!(set_vector_path(VectorPath::Scalar), VectorPath::Scalar);
    let reference = run();
    let mut compared = Vec::new();
    for path in [VectorPath::Avx2, VectorPath::Avx512] {
        if !path.supported() {
            println!("skipped: this CPU has no {}", path.name());
            continue;
        }
        assert_eq!(set_vector_path(path), path);
        assert!(run() == reference, "the {} pair loop differs from the scalar one", path.name());
        compared.push(path.name());
    }
    println!("compared with scalar: {compared:?}");
    // CI's machines have AVX2 at least; a machine without it compares nothing.
    if std::env::var("CI").is_ok() && cfg!(target_arch = "x86_64") {
        assert!(!compared.is_empty(), "no vector path could be compared on this CI machine");
    }
}
