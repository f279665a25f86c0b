//! The melt-season comparison of issue 17: runs `scenarios/continuum-melt-season.ron`
//! (plastic till) and `scenarios/continuum-melt-season-viscous.ron` (viscous till) through
//! the core's loader and builder, records S(s, t) and P_c(s, t), and draws both side by
//! side with the channel volume and the sediment export (docs/continuum/melt-season.png).
//! Prints the wall time of each run and a summary table.
//!
//! `cargo run --release -p esker-continuum-channel --example melt_season -- [OUT.png] [--set k=v ...]`

use std::path::{Path, PathBuf};
use std::time::Instant;

use esker_continuum_channel::season::{write_season_figure, History};
use esker_continuum_channel::{ContinuumChannelModel, ContinuumChannelPlugin};
use esker_core::plugin::Registry;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out = args.first().filter(|a| !a.starts_with("--")).map(PathBuf::from).unwrap_or_else(|| root.join("docs/continuum/melt-season.png"));
    let sets: Vec<String> = args.windows(2).filter(|w| w[0] == "--set").map(|w| w[1].clone()).collect();
    let mut registry = Registry::new();
    registry.add_plugin(&ContinuumChannelPlugin).unwrap();
    // Scalars hourly; profiles once a day at 15:00, the peak of the diurnal melt cycle
    // (more columns than pixels would only draw the diurnal cycle as a moiré).
    let sample = 3600.0;
    let mut runs = Vec::new();
    for (file, name) in [("continuum-melt-season.ron", "plastic (DEM fit)"), ("continuum-melt-season-viscous.ron", "viscous")] {
        let path = root.join("scenarios").join(file);
        let t0 = Instant::now();
        let loaded = esker_core::scenario::load(&path, &registry, &sets).unwrap_or_else(|e| panic!("{file}: {e}"));
        let mut model = esker_core::assemble::build_model(&loaded).unwrap_or_else(|e| panic!("{file}: {e}"));
        let end: f64 = loaded.scenario.stages.iter().map(|s| s.duration).sum();
        for (k, st) in loaded.scenario.stages.iter().enumerate() {
            model.begin_stage(st, k).unwrap();
        }
        let mut h = {
            let cm = model.as_any().unwrap().downcast_ref::<ContinuumChannelModel>().unwrap();
            let mut h = History::new(name, cm.solver(), 200);
            h.record(cm.solver());
            h.record_profiles(cm.solver());
            h
        };
        let mut t = 0.0f64;
        while t < end {
            t = (t + sample).min(end);
            while model.time() < t {
                model.advance(t, u64::MAX).unwrap();
            }
            let cm = model.as_any().unwrap().downcast_ref::<ContinuumChannelModel>().unwrap();
            h.record(cm.solver());
            if ((t / 3600.0).round() as i64 - 15).rem_euclid(24) == 0 {
                h.record_profiles(cm.solver());
            }
        }
        let wall = t0.elapsed().as_secs_f64();
        let cm = model.as_any().unwrap().downcast_ref::<ContinuumChannelModel>().unwrap();
        let st = cm.solver().stats();
        let b = cm.solver().budget();
        println!(
            "{file}: {:.2} s wall, {} steps ({} rejected, {} unconverged), budget error {:.2e} m³; exported {:.1}, flank collapse {:.1}, creep inflow {:.1}, floor fill {:.1} m³ of solids",
            wall, st.steps, st.rejected_steps, st.unconverged_steps, cm.solver().budget_error(), b.exported, b.flank_collapse, b.creep_inflow, b.floor_fill
        );
        runs.push(h);
    }
    println!("| closure | peak channel volume (m³, day) | volume at day 120 (m³) | sediment exported (m³ of solids) | furthest upstream channel start (m, day) | lowest P_c at 15:00 (kPa) | share of (s, day) at 15:00 with P_c < 0 |");
    println!("| --- | ---: | ---: | ---: | ---: | ---: | ---: |");
    for h in &runs {
        let (k, v) = h.volume.iter().enumerate().fold((0, f64::MIN), |a, (k, &v)| if v > a.1 { (k, v) } else { a });
        let (ks, s) = h.start.iter().enumerate().fold((0, f64::MAX), |a, (k, &v)| if v < a.1 { (k, v) } else { a });
        let all: Vec<f64> = h.pressure.iter().flatten().copied().collect();
        let low = all.iter().copied().fold(f64::MAX, f64::min);
        let share = all.iter().filter(|&&p| p < 0.0).count() as f64 / all.len() as f64;
        println!(
            "| {} | {:.2} (day {:.1}) | {:.2} | {:.2} | {:.0} (day {:.1}) | {:.0} | {:.2} |",
            h.name,
            v,
            h.time[k] / 86400.0,
            h.volume.last().unwrap(),
            h.exported.last().unwrap(),
            s,
            h.time[ks] / 86400.0,
            low / 1e3,
            share
        );
    }
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).unwrap();
    }
    let refs: Vec<&History> = runs.iter().collect();
    write_season_figure(&out, &refs, "melt season, 2 km flowline: plastic (left) and viscous (right) till; profiles daily at 15:00").unwrap();
    println!("figure: {}", out.display());
}
