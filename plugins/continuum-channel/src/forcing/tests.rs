//! Tests of the forcing files: units and interpolation, the place named in each refusal
//! of a malformed file, a profile's cover and sign, a melt field's interpolation and
//! refusals, and the built-in cycles.

use std::path::Path;

use super::*;

fn p() -> &'static Path {
    Path::new("melt.csv")
}

#[test]
fn hydrograph_reads_units_and_interpolates() {
    let t = Table::parse(p(), "# a comment\ntime [d], melt_factor [1]\n0, 0\n1, 2\n\n3, 2\n").unwrap();
    let h = Hydrograph::from_table(&t).unwrap();
    assert_eq!(h.time, [0.0, 86400.0, 259200.0]);
    assert_eq!(h.factor(43200.0), 1.0);
    assert_eq!(h.factor(-5.0), 0.0);
    assert_eq!(h.factor(1e9), 2.0);
    assert!(h.head_discharge.is_none());
    let t = Table::parse(p(), "time [h],head_discharge [l/s]\n0,10\n2,30\n").unwrap();
    let h = Hydrograph::from_table(&t).unwrap();
    assert!((h.head_discharge(3600.0).unwrap() - 0.02).abs() < 1e-15);
}

#[test]
fn malformed_files_name_line_column_and_field() {
    let cases: &[(&str, usize, usize, &str, &str)] = &[
        ("time [d],melt_factor [1]\n0,1\n1,x\n", 3, 3, "melt_factor", "not a number"),
        ("time [d],melt_factor [1]\n0,1\n1\n", 3, 1, "time", "1 values where the header"),
        ("time [d],melt_factor [1]\n0,1\n0,2\n", 3, 1, "time", "must increase"),
        ("time [d],melt_factor\n0,1\n", 1, 10, "melt_factor", "name [unit]"),
        ("time [weeks],melt_factor [1]\n0,1\n", 1, 1, "time", "unit `[weeks]`"),
        ("time [d],melt_factor [1]\n0,-1\n", 2, 3, "melt_factor", "must be ≥ 0"),
        ("time [d],melt_factor [1], rain [mm]\n0,1,2\n", 1, 27, "rain", "unknown column"),
        ("time [d],melt_factor [1]\n", 1, 1, "time", "no data rows"),
        ("time [d],melt_factor [1]\n0,  inf\n", 2, 5, "melt_factor", "not finite"),
    ];
    for &(text, line, column, field, what) in cases {
        let e = Table::parse(p(), text).and_then(|t| Hydrograph::from_table(&t)).unwrap_err();
        let CsvError::At { line: l, column: c, field: f, message, .. } = &e else { panic!("{e}") };
        assert_eq!((*l, *c, f.as_str()), (line, column, field), "{text:?}: {e}");
        assert!(message.contains(what), "{text:?}: {e}");
        assert!(e.to_string().starts_with(&format!("melt.csv:{line}:{column}: field `{field}`")), "{e}");
    }
}

#[test]
fn profile_checks_cover_and_sign() {
    let good = "s [km],bed [m],surface [m]\n0,10,60\n0.5,0,40\n1,0,1\n";
    let pr = Profile::from_table(&Table::parse(p(), good).unwrap(), 1000.0).unwrap();
    assert_eq!(pr.at(250.0), (5.0, 45.0));
    let short = "s [m],bed [m],thickness [m]\n0,0,10\n900,0,1\n";
    let e = Profile::from_table(&Table::parse(p(), short).unwrap(), 1000.0).unwrap_err().to_string();
    assert!(e.contains(":3:1: field `s`") && e.contains("reach the terminus"), "{e}");
    let below = "s [m],bed [m],surface [m]\n0,0,10\n1000,5,1\n";
    let e = Profile::from_table(&Table::parse(p(), below).unwrap(), 1000.0).unwrap_err().to_string();
    assert!(e.contains(":3:") && e.contains("surface is below the bed"), "{e}");
}

#[test]
fn melt_field_interpolates_and_refuses() {
    let text = "time [d],s [m],melt [m2/s]\n0,0,0\n0,1000,1e-5\n2,0,2e-5\n2,500,2e-5\n2,1000,2e-5\n";
    let f = MeltField::from_table(&Table::parse(p(), text).unwrap(), 1000.0).unwrap();
    let mut out = [0.0; 3];
    f.sample(&[0.0, 500.0, 1000.0], 86400.0, &mut out);
    for (o, e) in out.iter().zip([1e-5, 0.5 * (5e-6 + 2e-5), 1.5e-5]) {
        assert!((o - e).abs() < 1e-20, "{o} vs {e}");
    }
    f.sample(&[250.0], 1e9, &mut out[..1]);
    assert_eq!(out[0], 2e-5);
    for (text, line, column, what) in [
        ("time [d],s [m],melt [m2/s]\n0,0,0\n0,900,1\n", 3, 3, "reach the terminus"),
        ("time [d],s [m],melt [m2/s]\n1,0,0\n1,1000,1\n0,0,0\n0,1000,0\n", 4, 1, "must not decrease"),
        ("time [d],s [m],melt [m2/s]\n0,0,0\n0,0,1\n", 3, 3, "must increase within one time"),
        ("time [d],s [m],melt [mm/d]\n0,0,0\n", 1, 16, "unit `[mm/d]`"),
    ] {
        let e = MeltField::from_table(&Table::parse(p(), text).unwrap(), 1000.0).unwrap_err();
        let CsvError::At { line: l, column: c, message, .. } = &e else { panic!("{e}") };
        assert_eq!((*l, *c), (line, column), "{text:?}: {e}");
        assert!(message.contains(what), "{e}");
    }
}

#[test]
fn cycles() {
    let s = Seasonal { start_day: 10.0, length_days: 100.0, base: 0.1 };
    assert_eq!(s.factor(0.0), 0.1);
    assert!((s.factor(60.0 * 86400.0) - 1.0).abs() < 1e-12);
    let d = Diurnal { amplitude: 0.5, peak_hour: 15.0 };
    assert!((d.factor(15.0 * 3600.0) - 1.5).abs() < 1e-12);
    assert!((d.factor(3.0 * 3600.0) - 0.5).abs() < 1e-12);
}
