//! The Model adapter: observables, profile output, restart as continuation.

use esker_continuum_channel::params::ContinuumChannelParams;
use esker_continuum_channel::ContinuumChannelModel;
use esker_core::model::Model;

fn model(nodes: usize) -> ContinuumChannelModel {
    let p = ContinuumChannelParams { nodes, ..Default::default() };
    ContinuumChannelModel::new(&p, std::path::Path::new(".")).unwrap()
}

#[test]
fn restart_is_a_continuation_bit_for_bit() {
    let mut a = model(300);
    a.advance(30000.0, u64::MAX).unwrap();
    let bytes = a.checkpoint().unwrap();
    a.advance(100000.0, u64::MAX).unwrap();
    let mut b = model(300);
    b.restore(&bytes).unwrap();
    assert_eq!(b.time(), 30000.0);
    b.advance(100000.0, u64::MAX).unwrap();
    let (sa, sb) = (a.solver(), b.solver());
    assert_eq!(sa.time(), sb.time());
    for i in 0..300 {
        assert_eq!(sa.area()[i].to_bits(), sb.area()[i].to_bits(), "S at node {i}");
        assert_eq!(sa.effective_pressure()[i].to_bits(), sb.effective_pressure()[i].to_bits(), "P_c at node {i}");
    }
    assert_eq!(sa.budget(), sb.budget());
    // A checkpoint of another grid is refused.
    let mut c = model(200);
    assert!(c.restore(&bytes).is_err());
    assert!(c.restore(&[1, 2, 3]).is_err());
}

#[test]
fn observables_match_their_names_and_advance_respects_max_steps() {
    let mut m = model(100);
    let names = m.observable_names();
    let mut v = Vec::new();
    m.observables(&mut v);
    assert_eq!(v.len(), names.len());
    assert!(v.iter().all(|x| x.is_finite()));
    let r = m.advance(1e6, 3).unwrap();
    assert_eq!(r.steps, 3);
    assert!(m.time() < 1e6);
    let view = m.profile_view().unwrap();
    assert_eq!(view.s.len(), 100);
    let names: Vec<&str> = view.series.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["P_c", "Q", "S", "S_max"]);
}

#[test]
fn profile_frames_append_in_long_format() {
    let dir = std::env::temp_dir().join(format!("esker-cc-frames-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut m = model(50);
    m.write_fields(&dir, 0).unwrap();
    m.advance(3600.0, u64::MAX).unwrap();
    m.write_fields(&dir, 1).unwrap();
    m.write_fields(&dir, 2).unwrap(); // same time again: no duplicate rows
    let text = std::fs::read_to_string(dir.join("profiles.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "time,s,Q,P_c,P_i,P_w,Q_s,S,S_max,dS_dt");
    assert_eq!(lines.len(), 1 + 2 * 50);
    assert!(lines[1].starts_with("0,0,"));
    assert!(lines[51].starts_with("3600,0,"));
    // Frame 0 starts a new file.
    m.write_fields(&dir, 0).unwrap();
    assert_eq!(std::fs::read_to_string(dir.join("profiles.csv")).unwrap().lines().count(), 51);
    let files = m.finish(&dir).unwrap();
    assert_eq!(files, [std::path::PathBuf::from("profiles.png")]);
    assert!(std::fs::metadata(dir.join("profiles.png")).unwrap().len() > 1000);
    std::fs::remove_dir_all(&dir).ok();
}
