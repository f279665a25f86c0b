//! A process-wide stop (`esker_core::runner::stop_all`, what SIGTERM and Ctrl-C call) is
//! honoured inside `advance`, not only between the runner's chunks of steps (issue 18,
//! item 9). Its own test binary: the flag cannot be cleared and would stop other tests.

use esker_continuum_channel::params::ContinuumChannelParams;
use esker_continuum_channel::ChannelSolver;

#[test]
fn advance_returns_at_once_after_a_stop() {
    let p = ContinuumChannelParams { nodes: 200_000, ..Default::default() };
    let mut s = ChannelSolver::new(&p, p.closure_law(std::path::Path::new(".")).unwrap());
    // Runs normally first.
    let taken = s.advance(600.0, u64::MAX).unwrap();
    assert!(taken >= 1 && s.time() == 600.0);
    // A stop from another thread while a long advance (2 days, no step limit) is under way:
    // the advance comes back early with the state of the last accepted step.
    let stopper = std::thread::spawn(|| {
        std::thread::sleep(std::time::Duration::from_millis(300));
        esker_core::runner::stop_all();
    });
    let t0 = std::time::Instant::now();
    s.advance(2.0 * 86400.0, u64::MAX).unwrap();
    stopper.join().unwrap();
    println!("advance returned after {:.3} s at t = {} s", t0.elapsed().as_secs_f64(), s.time());
    assert!(s.time() < 2.0 * 86400.0, "stopped before the end: t = {}", s.time());
    assert_eq!(s.bound_violation(), 0.0);
    // Once stopped, an advance takes no step at all.
    let t = s.time();
    assert_eq!(s.advance(t + 86400.0, u64::MAX).unwrap(), 0);
    assert_eq!(s.time(), t);
}
