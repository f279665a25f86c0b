//! The command line: clap's description of every subcommand and its flags. `main`
//! dispatches each to its `cmd::*` module (or to `bench`, `export` and the UI).

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// esker: sediment around subglacial channels (grain-scale DEM, pore water, continuum channel model).
#[derive(Parser, Debug)]
#[command(name = "esker", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a scenario headless, with a progress bar on stderr.
    Run {
        /// The scenario file (.ron).
        scenario: PathBuf,
        /// Output folder (default: runs/<scenario name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (default: all cores). Results are identical for any count.
        #[arg(long)]
        threads: Option<usize>,
        /// Override a scenario value, e.g. `--set modules.ice-wall.normal_stress=5e3`
        /// or `--set stages[1].duration=2.0` (repeatable). The value is read as RON, as
        /// in the scenario file (`Some("fit.json")`, `None`, `Viscous(viscosity: 2e10)`);
        /// a plain word is a string.
        #[arg(long = "set", value_name = "PATH=VALUE")]
        overrides: Vec<String>,
        /// Do not draw the progress bar.
        #[arg(long)]
        quiet: bool,
        /// Continue the interrupted run in the output folder from its checkpoint
        /// (`restart.esk` + `restart.json`, saved every `output.checkpoint_interval` of wall
        /// time, `output.checkpoint_count` times over the run and when a run is stopped);
        /// same scenario file and --set options.
        #[arg(long)]
        resume: bool,
        /// Replace the results of an earlier run in the output folder (without it, a
        /// folder holding another run's results is refused).
        #[arg(long, conflicts_with = "resume")]
        force: bool,
    },
    /// Open the terminal UI on a scenario file (runs it at once) or a folder of them
    /// (default: scenarios/). Falls back to `esker run` when stdout is not a terminal.
    Tui {
        /// A scenario file (.ron) or a folder of them.
        scenario: Option<PathBuf>,
        /// Output folder (default: runs/<scenario name>; for a folder, one sub-folder per scenario).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Override a scenario value (repeatable), as for `esker run`.
        #[arg(long = "set", value_name = "PATH=VALUE")]
        overrides: Vec<String>,
    },
    /// Check scenario, sweep (*.sweep.ron) and study (*.study.ron) files without running
    /// them: everything `esker run` would refuse (sizes beyond the machine's memory,
    /// impossible placements, unknown observables...) is refused here.
    Validate {
        /// Scenario, sweep or study files.
        #[arg(required = true)]
        scenarios: Vec<PathBuf>,
        /// Override a scenario value (repeatable), as for `esker run`; applied to every
        /// run of a sweep or study.
        #[arg(long = "set", value_name = "PATH=VALUE")]
        overrides: Vec<String>,
    },
    /// Draw observables of a run against time (RUN_DIR/observables.csv) as PNG figures,
    /// one per observable: OUT/NAME.png (OUT: the run folder). With --compare, other
    /// runs' curves on the same axes; with --profile, profiles.csv columns along the
    /// channel (the continuum model, Fig 12).
    Plot(PlotArgs),
    /// Draw a run's channel cross-section as a PNG (Figs 6, 9, 10, 11): grains as discs
    /// of their radius seen along y (back to front), coloured by a frame field, with a
    /// colour bar and the ice wall; optionally a vector field as arrows over a fluid cell
    /// field. A sweep folder gives one panel per run; several frames, a row per frame.
    Render(RenderArgs),
    /// Prepare a preparation scenario (or read it from the cache) and, with --ship,
    /// write its final grains as a shipped packing (PREP_DIR/packings/NAME-KEY.packing)
    /// that a fresh clone reads instead of preparing again.
    Prepare {
        /// The preparation scenario (.ron), e.g. scenarios/prep/dry-channel-paper-relax.ron.
        scenario: PathBuf,
        /// Write the shipped packing.
        #[arg(long)]
        ship: bool,
        /// Adopt the final state of a completed `esker run` of this scenario (its --out
        /// folder) as the cache entry instead of running it again; refused unless the
        /// run completed with this scenario's key.
        #[arg(long, value_name = "RUN_DIR")]
        adopt: Option<PathBuf>,
        /// Worker threads (default: all cores). Results are identical for any count.
        #[arg(long)]
        threads: Option<usize>,
    },
    /// List the registered plugins and their parameters.
    Plugins {
        /// List what a plugin library (a cdylib built against esker-plugin-abi) provides
        /// instead of the built-in plugins (repeatable).
        #[arg(long = "load", value_name = "LIBRARY")]
        load: Vec<PathBuf>,
    },
    /// Run every scenario with expectations under the given paths and report
    /// `N passed, M failed`; exits non-zero on any failure.
    Test {
        /// Files or folders (default: scenarios/).
        paths: Vec<PathBuf>,
        /// Worker threads.
        #[arg(long)]
        threads: Option<usize>,
        /// Keep outputs here (default: a temporary folder).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run a scenario over a list of parameter values (a sweep file), in parallel, and
    /// write sweep.csv, fit.json and figures.
    Sweep {
        /// The sweep file (.ron).
        sweep: PathBuf,
        /// Output folder (default: runs/<sweep name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Runs at a time (default: one per core, each on cores/jobs threads).
        #[arg(long)]
        jobs: Option<usize>,
        /// Run only every n-th value starting at the i-th (`i/n`), for splitting a sweep
        /// over machines; finish with --merge.
        #[arg(long)]
        shard: Option<String>,
        /// Do not run anything: build the table, fit and figures from DIR/runs.
        #[arg(long)]
        merge: bool,
        /// Continue the interrupted runs in DIR/runs from their checkpoints, keep the
        /// completed ones and start the rest (same sweep file and options).
        #[arg(long, conflicts_with = "merge")]
        resume: bool,
        /// With --merge: take only the runs that completed and leave out the others
        /// (missing, still running, stopped at a checkpoint), listing them; for a first
        /// look at a campaign that is still going. The figures and fit.json say so.
        #[arg(long, requires = "merge")]
        partial: bool,
    },
    /// Studies of the numerics: `esker study accuracy STUDY.ron` measures what accuracy
    /// costs in time (accuracy.csv, accuracy.md, error-against-wall-time PNGs).
    Study {
        #[command(subcommand)]
        study: StudyCommand,
    },
    /// Write a run's final grains (RUN_DIR/restart.esk), a checkpoint or a shipped packing
    /// as a LAMMPS data file or a CSV table.
    Export {
        /// A run folder, a `restart.esk` or a `.packing` file.
        source: PathBuf,
        /// Output format.
        #[arg(long, value_enum, default_value = "lammps-data")]
        format: crate::export::ExportFormat,
        /// Output file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Measure the channel width W of saved states again with other bin widths and depth
    /// thresholds (the definition's share of a difference in W_max): the table to stdout.
    /// Lengths in metres (0.04) or mean grain diameters (1.5d); the defaults (1d, 1d)
    /// give the run's own final channel_width.
    Width {
        /// Run folders (their restart.esk), checkpoints or shipped packings.
        #[arg(required = true)]
        sources: Vec<PathBuf>,
        /// x-bin widths to measure with, comma-separated (default: 1d).
        #[arg(long, value_delimiter = ',', value_parser = crate::cmd::width::parse_length)]
        bin_width: Vec<crate::cmd::width::Length>,
        /// Depths below the ice wall that count as channel, comma-separated (default: 1d).
        #[arg(long, value_delimiter = ',', value_parser = crate::cmd::width::parse_length)]
        depth_threshold: Vec<crate::cmd::width::Length>,
        /// Report the extent, not W = 2 × extent (for a domain that is not half a
        /// symmetric channel).
        #[arg(long)]
        no_mirror: bool,
        /// Also write the table as CSV (every digit).
        #[arg(long)]
        csv: Option<PathBuf>,
    },
    /// Measure particle-steps per second and memory per grain on a dense packing.
    Bench {
        /// Number of grains (default: the paper's 58,000).
        #[arg(long, default_value_t = 58_000)]
        grains: usize,
        /// Steps timed per repetition.
        #[arg(long, default_value_t = 200)]
        steps: u64,
        /// Repetitions (the median is reported).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Thread counts to measure.
        #[arg(long, value_delimiter = ',', default_values_t = vec![1, 2])]
        threads: Vec<usize>,
        /// Time a scenario's grain scene instead of the synthetic lattice, e.g. the
        /// paper's 58,000-grain packing `scenarios/prep/dry-channel-paper-relax.ron`
        /// (its preparation runs once and is cached).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Pair-loop version: scalar, avx2 or avx512 (default: the fastest of those this CPU has, timed at the first step).
        #[arg(long, value_parser = parse_vector_path)]
        vector_path: Option<esker_core::kernel::pairs::VectorPath>,
        /// Time the two-pass reference step (all pairs, then all grains) instead of the
        /// fused one.
        #[arg(long)]
        two_pass: bool,
        /// Run every step on the whole Verlet list (the reference) instead of the pairs
        /// that may touch (the same bits).
        #[arg(long)]
        all_pairs: bool,
        /// With --scenario: repeat the scene's grains this many times along its periodic
        /// axis (the box grows with them), to time a bigger box of the same bed: the
        /// paper's 57,618-grain bed ×9 is 518,562 grains, ×35 2,016,630.
        #[arg(long, default_value_t = 1)]
        replicate: usize,
        /// With --scenario: keep only the grains wholly within this length (m) of the
        /// box's low x face and move the x+ wall (and the box) in to it, to time a smaller
        /// box of the same bed.
        #[arg(long)]
        crop_x: Option<f64>,
    },
}

/// `esker plot`'s arguments.
#[derive(clap::Args, Debug)]
pub struct PlotArgs {
    /// The run's output folder (`esker run --out`).
    pub run: PathBuf,
    /// Observables to draw, e.g. channel_width mean_displacement (with --profile:
    /// profiles.csv columns, e.g. P_c S S_max Q_s).
    #[arg(required = true)]
    pub observables: Vec<String>,
    /// Folder for the figures (default: the run folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Another run folder whose curves are drawn on the same axes (repeatable), e.g. the
    /// continuum run with the sweep's own closure beside the one with the paper's a, b.
    #[arg(long = "compare", value_name = "RUN_DIR")]
    pub compare: Vec<PathBuf>,
    /// Legend label of each run, in order (RUN, then each --compare; repeatable;
    /// default: the scenario's name, or the folder's when two runs share it).
    #[arg(long = "label")]
    pub labels: Vec<String>,
    /// Draw profiles.csv columns against the distance along the channel s [m] (the
    /// continuum model's profiles) instead of observables against time.
    #[arg(long)]
    pub profile: bool,
    /// With --profile: the profile time, s (the written profile nearest to it; default:
    /// the last).
    #[arg(long, requires = "profile")]
    pub time: Option<f64>,
    /// All the observables in one figure (OUT/NAME1+NAME2.png) instead of one figure each.
    #[arg(long)]
    pub together: bool,
    /// A logarithmic y axis, e.g. for S and S_max [m²] (Fig 12); values ≤ 0 are left out.
    #[arg(long)]
    pub log_y: bool,
}

impl PlotArgs {
    /// The options of `cmd::plot::plot`.
    pub fn options(&self) -> crate::cmd::plot::PlotOptions<'_> {
        crate::cmd::plot::PlotOptions {
            run: &self.run,
            observables: &self.observables,
            out: self.out.as_deref(),
            compare: &self.compare,
            labels: &self.labels,
            profile: self.profile,
            time: self.time,
            together: self.together,
            log_y: self.log_y,
        }
    }
}

/// `esker render`'s arguments.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Run folders (`esker run --out`) or sweep folders (`esker sweep --out`, one panel
    /// per run), their panels in the order given (e.g. two wet runs, Fig 10).
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Frame numbers K (`snapshots/grains_K.vtu`), comma-separated, one row of panels
    /// each (default: each run's last frame).
    #[arg(long, value_delimiter = ',', conflicts_with = "time")]
    pub frame: Vec<usize>,
    /// Times in s, comma-separated: each run's frame nearest to each time (from
    /// series.pvd), one row of panels each, e.g. `--time 0.5,1,1.5` (Fig 11).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub time: Vec<f64>,
    /// Point field of the frame that colours the grains (a vector field: its length),
    /// e.g. vertical_displacement [m] (Fig 6), contact_pressure [Pa] (Fig 9),
    /// displacement [m] (Fig 11).
    #[arg(long, default_value = "vertical_displacement")]
    pub field: String,
    /// A vector field of the frame drawn as arrows from the grains' centres (its x and z
    /// components; a 3-component field or the scalars NAME_x and NAME_z), e.g.
    /// fluid_force [N] (Eq 12, Fig 10). Only the grains one sees get one (not those
    /// behind nearer grains), and none where the x-z vector is zero.
    #[arg(long)]
    pub arrows: Option<String>,
    /// Arrow length in metres of the figure per unit of the arrows' field (m/N for
    /// fluid_force; default: the 95th percentile of the lengths is drawn one mean grain
    /// diameter long). The same scale on every panel; the legend arrow shows it.
    #[arg(long, requires = "arrows", allow_hyphen_values = true)]
    pub arrow_scale: Option<f64>,
    /// A cell field of the run's fluid grid (`snapshots/fluid_K.vti`, averaged along y)
    /// drawn under the grains, e.g. fluid_pressure [Pa] (Fig 10); the grains are then
    /// outlines and the colour bar is this field's (--field is not drawn).
    #[arg(long)]
    pub background: Option<String>,
    /// Panels per row (default: one per run when several frames or times are asked,
    /// else 1, panels stacked).
    #[arg(long)]
    pub columns: Option<usize>,
    /// The PNG file (default: DIR/section_FIELD.png in the first DIR;
    /// DIR/section_BACKGROUND_ARROWS.png with --background and --arrows).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Image width in pixels (the height follows from the scene, equal scales).
    #[arg(long, default_value_t = 1400)]
    pub width: u32,
    /// Values at the ends of the colour map, `LO,HI`, in the field's unit (Pa for a
    /// pressure, also when the bar is labelled in kPa, as it is from 10 kPa up; default:
    /// the smallest and largest over all panels).
    #[arg(long, value_parser = crate::cmd::render::parse_range, allow_hyphen_values = true)]
    pub range: Option<(f64, f64)>,
    /// A title for each run's panels, in the order the runs are drawn (repeatable; e.g.
    /// `--label "N = 2.5 kPa" --label "N = 20 kPa"` for two run folders); default: the
    /// scenario's name, or `N = 2.5 kPa` from a sweep folder's table.
    #[arg(long = "label", value_name = "TEXT")]
    pub labels: Vec<String>,
}

impl RenderArgs {
    /// The options of `cmd::render::render`.
    pub fn options(&self) -> crate::cmd::render::RenderOptions<'_> {
        crate::cmd::render::RenderOptions {
            dirs: &self.dirs,
            frames: &self.frame,
            times: &self.time,
            field: &self.field,
            arrows: self.arrows.as_deref(),
            arrow_scale: self.arrow_scale,
            background: self.background.as_deref(),
            columns: self.columns,
            out: self.out.as_deref(),
            width: self.width,
            range: self.range,
            labels: &self.labels,
        }
    }
}

pub fn parse_vector_path(s: &str) -> Result<esker_core::kernel::pairs::VectorPath, String> {
    esker_core::kernel::pairs::VectorPath::from_name(s).ok_or_else(|| format!("unknown vector path `{s}` (scalar, avx2, avx512)"))
}

#[derive(Subcommand, Debug)]
pub enum StudyCommand {
    /// Run a scenario at a ladder of settings per accuracy knob; write the error of each
    /// quantity against the most accurate setting and the cost (DIR/accuracy.csv,
    /// DIR/accuracy.md, DIR/pareto_*.png).
    Accuracy {
        /// The study file (.study.ron).
        study: PathBuf,
        /// Output folder (default: runs/<study name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Runs at a time (default: one per core).
        #[arg(long)]
        jobs: Option<usize>,
        /// Do not run anything: build the tables and figures from DIR/runs.
        #[arg(long)]
        merge: bool,
    },
}

