//! Physics checks of the `darcy` plugin (DESIGN §6, "Coupled"): hydrostatic rest,
//! steady linear profile between held faces, the −V∇p force on a grain, Terzaghi
//! consolidation, the discrete fluid-volume balance, stability far beyond the explicit
//! limit, thread-count independence and checkpoint continuation.
//!
//! Most tests drive the module directly on a hand-built [`World`] of fixed grains, so
//! the pressure field can be read; the buoyancy test runs a whole grain scene.

use esker_channel_bc::{ChannelBcParams, Faces};
use esker_core::dem::{DemScene, ScheduledBoundary, ScheduledFluid};
use esker_core::fluid::{FaceCondition, FluidBoundary, InitialPressure, LinearPressure};
use esker_core::geometry::Domain;
use esker_core::grains::{GrainFlags, GrainSet};
use esker_core::model::Model;
use esker_core::plugin::{BoundaryCondition, BuildContext, FluidCoupling, ModuleInstance, PluginConfig, World};
use esker_core::scenario::{IntegrationParameters, StageSpec};
use esker_darcy::{Darcy, DarcyParams, Forcing};
use glam::DVec3;

const V: fn(f64) -> f64 = |r: f64| 4.0 / 3.0 * std::f64::consts::PI * r * r * r;

fn ctx() -> BuildContext {
    BuildContext { scenario_dir: ".".into(), seed: 1, stage_names: vec!["main".into()] }
}

fn open_box(lo: DVec3, hi: DVec3) -> Domain {
    Domain { lo, hi, periodic: [false; 3] }
}

/// A world of the given fixed grains in `domain`.
fn world(domain: Domain, grains: &[(DVec3, f64)]) -> World {
    let mut g = GrainSet::new();
    for &(x, r) in grains {
        let k = g.push(x, r, 2600.0);
        g.flags[k].set(GrainFlags::FIXED);
    }
    World { grains: g, domain, dt: 1e-6, ..Default::default() }
}

fn bc(faces: [FaceCondition; 6], pressure: LinearPressure, initial: InitialPressure) -> FluidBoundary {
    FluidBoundary { faces, pressure, initial }
}

const P: FaceCondition = FaceCondition::Pressure;
const NF: FaceCondition = FaceCondition::NoFlow;

fn darcy(params: DarcyParams, world: &mut World) -> Darcy {
    let mut d = Darcy::new(params);
    d.begin_stage(world).expect("fluid stage begins");
    d
}

/// Advances the fluid `steps` grain steps.
fn run(d: &mut Darcy, world: &mut World, steps: usize) {
    for _ in 0..steps {
        d.step(world).expect("fluid step");
        world.time += world.dt;
        world.step += 1;
    }
}

/// A jittered lattice of fixed grains filling `lo..hi` (a frozen porous block).
fn lattice(lo: DVec3, hi: DVec3, spacing: f64, seed: u64) -> Vec<(DVec3, f64)> {
    let mut s = seed;
    let mut rnd = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64) / ((1u64 << 53) as f64)
    };
    let n = ((hi - lo) / spacing).floor();
    let mut out = Vec::new();
    for k in 0..n.z as usize {
        for j in 0..n.y as usize {
            for i in 0..n.x as usize {
                let c = lo + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * spacing;
                let r = spacing * (0.35 + 0.1 * rnd());
                let jit = DVec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * (spacing - 2.0 * r);
                out.push((c + jit, r));
            }
        }
    }
    out
}

#[test]
fn no_gradient_stays_hydrostatic_and_grains_feel_only_buoyancy() {
    // A frozen porous block (heterogeneous porosity) under water, no imposed gradient,
    // plus one free grain sinking in the water above it.
    let domain = open_box(DVec3::ZERO, DVec3::new(0.3, 0.2, 0.4));
    let mut grains = GrainSet::new();
    for (x, r) in lattice(DVec3::ZERO, DVec3::new(0.3, 0.2, 0.2), 0.025, 7) {
        let k = grains.push(x, r, 2600.0);
        grains.flags[k].set(GrainFlags::FIXED);
    }
    let free = grains.push(DVec3::new(0.15, 0.1, 0.32), 0.01, 2600.0);
    let free_id = grains.id[free];
    let w = World { grains, domain, ..Default::default() };
    let gravity = boundary(&esker_boundaries::GravityParams::default());
    let cbc = boundary(&ChannelBcParams { gradient: DVec3::ZERO, ..Default::default() });
    let fluid = match (DarcyParams { cell_size: Some(0.05), ..Default::default() }).build(&ctx()).unwrap() {
        ModuleInstance::Fluid(f) => f,
        _ => unreachable!(),
    };
    let law = esker_hookean_coulomb::HookeanCoulomb::new(esker_hookean_coulomb::HookeanCoulombParams::default());
    let mut s = DemScene::new(
        w,
        Box::new(law),
        vec![
            ScheduledBoundary { stages: None, module: gravity, active: false },
            ScheduledBoundary { stages: None, module: cbc, active: false },
        ],
        vec![ScheduledFluid { stages: None, module: fluid, active: false }],
        IntegrationParameters::default(),
    );
    s.begin_stage(&StageSpec { name: "main".into(), duration: 1.0, steady: None }, 0).unwrap();
    for _ in 0..200 {
        s.step().unwrap();
    }
    let names: Vec<String> = s.observable_names().into_iter().map(|o| o.name).collect();
    let mut vals = Vec::new();
    s.observables(&mut vals);
    let get = |n: &str| vals[names.iter().position(|x| x == n).unwrap()];
    assert_eq!(get("fluid_max_pressure"), 0.0, "pressure stays hydrostatic");
    assert_eq!(get("fluid_min_pressure"), 0.0);
    assert_eq!(get("fluid_max_gradient"), 0.0, "no gradient, no flow");
    assert_eq!(get("fluid_steps"), 200.0);
    // Every grain: fluid force = buoyancy −ρ_f V g.
    let g = &s.world.grains;
    let fields = s.fluids[0].module.grain_fields(&s.world);
    let fz = &fields.iter().find(|(n, _)| n == "fluid_force_z").unwrap().1;
    let fx = &fields.iter().find(|(n, _)| n == "fluid_force_x").unwrap().1;
    for i in 0..g.len() {
        let want = 1000.0 * V(g.radius[i]) * 9.81;
        assert!((fz[i] - want).abs() <= 1e-12 * want, "grain {i}: {} vs {want}", fz[i]);
        assert_eq!(fx[i], 0.0);
    }
    // The free grain sinks with the reduced gravity g (1 − ρ_f/ρ_g).
    let k = g.id.iter().position(|&i| i == free_id).unwrap();
    let want = -9.81 * (1.0 - 1000.0 / 2600.0);
    assert!((g.acceleration[k].z - want).abs() < 1e-9 * want.abs(), "{} vs {want}", g.acceleration[k].z);
    assert!(g.acceleration[k].x.abs() < 1e-12 && g.acceleration[k].y.abs() < 1e-12);
}

fn boundary(cfg: &impl PluginConfig) -> Box<dyn BoundaryCondition> {
    match cfg.build(&ctx()).unwrap() {
        ModuleInstance::Boundary(b) => b,
        _ => unreachable!(),
    }
}

/// Steps a grain-free box (one tiny fixed grain) with held faces to its steady state and
/// returns the max deviation from `exact` relative to `scale`.
fn steady_error(faces: [FaceCondition; 6], pressure: LinearPressure, exact: impl Fn(DVec3) -> f64, scale: f64) -> f64 {
    let domain = open_box(DVec3::ZERO, DVec3::new(0.6, 0.2, 0.4));
    let mut w = world(domain, &[(DVec3::new(0.01, 0.01, 0.01), 0.002)]);
    w.fluid_boundary = Some(bc(faces, pressure, InitialPressure::Hydrostatic));
    // Fluid steps of 1e-3 s: ~10 diffusion times of the box each (and ~1e4 times the
    // explicit limit).
    w.dt = 1e-4;
    let mut d = darcy(DarcyParams { cell_size: Some(0.05), step_interval: 10, tolerance: 1e-12, ..Default::default() }, &mut w);
    run(&mut d, &mut w, 200);
    assert!(d.last_report().explicit_ratio > 1e3);
    let grid = d.grid().unwrap().clone();
    let mut err: f64 = 0.0;
    for (c, p) in d.pressure().iter().enumerate() {
        err = err.max((p - exact(grid.centre(grid.coords(c)))).abs() / scale);
    }
    err
}

#[test]
fn held_faces_give_a_linear_steady_profile() {
    // x: p = 5 kPa at x = 0 and 0 at x = 0.6 m (the field −(5e3/0.6)(x − 0.6)).
    let g = -5e3 / 0.6;
    let field = LinearPressure { value: 0.0, gradient: DVec3::new(g, 0.0, 0.0), origin: DVec3::new(0.6, 0.0, 0.0) };
    let e = steady_error([P, P, NF, NF, NF, NF], field, |x| field.at(x), 5e3);
    assert!(e < 1e-6, "x profile: relative error {e:e}");
    // z, with constant face values: 2 kPa at the bottom, −1 kPa at the top.
    let e = steady_error(
        [NF, NF, NF, NF, FaceCondition::FixedPressure(2e3), FaceCondition::FixedPressure(-1e3)],
        LinearPressure::default(),
        |x| 2e3 - 3e3 * x.z / 0.4,
        3e3,
    );
    assert!(e < 1e-6, "z profile: relative error {e:e}");
}

#[test]
fn frozen_grain_in_an_imposed_gradient_feels_minus_v_grad_p() {
    let domain = open_box(DVec3::ZERO, DVec3::new(0.5, 0.2, 0.3));
    let r = 0.012;
    let x0 = DVec3::new(0.237, 0.083, 0.141);
    let mut w = world(domain, &[(x0, r)]);
    let grad = DVec3::new(-1e4, 0.0, 2e3);
    let field = LinearPressure { value: 0.0, gradient: grad, origin: domain.hi };
    // Held on all faces: the steady state is the linear field itself.
    w.fluid_boundary = Some(bc([P; 6], field, InitialPressure::Hydrostatic));
    w.dt = 1e-4;
    let mut d = darcy(DarcyParams { cell_size: Some(0.05), step_interval: 10, ..Default::default() }, &mut w);
    run(&mut d, &mut w, 100);
    for gravity in [DVec3::ZERO, DVec3::new(0.0, 0.0, -9.81)] {
        w.gravity = gravity;
        w.grains.force[0] = DVec3::ZERO;
        d.apply_forces(&mut w);
        let f = w.grains.force[0];
        let want = -V(r) * grad - 1000.0 * V(r) * gravity;
        assert!((f - want).length() <= 0.01 * want.length(), "force {f} vs −V∇p − ρVg = {want}");
        // In fact to round-off: the gradient of a linear field is exact everywhere.
        assert!((f - want).length() <= 1e-8 * want.length(), "force {f} vs {want}");
    }
}

/// Degree of consolidation U(t) = 1 − ⟨p⟩/p₀ of a drained-top column; returns the
/// dimensionless times (T = c_v t/H²) at which U reaches 0.5 and 0.9, and the largest
/// pressure ever seen relative to p₀.
fn terzaghi(dt_t: f64) -> (f64, f64, f64) {
    let h = 1.0;
    let domain = open_box(DVec3::ZERO, DVec3::new(0.1, 0.1, h));
    let mut w = world(domain, &[(DVec3::new(0.05, 0.05, 0.02), 0.002)]);
    let p0 = 1e4;
    w.fluid_boundary = Some(bc([NF, NF, NF, NF, NF, P], LinearPressure::default(), InitialPressure::Uniform(p0)));
    let params = DarcyParams { cell_size: Some(0.02), forcing: Forcing::Off, tolerance: 1e-12, ..Default::default() };
    let cv = esker_darcy::FluidProperties::PAPER.diffusivity(params.porosity_max);
    w.dt = dt_t * h * h / cv;
    let mut d = darcy(params, &mut w);
    assert_eq!(d.grid().unwrap().n[2], 50);
    assert!(d.porosity().iter().all(|&p| p == 0.9), "grain-free: porosity at the cap");
    let mut prev = (0.0, 0.0);
    let (mut t50, mut t90, mut pmax) = (f64::NAN, f64::NAN, 1.0f64);
    for step in 1..100_000 {
        run(&mut d, &mut w, 1);
        let p = d.pressure();
        pmax = pmax.max(p.iter().cloned().fold(f64::NEG_INFINITY, f64::max) / p0);
        assert!(p.iter().all(|&x| x >= -1e-9 * p0), "maximum principle: p ≥ 0");
        let u = 1.0 - p.iter().sum::<f64>() / p.len() as f64 / p0;
        let t = step as f64 * dt_t;
        for (target, slot) in [(0.5, &mut t50), (0.9, &mut t90)] {
            if slot.is_nan() && u >= target {
                *slot = prev.0 + (target - prev.1) / (u - prev.1) * (t - prev.0);
            }
        }
        prev = (t, u);
        if !t90.is_nan() {
            break;
        }
    }
    (t50, t90, pmax)
}

#[test]
fn terzaghi_consolidation_times_match_t50_and_t90() {
    // Tested on the solver's diffusion operator (a grain-free column, c_v = k/(β φ μ) at
    // φ = 0.9), with the consolidation initial condition: uniform excess pressure p₀,
    // drained top, closed bottom and sides.
    let (t50, t90, pmax) = terzaghi(2e-3);
    eprintln!("Terzaghi: T50 = {t50:.4} (0.197), T90 = {t90:.4} (0.848)");
    assert!(((t50 - 0.197) / 0.197).abs() < 0.05, "T50 = {t50}");
    assert!(((t90 - 0.848) / 0.848).abs() < 0.05, "T90 = {t90}");
    // In fact within 1 %.
    assert!(((t50 - 0.197) / 0.197).abs() < 0.01 && ((t90 - 0.848) / 0.848).abs() < 0.01, "T50 {t50}, T90 {t90}");
    assert!(pmax <= 1.0 + 1e-12);
}

#[test]
fn implicit_steps_far_beyond_the_explicit_limit_stay_bounded_and_monotone() {
    // ΔT = 0.05 is ~3e3 times the explicit limit of this column (h = 0.02 m): an explicit
    // scheme would blow up in a few steps; backward Euler keeps 0 ≤ p ≤ p₀ and still
    // gets T50 within 10 %.
    let (t50, t90, pmax) = terzaghi(0.05);
    eprintln!("Terzaghi with ΔT = 0.05: T50 = {t50:.4}, T90 = {t90:.4}, max p/p0 = {pmax}");
    assert!(pmax <= 1.0 + 1e-12, "no overshoot: max p/p₀ = {pmax}");
    assert!(((t50 - 0.197) / 0.197).abs() < 0.15, "T50 = {t50}");
    assert!(t90.is_finite());
}

/// A frozen porous block whose grains are displaced between fluid steps (so the
/// porosity source is active), with an imposed x gradient; returns the solver reports.
fn moving_block(tol: f64, steps: usize) -> Vec<esker_darcy::SolveReport> {
    let domain = open_box(DVec3::ZERO, DVec3::new(0.4, 0.15, 0.3));
    let mut w = world(domain, &lattice(DVec3::ZERO, DVec3::new(0.4, 0.15, 0.25), 0.025, 3));
    let field = LinearPressure { value: 0.0, gradient: DVec3::new(-1e3, 0.0, 0.0), origin: domain.hi };
    w.fluid_boundary = Some(bc([P, NF, NF, NF, NF, P], field, InitialPressure::Prescribed));
    let mut d = darcy(DarcyParams { cell_size: Some(0.04), tolerance: tol, ..Default::default() }, &mut w);
    let mut out = Vec::new();
    for s in 0..steps {
        // Compact the block: grains move down in proportion to their height.
        for i in 0..w.grains.len() {
            let v = DVec3::new(0.01 * (s as f64 * 0.3).sin(), 0.0, -0.05 * w.grains.position[i].z);
            w.grains.velocity[i] = v;
            w.grains.position[i] += v * w.dt;
        }
        run(&mut d, &mut w, 1);
        out.push(*d.last_report());
    }
    out
}

#[test]
fn fluid_volume_balance_holds_to_the_solver_tolerance() {
    for tol in [1e-6, 1e-9, 1e-12] {
        let reports = moving_block(tol, 20);
        let n = 10.0 * 4.0 * 8.0; // cells
        for r in &reports {
            assert!(r.converged && r.residual <= tol);
            assert!(r.source_rate.abs() > 0.0, "the porosity source is active");
            // storage − inflow − source = −Σ residuals, so it is bounded by the tolerance:
            // |Σ r_i| ≤ √n ‖r‖ ≤ √n tol ‖b‖.
            assert!(
                r.imbalance.abs() <= (n as f64).sqrt() * tol * r.rhs_norm * 1.01 + 1e-30,
                "tol {tol:e}: imbalance {:e} m³/s, bound {:e}",
                r.imbalance,
                (n as f64).sqrt() * tol * r.rhs_norm
            );
        }
        if tol == 1e-12 {
            let worst = reports.iter().map(|r| r.relative_imbalance).fold(0.0, f64::max);
            assert!(worst < 1e-8, "relative imbalance {worst:e}");
        }
    }
}

#[test]
fn pressure_is_bit_identical_with_one_or_two_threads() {
    // Enough grains and cells to use several deposit and solver chunks.
    let run_with = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let domain = open_box(DVec3::ZERO, DVec3::new(1.2, 0.3, 0.4));
            let mut w = world(domain, &lattice(DVec3::ZERO, DVec3::new(1.2, 0.3, 0.35), 0.018, 11));
            assert!(w.grains.len() > 2 * esker_darcy::DEPOSIT_CHUNK);
            let field = LinearPressure { value: 0.0, gradient: DVec3::new(-1e4, 0.0, 0.0), origin: domain.hi };
            w.fluid_boundary = Some(bc([P, NF, NF, NF, NF, P], field, InitialPressure::Prescribed));
            let mut d = darcy(DarcyParams { cell_size: Some(0.02), ..Default::default() }, &mut w);
            assert!(d.grid().unwrap().len() > 2 * esker_darcy::solver::CELL_CHUNK);
            for s in 0..5 {
                for i in 0..w.grains.len() {
                    let v = DVec3::new(0.02 * ((i + s) as f64).sin(), 0.0, -0.01);
                    w.grains.velocity[i] = v;
                    w.grains.position[i] += v * w.dt;
                }
                run(&mut d, &mut w, 1);
            }
            d.apply_forces(&mut w);
            (d.pressure().to_vec(), w.grains.force.clone())
        })
    };
    let (p1, f1) = run_with(1);
    let (p2, f2) = run_with(2);
    assert!(p1.iter().zip(&p2).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(f1.iter().zip(&f2).all(|(a, b)| a == b));
    assert!(p1.iter().any(|&p| p != 0.0));
}

#[test]
fn checkpoint_continues_bit_for_bit() {
    let domain = open_box(DVec3::ZERO, DVec3::new(0.4, 0.15, 0.3));
    let grains = lattice(DVec3::ZERO, DVec3::new(0.4, 0.15, 0.25), 0.025, 5);
    let field = LinearPressure { value: 0.0, gradient: DVec3::new(-1e3, 0.0, 0.0), origin: domain.hi };
    let make = || {
        let mut w = world(domain, &grains);
        w.fluid_boundary = Some(bc([P, NF, NF, NF, NF, P], field, InitialPressure::Prescribed));
        w
    };
    let params = DarcyParams { cell_size: Some(0.04), step_interval: 3, ..Default::default() };
    let shake = |w: &mut World, s: usize| {
        for i in 0..w.grains.len() {
            let v = DVec3::new(0.0, 0.0, -0.02 * ((i * 7 + s) as f64).cos());
            w.grains.velocity[i] = v;
            w.grains.position[i] += v * w.dt;
        }
    };
    let mut w = make();
    let mut a = darcy(params.clone(), &mut w);
    for s in 0..7 {
        shake(&mut w, s);
        run(&mut a, &mut w, 1);
    }
    let saved = a.save_state();
    let w_saved = w.clone();
    for s in 7..20 {
        shake(&mut w, s);
        run(&mut a, &mut w, 1);
    }
    let mut w2 = w_saved;
    let mut b = Darcy::new(params);
    b.load_state(&saved).unwrap();
    b.begin_stage(&mut w2).unwrap();
    for s in 7..20 {
        shake(&mut w2, s);
        run(&mut b, &mut w2, 1);
    }
    assert_eq!(a.fluid_steps(), b.fluid_steps());
    assert!(a.pressure().iter().zip(b.pressure()).all(|(x, y)| x.to_bits() == y.to_bits()));
}

#[test]
fn bad_parameters_are_refused_with_the_field_named() {
    let bad = DarcyParams { porosity_max: 1.0, step_interval: 0, ..Default::default() };
    let fields: Vec<String> = bad.validate().into_iter().map(|e| e.field).collect();
    assert!(fields.contains(&"porosity_max".to_string()) && fields.contains(&"step_interval".to_string()));
    assert!(DarcyParams::default().validate().is_empty());
    let _ = Faces::default();
}

/// Near the limit of f64, CG's recursive residual meets the tolerance before the true
/// one does; the solver restarts from the true residual instead of failing the step.
#[test]
fn tight_tolerances_converge_on_the_true_residual() {
    // Without the restart the step at 3e-15 fails (true residual above the tolerance).
    for tol in [1e-13, 3e-15, 1e-15] {
        for r in moving_block(tol, 30) {
            assert!(r.converged && r.residual <= tol, "tol {tol:e}: true residual {:e} after {} iterations", r.residual, r.iterations);
        }
    }
}

