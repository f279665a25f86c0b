//! `esker width`: the channel width W of saved states measured again, with other bin
//! widths and depth thresholds than the run used.
//!
//! The paper does not say how it measured W_max (Fig 7). esker's `channel-width` module
//! counts the open x-bins of width d̄ whose sediment surface lies more than d̄ below the
//! ice wall (see its docs); a different but equally reasonable choice moves W by a bin or
//! two on each flank. This command takes the final state of a run (`RUN_DIR/restart.esk`),
//! any checkpoint or a shipped packing, and measures it with exactly the module's code
//! ([`ChannelWidth::measure`]) for every pair of the bin widths and depth thresholds
//! given, so the size of that choice can be stated with evidence rather than guessed.
//! With the defaults (one bin width d̄, one threshold d̄) it gives the run's own final
//! `channel_width` again, bit for bit.
//!
//! Lengths are metres (`0.05`) or multiples of the state's mean grain diameter d̄
//! (`1.5d`). The table goes to stdout; `--csv FILE` also writes it with every digit.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use esker_channel_width::{ChannelWidth, ChannelWidthParams};

use crate::CmdResult;

/// A length given on the command line: metres, or a multiple of the mean diameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Length {
    /// Metres.
    Metres(f64),
    /// This many mean grain diameters d̄.
    Diameters(f64),
}

impl Length {
    /// The length in metres for a state of mean diameter `mean_diameter` (m).
    fn metres(self, mean_diameter: f64) -> f64 {
        match self {
            Length::Metres(m) => m,
            Length::Diameters(k) => k * mean_diameter,
        }
    }
}

/// Parses `0.05` (m) or `1.5d` (mean diameters); clap's value parser.
pub fn parse_length(s: &str) -> Result<Length, String> {
    let t = s.trim();
    let (num, diam) = match t.strip_suffix('d') {
        Some(n) => (n.trim(), true),
        None => (t.strip_suffix('m').map(str::trim).unwrap_or(t), false),
    };
    let v: f64 = num.parse().map_err(|_| format!("`{s}` is not a length (metres, e.g. 0.04, or mean diameters, e.g. 1.5d)"))?;
    if !v.is_finite() || v < 0.0 {
        return Err(format!("`{s}`: a length must be finite and ≥ 0"));
    }
    Ok(if diam { Length::Diameters(v) } else { Length::Metres(v) })
}

/// The options of `esker width`.
#[derive(Debug, Clone)]
pub struct WidthOptions<'a> {
    /// Run folders (their `restart.esk`), checkpoints or packings.
    pub sources: &'a [PathBuf],
    /// Bin widths (default: d̄ alone).
    pub bin_widths: &'a [Length],
    /// Depth thresholds (default: d̄ alone).
    pub depth_thresholds: &'a [Length],
    /// W = 2 × extent (the module's default: the domain is half a symmetric channel).
    pub mirror: bool,
    /// Also write the table here as CSV.
    pub csv: Option<&'a Path>,
}

/// One measurement: a state with one bin width and one threshold.
struct Row {
    source: String,
    grains: usize,
    mean_diameter: f64,
    reference: f64,
    bin_width: f64,
    depth_threshold: f64,
    width: f64,
    depth: f64,
    area: f64,
}

/// Measures every source with every pair of lengths.
fn measure_all(o: &WidthOptions<'_>) -> Result<Vec<Row>> {
    let default = [Length::Diameters(1.0)];
    let bins = if o.bin_widths.is_empty() { &default[..] } else { o.bin_widths };
    let depths = if o.depth_thresholds.is_empty() { &default[..] } else { o.depth_thresholds };
    let mut rows = Vec::new();
    for source in o.sources {
        let file = crate::export::source_file(source);
        let bytes = std::fs::read(&file).with_context(|| {
            if source.is_dir() {
                format!("cannot read {} (a run folder has it once its run has ended or checkpointed)", file.display())
            } else {
                format!("cannot read {}", file.display())
            }
        })?;
        let world = esker_core::prepare::load_world(&bytes).map_err(|e| anyhow!("{}: {e}", file.display()))?;
        let g = &world.grains;
        if g.is_empty() {
            bail!("{}: no grains to measure", file.display());
        }
        let mean_diameter = 2.0 * g.radius.iter().sum::<f64>() / g.len() as f64;
        for &b in bins {
            let bin_width = b.metres(mean_diameter);
            if bin_width <= 0.0 {
                bail!("--bin-width: a bin width must be positive (got {bin_width} m)");
            }
            for &t in depths {
                // Lengths equal to d̄ are passed as None, the module's own default, so the
                // default row is the very computation the run made.
                let as_param = |l: Length| match l {
                    Length::Diameters(k) if k == 1.0 => None,
                    other => Some(other.metres(mean_diameter)),
                };
                let params = ChannelWidthParams { bin_width: as_param(b), depth_threshold: as_param(t), mirror: o.mirror };
                let m = ChannelWidth::measure(&params, &world);
                rows.push(Row {
                    source: file.display().to_string(),
                    grains: g.len(),
                    mean_diameter,
                    reference: m.reference,
                    bin_width: m.bin_width,
                    depth_threshold: t.metres(mean_diameter),
                    width: m.width,
                    depth: m.depth,
                    area: m.area,
                });
            }
        }
    }
    Ok(rows)
}

/// `esker width`: prints (and optionally writes) the table.
pub fn width(o: &WidthOptions<'_>) -> CmdResult {
    if o.sources.is_empty() {
        bail!("esker width: give at least one run folder, checkpoint or packing");
    }
    let rows = measure_all(o)?;
    let mut out = std::io::stdout().lock();
    let mut last = String::new();
    for r in &rows {
        if r.source != last {
            writeln!(
                out,
                "{}: {} grains, mean diameter d = {:.5} m, reference height (ice wall) z = {:.4} m",
                r.source, r.grains, r.mean_diameter, r.reference
            )?;
            writeln!(out, "  {:>22}  {:>22}  {:>8}  {:>9}  {:>9}", "bin width [m]", "depth threshold [m]", "W [m]", "depth [m]", "area [m2]")?;
            last.clone_from(&r.source);
        }
        writeln!(
            out,
            "  {:>12.5} ({:>5.2} d)  {:>12.5} ({:>5.2} d)  {:>8.4}  {:>9.4}  {:>9.4}",
            r.bin_width,
            r.bin_width / r.mean_diameter,
            r.depth_threshold,
            r.depth_threshold / r.mean_diameter,
            r.width,
            r.depth,
            r.area
        )?;
    }
    if let Some(path) = o.csv {
        let mut s = String::from("source,grains,mean_diameter_m,reference_m,bin_width_m,depth_threshold_m,channel_width_m,channel_depth_m,channel_area_m2\n");
        for r in &rows {
            s.push_str(&format!(
                "{},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e}\n",
                r.source, r.grains, r.mean_diameter, r.reference, r.bin_width, r.depth_threshold, r.width, r.depth, r.area
            ));
        }
        let tmp = path.with_extension("csv.tmp");
        std::fs::write(&tmp, s).with_context(|| format!("cannot write {}", tmp.display()))?;
        std::fs::rename(&tmp, path).with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))?;
        eprintln!("esker width: {} rows to {}", rows.len(), path.display());
    }
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths_read_as_metres_or_diameters_and_bad_ones_are_refused() {
        assert_eq!(parse_length("0.04"), Ok(Length::Metres(0.04)));
        assert_eq!(parse_length("0.04m"), Ok(Length::Metres(0.04)));
        assert_eq!(parse_length("1.5d"), Ok(Length::Diameters(1.5)));
        assert_eq!(parse_length("0"), Ok(Length::Metres(0.0)));
        assert!(parse_length("abc").unwrap_err().contains("`abc` is not a length"));
        assert!(parse_length("-1d").unwrap_err().contains("≥ 0"));
        assert!(parse_length("inf").unwrap_err().contains("finite"));
        assert_eq!(Length::Diameters(2.0).metres(0.02), 0.04);
    }
}
