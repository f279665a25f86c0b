//! The pure pieces of the drawing and of the browser's estimates, on fixed inputs: the
//! number, duration, wall-time and count formats, the buckets of the displacement
//! colour scale, the min/max decimation of a long series (which must keep a spike) and
//! the sediment surface over the fake scene's grains.

use super::super::{estimate, ui};
use super::grains;

#[test]
fn helpers() {
    assert_eq!(ui::fmt_num(0.0), "0");
    assert_eq!(ui::fmt_num(1234.5), "1234");
    assert_eq!(ui::fmt_num(0.02269), "0.02269");
    assert_eq!(ui::fmt_num(1.5e-6), "1.50e-6");
    assert_eq!(ui::fmt_duration(3725.0), "01:02:05");
    assert_eq!(estimate::fmt_wall(30.0), "<1 min");
    assert_eq!(estimate::fmt_wall(125.0), "2 min");
    assert_eq!(estimate::fmt_wall(9000.0), "2.5 h");
    assert_eq!(estimate::fmt_wall(37.0 * 3600.0), "37 h");
    assert_eq!(estimate::fmt_wall(4.0 * 86400.0), "4.0 d");
    assert_eq!(estimate::fmt_count(58_000), "58,000");
    assert_eq!(estimate::fmt_count(1_234_567), "1,234,567");
    assert_eq!(estimate::fmt_count(999), "999");
    for (n, t) in [(950, "950"), (1000, "1k"), (1234, "1.2k"), (9999, "10k"), (58_000, "58k"), (999_999, "1M"), (1_300_000, "1.3M"), (13_000_000, "13M")] {
        assert_eq!(estimate::fmt_count_short(n), t);
    }
    assert_eq!(ui::dz_bucket(0.0, 1.0), 4);
    assert_eq!(ui::dz_bucket(-1.0, 1.0), 0);
    assert_eq!(ui::dz_bucket(5.0, 1.0), 8);
    assert_eq!(ui::dz_bucket(1.0, 0.0), 4);
    let xs: Vec<f64> = (0..10_000).map(|k| k as f64).collect();
    let ys: Vec<f64> = xs.iter().map(|x| if *x == 5000.0 { 100.0 } else { x.sin() }).collect();
    let d = ui::decimate(&xs, &ys, 50);
    assert!(d.len() <= 100 && d.iter().any(|p| p.1 == 100.0), "keeps the spike in {} points", d.len());
    let out = ui::surface_outline(&grains());
    assert_eq!(out.len(), 5);
    assert!((out[2].1 - 0.06).abs() < 1e-12, "{out:?}");
}
