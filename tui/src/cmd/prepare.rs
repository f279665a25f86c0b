//! `esker prepare PREP.ron [--ship] [--adopt RUN_DIR] [--threads N]`: a preparation's
//! final state, from the cache or run now; shipped as a packing or adopted from a run.

use std::path::Path;
use std::time::Instant;

use anyhow::{anyhow, Context};

use super::{load, pool, registry};
use crate::CmdResult;

/// `esker prepare PREP.ron [--ship]`: the preparation's final state, from the cache or
/// run now (and cached); with `--ship`, also written as a shipped packing next to the
/// scenario (`packings/NAME-KEY.packing`), which a fresh clone reads instead of
/// preparing again. Commit that file to share a long preparation. With `--adopt RUN_DIR`,
/// the final state of a completed `esker run` of the scenario becomes the cache entry.
pub fn prepare(path: &Path, ship: bool, adopt: Option<&Path>, threads: Option<usize>) -> CmdResult {
    let reg = registry();
    // Validate first, with the file and field in the message.
    load(path, &[])?;
    if let Some(run) = adopt {
        let file = esker_core::prepare::adopt_run(path, run, &reg).map_err(|e| anyhow!("cannot adopt {}: {e}", run.display()))?;
        println!("adopted: the final state of {} is {}'s cache entry {}", run.display(), path.display(), file.display());
    }
    let started = Instant::now();
    let world = pool(threads)?
        .install(|| esker_core::assemble::prepared_world(path, &reg))
        .map_err(|e| anyhow!("{}: {e}", path.display()))?;
    println!(
        "prepared: {} grains from {} ({:.1} s; cache {})",
        world.grains.len(),
        path.display(),
        started.elapsed().as_secs_f64(),
        esker_core::prepare::cache_path(path, &reg).map_err(|e| anyhow!("{e}"))?.display()
    );
    if ship {
        let file = esker_core::prepare::packing_path(path, &reg).map_err(|e| anyhow!("{e}"))?;
        let bytes = esker_core::prepare::encode_packing(&world).map_err(|e| anyhow!("{e}"))?;
        let dir = file.parent().expect("packing path has a folder");
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let tmp = file.with_extension("packing.tmp");
        std::fs::write(&tmp, &bytes).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &file).with_context(|| format!("renaming {} to {}", tmp.display(), file.display()))?;
        println!("shipped packing: {} ({:.1} MB)", file.display(), bytes.len() as f64 / 1e6);
    }
    Ok(0)
}

