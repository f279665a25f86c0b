//! `esker`: run, validate, test and benchmark esker scenarios from a terminal.
//!
//! See `esker --help` and the README for the commands. This file only dispatches: the
//! flags are described in [`cli`], each subcommand lives in its own `cmd/*.rs` file
//! (`bench`, `export` and the terminal UI in theirs), and what reads run folders back
//! (tables, fits, sweeps, studies) is the `esker-analysis` library.

mod bench;
mod cli;
mod cmd;
mod export;
mod figures;
mod progress;
mod signals;
mod tui;

use anyhow::Result;
use clap::Parser;

use cli::{Cli, Command, StudyCommand};

/// The scenario helpers under their former path, for `bench.rs` (`crate::headless::load`).
mod headless {
    pub use crate::cmd::load;
}

fn main() {
    restore_default_sigpipe();
    let cli = Cli::parse();
    signals::install_signal_handlers();
    let result = match cli.command {
        Some(Command::Run { scenario, out, threads, overrides, quiet, resume, force }) => {
            cmd::run::run_with(&scenario, out, threads, &overrides, quiet, resume, force)
        }
        Some(Command::Validate { scenarios, overrides }) => cmd::validate::validate(&scenarios, &overrides),
        Some(Command::Plugins { load }) => cmd::plugins::plugins(&load),
        Some(Command::Export { source, format, out }) => export::export(&source, format, &out),
        Some(Command::Width { sources, bin_width, depth_threshold, no_mirror, csv }) => cmd::width::width(&cmd::width::WidthOptions {
            sources: &sources,
            bin_widths: &bin_width,
            depth_thresholds: &depth_threshold,
            mirror: !no_mirror,
            csv: csv.as_deref(),
        }),
        Some(Command::Plot(args)) => cmd::plot::plot(&args.options()),
        Some(Command::Render(args)) => cmd::render::render(&args.options()),
        Some(Command::Prepare { scenario, ship, adopt, threads }) => cmd::prepare::prepare(&scenario, ship, adopt.as_deref(), threads),
        Some(Command::Test { paths, threads, out }) => cmd::test::test(&paths, threads, out),
        Some(Command::Sweep { sweep, out, jobs, shard, merge, resume, partial }) => {
            cmd::sweep::sweep(&sweep, out, jobs, shard, merge, resume, partial)
        }
        Some(Command::Study { study: StudyCommand::Accuracy { study, out, jobs, merge } }) => {
            cmd::study::accuracy(&study, out, jobs, merge)
        }
        Some(Command::Bench { grains, steps, repeats, threads, scenario, vector_path, two_pass, all_pairs, replicate, crop_x }) => {
            let mode = if two_pass { esker_core::kernel::step::StepMode::TwoPass } else { esker_core::kernel::step::StepMode::Fused };
            bench::bench(bench::BenchOptions { grains, steps, repeats, threads: &threads, scenario, vector_path, mode, all_pairs, resize: bench::Resize { replicate, crop_x } })
        }
        Some(Command::Tui { scenario, out, threads, overrides }) => {
            tui::run(tui::TuiOptions { target: scenario, out, threads, overrides })
        }
        None => tui::run(tui::TuiOptions::default()),
    };
    match result {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::exit(2);
        }
    }
}

/// Rust ignores SIGPIPE, so a write to a closed pipe (`esker plugins | head`) fails and
/// `println!` panics ("failed printing to stdout: Broken pipe"). With the default
/// disposition back the process ends quietly at that write, as a Unix filter does.
fn restore_default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: setting SIGPIPE's disposition to the default, before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Returns `Result<i32>` so commands can report a failing-but-handled exit code.
pub type CmdResult = Result<i32>;
