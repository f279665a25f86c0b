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
        /// or `--set stages[1].duration=2.0` (repeatable).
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
    /// one per observable: OUT/NAME.png (OUT: the run folder).
    Plot {
        /// The run's output folder (`esker run --out`).
        run: PathBuf,
        /// Observables to draw, e.g. channel_width mean_displacement.
        #[arg(required = true)]
        observables: Vec<String>,
        /// Folder for the figures (default: the run folder).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Draw a run's channel cross-section as a PNG (Fig 6): grains as discs of their
    /// radius seen along y (back to front), coloured by a frame field, with a colour bar
    /// and the ice wall. A sweep folder gives one panel per run.
    Render {
        /// A run folder (`esker run --out`) or a sweep folder (`esker sweep --out`).
        dir: PathBuf,
        /// Frame number K (`snapshots/grains_K.vtu`; default: the last).
        #[arg(long)]
        frame: Option<usize>,
        /// Point field of the frame that colours the grains (a vector field: its length).
        #[arg(long, default_value = "vertical_displacement")]
        field: String,
        /// The PNG file (default: DIR/section_FIELD.png).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Image width in pixels (the height follows from the scene, equal scales).
        #[arg(long, default_value_t = 1400)]
        width: u32,
        /// Field values at the ends of the colour map, `LO,HI` (default: the smallest
        /// and largest over all panels).
        #[arg(long, value_parser = crate::cmd::render::parse_range, allow_hyphen_values = true)]
        range: Option<(f64, f64)>,
    },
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

