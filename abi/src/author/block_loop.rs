//! The default block loop of [`ContactLaw::pair_block`] ([`pair_block_each`]): the
//! author's [`ContactLaw::pair`] over a block of pairs, on the per-component arrays,
//! compiled for the baseline CPU, AVX2 and AVX-512, with the path picked by timing the
//! first large block (or by `ESKER_VECTOR_PATH`). Every path gives the same bits.

use std::sync::atomic::{AtomicU8, Ordering};

use glam::DVec3;

use super::{overlap_fraction_bits, ContactLaw, Context, MinImage, PairBlock, PairInput};

/// The default [`ContactLaw::pair_block`]: [`ContactLaw::pair`] on each pair in turn, in
/// a loop over the per-component arrays, compiled for the baseline CPU, AVX2 and
/// AVX-512; the first block of 64 pairs or more times the paths the CPU has on copies of
/// itself and the fastest is kept for the library (`ESKER_VECTOR_PATH=scalar|avx2|avx512`
/// forces one, as for esker's own kernel; every path gives the same bits). Returns the
/// block's largest overlap fraction.
///
/// # Panics
/// When the block's slices differ in length or an index lies outside the grain arrays
/// (the generated functions catch the panic and report it).
pub fn pair_block_each<L: ContactLaw + ?Sized>(law: &L, ctx: &Context<'_>, b: &mut PairBlock<'_>) -> f64 {
    let n = b.i.len();
    let g = &ctx.grains;
    let ng = g.radius.len();
    let lens_ok = b.j.len() == n
        && b.history.iter().chain(&b.force).chain(&b.torque_i).chain(&b.torque_j).all(|s| s.len() == n)
        && (b.normal_force.is_empty() || (b.normal_force.len() == n && b.overlap.len() == n))
        && g.position.iter().chain(&g.velocity).chain(&g.angular_velocity).all(|s| s.len() == ng)
        && g.mass.len() == ng;
    assert!(lens_ok, "pair block: slices of different lengths ({n} pairs, {ng} grains)");
    if n == 0 {
        return 0.0;
    }
    let top = b.i.iter().zip(b.j.iter()).fold(0u32, |m, (&i, &j)| m.max(i).max(j));
    assert!((top as usize) < ng, "pair block: grain index {top} beyond {ng} grains");
    if n >= CALIBRATION_PAIRS
        && PATH.load(Ordering::Relaxed) == UNSET
        && PATH.compare_exchange(UNSET, CALIBRATING, Ordering::Relaxed, Ordering::Relaxed).is_ok()
    {
        let chosen = calibrate(law, ctx, b);
        PATH.store(chosen as u8, Ordering::Relaxed);
    }
    // SAFETY: lengths and indices checked above.
    unsafe { run_on(current_path(), law, ctx, b) }
}

/// Which compiled version of the default block loop runs (the discriminant is the code
/// kept in `PATH`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LoopPath {
    Scalar = 1,
    Avx2 = 2,
    Avx512 = 3,
}

impl LoopPath {
    const ALL: [LoopPath; 3] = [LoopPath::Scalar, LoopPath::Avx2, LoopPath::Avx512];

    fn supported(self) -> bool {
        match self {
            LoopPath::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            LoopPath::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            LoopPath::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

const UNSET: u8 = 0;
const CALIBRATING: u8 = 4;

/// The path chosen for this library (`UNSET` until the first block of
/// [`CALIBRATION_PAIRS`] pairs; `CALIBRATING` while one thread times the paths).
static PATH: AtomicU8 = AtomicU8::new(UNSET);

/// Blocks smaller than this do not calibrate the default loop.
const CALIBRATION_PAIRS: usize = 64;

/// The path in use: the chosen one, or while none is, AVX2 where the CPU has it.
fn current_path() -> LoopPath {
    match PATH.load(Ordering::Relaxed) {
        1 => LoopPath::Scalar,
        2 => LoopPath::Avx2,
        3 => LoopPath::Avx512,
        _ if LoopPath::Avx2.supported() => LoopPath::Avx2,
        _ => LoopPath::Scalar,
    }
}

/// The path of the default loop, as esker's own kernel picks its own: the one
/// `ESKER_VECTOR_PATH` (`scalar`, `avx2`, `avx512`) names when the CPU has it, else the
/// fastest on copies of the first large block (three rounds of about 20,000 pairs per
/// path; the widest is not always the fastest, and a law with branches may run faster
/// on the baseline path). Every path gives the same bits.
fn calibrate<L: ContactLaw + ?Sized>(law: &L, ctx: &Context<'_>, b: &PairBlock<'_>) -> LoopPath {
    let forced = std::env::var("ESKER_VECTOR_PATH").ok().and_then(|v| {
        let v = v.trim().to_ascii_lowercase();
        LoopPath::ALL.into_iter().find(|p| p.supported() && format!("{p:?}").to_ascii_lowercase() == v)
    });
    if let Some(p) = forced {
        return p;
    }
    let n = b.len();
    let mut history: [Vec<f64>; 3] = [b.history[0].to_vec(), b.history[1].to_vec(), b.history[2].to_vec()];
    let mut res: [Vec<f64>; 9] = std::array::from_fn(|_| vec![0.0; n]);
    let repeat = (20_000 / n).max(1);
    let mut best = [f64::INFINITY; 3];
    for _round in 0..3 {
        for (k, path) in LoopPath::ALL.into_iter().enumerate() {
            if !path.supported() {
                continue;
            }
            let t0 = std::time::Instant::now();
            for _ in 0..repeat {
                for (h, src) in history.iter_mut().zip(b.history.iter()) {
                    h.copy_from_slice(src);
                }
                let [h0, h1, h2] = &mut history;
                let [f0, f1, f2, a0, a1, a2, c0, c1, c2] = &mut res;
                let mut copy = PairBlock {
                    i: b.i,
                    j: b.j,
                    history: [h0, h1, h2],
                    force: [f0, f1, f2],
                    torque_i: [a0, a1, a2],
                    torque_j: [c0, c1, c2],
                    normal_force: &mut [],
                    overlap: &mut [],
                };
                // SAFETY: the copy has the checked block's lengths and indices.
                std::hint::black_box(unsafe { run_on(path, law, ctx, &mut copy) });
            }
            best[k] = best[k].min(t0.elapsed().as_secs_f64());
        }
    }
    let k = (0..3).min_by(|&x, &y| best[x].total_cmp(&best[y])).unwrap_or(0);
    LoopPath::ALL[k]
}

/// The loop on `path` (the baseline where the CPU lacks it).
///
/// # Safety
/// `b`'s slices all have `b.i.len()` entries (the diagnostics too, or none), every index
/// is below the grain count, and the grain slices share one length.
unsafe fn run_on<L: ContactLaw + ?Sized>(path: LoopPath, law: &L, ctx: &Context<'_>, b: &mut PairBlock<'_>) -> f64 {
    let diag = !b.normal_force.is_empty();
    let path = if path.supported() { path } else { LoopPath::Scalar };
    // SAFETY (all): the caller's contract; each target-feature version runs only where
    // the CPU has the feature.
    unsafe {
        match (path, diag) {
            #[cfg(target_arch = "x86_64")]
            (LoopPath::Avx512, true) => loop_avx512::<L, true>(law, ctx, b),
            #[cfg(target_arch = "x86_64")]
            (LoopPath::Avx512, false) => loop_avx512::<L, false>(law, ctx, b),
            #[cfg(target_arch = "x86_64")]
            (LoopPath::Avx2, true) => loop_avx2::<L, true>(law, ctx, b),
            #[cfg(target_arch = "x86_64")]
            (LoopPath::Avx2, false) => loop_avx2::<L, false>(law, ctx, b),
            (_, true) => block_loop::<L, true>(law, ctx, b),
            (_, false) => block_loop::<L, false>(law, ctx, b),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,avx")]
unsafe fn loop_avx512<L: ContactLaw + ?Sized, const DIAG: bool>(law: &L, ctx: &Context<'_>, b: &mut PairBlock<'_>) -> f64 {
    // SAFETY: the caller's contract.
    unsafe { block_loop::<L, DIAG>(law, ctx, b) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx")]
unsafe fn loop_avx2<L: ContactLaw + ?Sized, const DIAG: bool>(law: &L, ctx: &Context<'_>, b: &mut PairBlock<'_>) -> f64 {
    // SAFETY: the caller's contract.
    unsafe { block_loop::<L, DIAG>(law, ctx, b) }
}

/// Safety: `b`'s slices all have `b.i.len()` entries (diagnostics too when `DIAG`), every
/// index is below the grain count, and the grain slices share one length.
#[inline(always)]
unsafe fn block_loop<L: ContactLaw + ?Sized, const DIAG: bool>(law: &L, ctx: &Context<'_>, b: &mut PairBlock<'_>) -> f64 {
    let g = &ctx.grains;
    let [shx, shy, shz] = &mut b.history;
    let [fx, fy, fz] = &mut b.force;
    let [tix, tiy, tiz] = &mut b.torque_i;
    let [tjx, tjy, tjz] = &mut b.torque_j;
    let bx = MinImage::new(&ctx.domain);
    // SAFETY: the caller's contract. Each array is its own parameter, so the compiler
    // knows they do not alias (without that it would not vectorise the loop).
    unsafe {
        pair_loop::<L, DIAG>(
            law,
            ctx.dt,
            &bx,
            b.i,
            b.j,
            g.position,
            g.velocity,
            g.angular_velocity,
            g.radius,
            g.mass,
            [&mut **shx, &mut **shy, &mut **shz],
            [&mut **fx, &mut **fy, &mut **fz],
            [&mut **tix, &mut **tiy, &mut **tiz],
            [&mut **tjx, &mut **tjy, &mut **tjz],
            &mut *b.normal_force,
            &mut *b.overlap,
        )
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn pair_loop<L: ContactLaw + ?Sized, const DIAG: bool>(
    law: &L,
    dt: f64,
    bx: &MinImage,
    ii: &[u32],
    jj: &[u32],
    [px, py, pz]: [&[f64]; 3],
    [vx, vy, vz]: [&[f64]; 3],
    [wx, wy, wz]: [&[f64]; 3],
    r: &[f64],
    m: &[f64],
    [shx, shy, shz]: [&mut [f64]; 3],
    [fx, fy, fz]: [&mut [f64]; 3],
    [tix, tiy, tiz]: [&mut [f64]; 3],
    [tjx, tjy, tjz]: [&mut [f64]; 3],
    nf: &mut [f64],
    ov: &mut [f64],
) -> f64 {
    let n = ii.len();
    let mut top: u64 = 0;
    for k in 0..n {
        // SAFETY: the function's contract.
        unsafe {
            let a = *ii.get_unchecked(k) as usize;
            let c = *jj.get_unchecked(k) as usize;
            let d = DVec3::new(
                bx.apply(0, *px.get_unchecked(c) - *px.get_unchecked(a)),
                bx.apply(1, *py.get_unchecked(c) - *py.get_unchecked(a)),
                bx.apply(2, *pz.get_unchecked(c) - *pz.get_unchecked(a)),
            );
            let (ri, rj) = (*r.get_unchecked(a), *r.get_unchecked(c));
            let input = PairInput {
                d,
                ri,
                rj,
                mi: *m.get_unchecked(a),
                mj: *m.get_unchecked(c),
                vi: DVec3::new(*vx.get_unchecked(a), *vy.get_unchecked(a), *vz.get_unchecked(a)),
                vj: DVec3::new(*vx.get_unchecked(c), *vy.get_unchecked(c), *vz.get_unchecked(c)),
                wi: DVec3::new(*wx.get_unchecked(a), *wy.get_unchecked(a), *wz.get_unchecked(a)),
                wj: DVec3::new(*wx.get_unchecked(c), *wy.get_unchecked(c), *wz.get_unchecked(c)),
            };
            let mut h = DVec3::new(*shx.get_unchecked(k), *shy.get_unchecked(k), *shz.get_unchecked(k));
            let out = law.pair(dt, &input, &mut h);
            *shx.get_unchecked_mut(k) = h.x;
            *shy.get_unchecked_mut(k) = h.y;
            *shz.get_unchecked_mut(k) = h.z;
            *fx.get_unchecked_mut(k) = out.force.x;
            *fy.get_unchecked_mut(k) = out.force.y;
            *fz.get_unchecked_mut(k) = out.force.z;
            *tix.get_unchecked_mut(k) = out.torque_i.x;
            *tiy.get_unchecked_mut(k) = out.torque_i.y;
            *tiz.get_unchecked_mut(k) = out.torque_i.z;
            *tjx.get_unchecked_mut(k) = out.torque_j.x;
            *tjy.get_unchecked_mut(k) = out.torque_j.y;
            *tjz.get_unchecked_mut(k) = out.torque_j.z;
            if DIAG {
                *nf.get_unchecked_mut(k) = out.normal_force;
                *ov.get_unchecked_mut(k) = out.overlap;
            }
            top = top.max(overlap_fraction_bits(out.overlap, ri, rj));
        }
    }
    f64::from_bits(top)
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::author::{Domain, GrainColumns, PairForce};
    use crate::types::WallContactC;

    struct Linear;
    impl ContactLaw for Linear {
        fn max_stiffness(&self, _g: &GrainColumns<'_>) -> f64 {
            1e3
        }
        fn pair(&self, _dt: f64, p: &PairInput, h: &mut DVec3) -> PairForce {
            let dist = p.d.length();
            let overlap = p.ri + p.rj - dist;
            *h += DVec3::X;
            let f = if overlap > 0.0 { 1e3 * overlap } else { 0.0 };
            PairForce { force: -p.d / dist * f, normal_force: f, overlap, ..Default::default() }
        }
        fn wall_forces(&self, _ctx: &Context<'_>, _c: &mut [WallContactC]) {}
    }

    #[test]
    fn default_block_loop_calls_pair_on_each_pair() {
        let px = [0.0, 0.019, 0.5];
        let z = [0.0; 3];
        let r = [0.01; 3];
        let grains =
            GrainColumns { position: [&px, &z, &z], velocity: [&z; 3], angular_velocity: [&z; 3], radius: &r, mass: &r };
        let ctx = Context { grains, domain: Domain { lo: DVec3::ZERO, hi: DVec3::ONE, periodic: [true; 3] }, dt: 1e-6 };
        let (i, j) = ([0u32, 0, 1], [1u32, 2, 2]);
        let mut v: Vec<Vec<f64>> = vec![vec![0.0; 3]; 14];
        let [h0, h1, h2, f0, f1, f2, a0, a1, a2, b0, b1, b2, nf, ov] = &mut v[..] else { unreachable!() };
        let mut b = PairBlock {
            i: &i,
            j: &j,
            history: [h0, h1, h2],
            force: [f0, f1, f2],
            torque_i: [a0, a1, a2],
            torque_j: [b0, b1, b2],
            normal_force: nf,
            overlap: ov,
        };
        let top = Linear.pair_block(&ctx, &mut b);
        assert_eq!(top, b.overlap[0] * (1.0 / 0.01));
        assert!(b.force[0][0] < 0.0 && b.force[0][1] == 0.0 && b.history[0] == [1.0; 3]);
        assert!((b.overlap[0] - 0.001).abs() < 1e-15 && b.overlap[1] < 0.0);
    }

    #[test]
    fn every_loop_path_gives_the_same_bits() {
        let n = 200;
        let mut rng = 1u64;
        let mut next = || {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        let cols: Vec<Vec<f64>> = (0..11).map(|_| (0..n).map(|_| next()).collect()).collect();
        let pos: Vec<Vec<f64>> = cols[..3].iter().map(|c| c.iter().map(|x| 0.1 * x).collect()).collect();
        let r: Vec<f64> = cols[9].iter().map(|x| 0.01 + 0.01 * x).collect();
        let grains = GrainColumns {
            position: [&pos[0], &pos[1], &pos[2]],
            velocity: [&cols[3], &cols[4], &cols[5]],
            angular_velocity: [&cols[6], &cols[7], &cols[8]],
            radius: &r,
            mass: &cols[10],
        };
        let ctx = Context { grains, domain: Domain { lo: DVec3::ZERO, hi: DVec3::splat(0.1), periodic: [true, false, true] }, dt: 1e-6 };
        let (i, j): (Vec<u32>, Vec<u32>) = (0..n as u32).flat_map(|a| (a + 1..(a + 4).min(n as u32)).map(move |c| (a, c))).unzip();
        let m = i.len();
        let mut results = Vec::new();
        for path in LoopPath::ALL.into_iter().filter(|p| p.supported()) {
            let mut v: Vec<Vec<f64>> = vec![vec![0.5e-4; m]; 14];
            let [h0, h1, h2, f0, f1, f2, a0, a1, a2, b0, b1, b2, nf, ov] = &mut v[..] else { unreachable!() };
            let mut b = PairBlock {
                i: &i,
                j: &j,
                history: [h0, h1, h2],
                force: [f0, f1, f2],
                torque_i: [a0, a1, a2],
                torque_j: [b0, b1, b2],
                normal_force: nf,
                overlap: ov,
            };
            // SAFETY: the block's slices have one length and the indices are below n.
            let top = unsafe { run_on(path, &Linear, &ctx, &mut b) };
            let bits: Vec<u64> = v.iter().flatten().map(|x| x.to_bits()).chain([top.to_bits()]).collect();
            results.push((path, bits));
        }
        for (path, bits) in &results[1..] {
            assert!(*bits == results[0].1, "{path:?} differs from {:?}", results[0].0);
        }
    }
}
