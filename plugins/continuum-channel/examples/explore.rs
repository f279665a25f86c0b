//! Runs the solver on a params RON file (or the defaults) and prints a profile summary;
//! with FIG_OUT=DIR it also writes DIR/profiles.png.
//! `cargo run --release --example explore -p esker-continuum-channel -- [params.ron] [days]`
use esker_continuum_channel::params::ContinuumChannelParams;
use esker_continuum_channel::solver::ChannelSolver;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let params: ContinuumChannelParams = match args.get(1) {
        Some(p) if p != "-" => ron::from_str(&std::fs::read_to_string(p).unwrap()).unwrap(),
        _ => ContinuumChannelParams::default(),
    };
    let days: f64 = args.get(2).map(|d| d.parse().unwrap()).unwrap_or(2.0);
    let errs = params.check();
    assert!(errs.is_empty(), "{errs:?}");
    let closure = params.closure_law(std::path::Path::new(".")).unwrap();
    let mut s = ChannelSolver::new(&params, closure);
    let t0 = std::time::Instant::now();
    let end = days * 86400.0;
    let mut t = 0.0;
    while t < end {
        t = (t + 3600.0).min(end);
        s.advance(t, u64::MAX).unwrap();
    }
    let el = t0.elapsed();
    if let Some(dir) = std::env::var_os("FIG_OUT") {
        let dir = std::path::PathBuf::from(dir);
        std::fs::create_dir_all(&dir).unwrap();
        esker_continuum_channel::output::write_figure(&dir.join("profiles.png"), &s, 900, 1100, "explore").unwrap();
    }
    let n = s.area().len();
    println!("wall {:?}  stats {:?}", el, s.stats());
    println!("V = {:.4} m3, length = {:.1} m, start = {:.1} m, budget err = {:.3e}, viol = {:.2e}", s.channel_volume(), s.channel_length(), s.channel_start(), s.budget_error(), s.bound_violation());
    println!("budget {:?}", s.budget());
    println!("{:>8} {:>11} {:>11} {:>11} {:>11} {:>11} {:>11} {:>11}", "s", "Q", "P_c", "P_i", "Q_s", "S", "S_max", "dS/dt");
    let step = (n / 25).max(1);
    for i in (0..n).step_by(step).chain(std::iter::once(n - 1)) {
        println!("{:8.1} {:11.4e} {:11.4e} {:11.4e} {:11.4e} {:11.4e} {:11.4e} {:11.4e}", s.coordinates()[i], s.discharge()[i], s.effective_pressure()[i], s.ice_pressure()[i], s.sediment_flux()[i], s.area()[i], s.max_area()[i], s.area_rate()[i]);
    }
}
