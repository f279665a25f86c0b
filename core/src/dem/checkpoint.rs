//! The grain scene's checkpoint: what a restart file holds ([`Checkpoint`]) and the
//! container every esker checkpoint shares, `magic | kind-len | kind | hash | payload`
//! ([`encode_checkpoint`], [`decode_checkpoint`]), whose FNV-1a hash finds truncated and
//! corrupt files before postcard reads them. A scene whose grains come and go appends a
//! [`CheckpointExtension`] (its counters) to the payload.

use serde::{Deserialize, Serialize};

use super::walls::WallCandidates;
use super::DemScene;
use crate::error::ModelError;
use crate::kernel::{HotPairs, Vec3s};
use crate::neighbors::NeighborList;
use crate::plugin::World;

/// What a DEM restart file holds (postcard-encoded inside the container).
#[derive(Serialize, Deserialize)]
pub(super) struct Checkpoint {
    /// The view: grains, walls, time, step.
    pub(super) world: World,
    /// The pair list with its springs and reference positions.
    pub(super) neighbors: NeighborList,
    /// Whether the grains have accelerations of a previous step (the jerk).
    pub(super) has_prev_acceleration: bool,
    /// The stage the run is in.
    pub(super) stage_index: usize,
    /// Each boundary module's saved state, in schedule order.
    pub(super) boundary_states: Vec<Vec<u8>>,
    /// Each fluid module's saved state.
    pub(super) fluid_states: Vec<Vec<u8>>,
}

/// A named section after the [`Checkpoint`] in a restart payload: state that only some
/// scenes have (the springs of contacts on walls with friction, `wall-springs`; the
/// counters of a scene whose grains come and go, `grain-counters`), so that
/// a scene without it writes the bytes it wrote before the section existed and older
/// restart files (no sections) still load. Each section's bytes are postcard.
#[derive(Serialize, Deserialize)]
pub(super) struct Extra {
    /// The section's name.
    pub(super) name: String,
    /// Its postcard bytes.
    pub(super) bytes: Vec<u8>,
}

/// The names of the sections this version reads.
pub(super) const EXTRA_WALL_SPRINGS: &str = "wall-springs";
/// The section of [`CheckpointExtension`].
pub(super) const EXTRA_GRAIN_COUNTERS: &str = "grain-counters";

/// Splits a payload into the checkpoint and its sections (none in files from before
/// sections existed); a section this version does not know is refused.
pub(super) fn read_payload(payload: &[u8]) -> Result<(Checkpoint, Vec<Extra>), ModelError> {
    let bad = |e: postcard::Error| ModelError::Checkpoint(e.to_string());
    let (ck, rest): (Checkpoint, &[u8]) = postcard::take_from_bytes(payload).map_err(bad)?;
    let extras: Vec<Extra> = if rest.is_empty() { Vec::new() } else { postcard::from_bytes(rest).map_err(bad)? };
    if let Some(e) = extras.iter().find(|e| e.name != EXTRA_WALL_SPRINGS && e.name != EXTRA_GRAIN_COUNTERS) {
        return Err(ModelError::Checkpoint(format!(
            "the restart file has a section `{}` this version of esker does not know: it was written by a newer one",
            e.name
        )));
    }
    Ok((ck, extras))
}

/// The `grain-counters` section ([`Extra`]) of a scene whose grains come and go (open
/// faces, an inserting module). Scenes without either write no such section, so their
/// restart files keep their bytes.
#[derive(Serialize, Deserialize)]
pub(super) struct CheckpointExtension {
    /// Grains removed through open faces so far.
    pub(super) grains_lost: u64,
    /// The id the next inserted grain gets.
    pub(super) next_id: u32,
}

/// Magic number and format version of checkpoints. postcard is not self-describing:
/// bump the digit whenever a checkpointed struct (World, GrainSet, NeighborList, ...)
/// changes, so old files are refused with a clear message instead of misread.
const CHECKPOINT_MAGIC: &[u8; 8] = b"ESKERCK3";

/// FNV-1a 64-bit hash (checkpoint integrity): the ABI crate's, the one copy esker has.
pub use esker_plugin_abi::fnv1a;

/// Wraps a payload as `magic | kind-len | kind | hash | payload`.
pub fn encode_checkpoint(kind: &str, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(payload.len() + 32);
    out.extend_from_slice(CHECKPOINT_MAGIC);
    out.extend_from_slice(&(kind.len() as u32).to_le_bytes());
    out.extend_from_slice(kind.as_bytes());
    out.extend_from_slice(&fnv1a(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// Checks and strips the wrapper of [`encode_checkpoint`].
pub fn decode_checkpoint<'a>(kind: &str, bytes: &'a [u8]) -> Result<&'a [u8], ModelError> {
    let bad = |m: &str| ModelError::Checkpoint(m.to_string());
    if bytes.len() >= 8 && &bytes[..7] == b"ESKERCK" && &bytes[..8] != CHECKPOINT_MAGIC {
        return Err(bad("written by another version of esker (checkpoint format differs); rerun the scene that wrote it"));
    }
    if bytes.len() < 20 || &bytes[..8] != CHECKPOINT_MAGIC {
        return Err(bad("not an esker checkpoint (bad magic number)"));
    }
    let klen = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes")) as usize;
    if bytes.len() < 12 + klen + 8 {
        return Err(bad("truncated header"));
    }
    let k = std::str::from_utf8(&bytes[12..12 + klen]).map_err(|_| bad("bad model kind"))?;
    if k != kind {
        return Err(ModelError::Checkpoint(format!("checkpoint is of a `{k}` model, this scene is `{kind}`")));
    }
    let hash = u64::from_le_bytes(bytes[12 + klen..20 + klen].try_into().expect("8 bytes"));
    let payload = &bytes[20 + klen..];
    if fnv1a(payload) != hash {
        return Err(bad("checksum mismatch: the file is truncated or corrupt"));
    }
    Ok(payload)
}

/// The world stored in a DEM checkpoint payload.
pub fn world_from_checkpoint(payload: &[u8]) -> Result<World, ModelError> {
    Ok(read_payload(payload)?.0.world)
}

impl DemScene {
    /// The restart file's bytes ([`crate::model::Model::checkpoint`]).
    pub(super) fn write_restart(&self) -> Result<Vec<u8>, ModelError> {
        let ck = Checkpoint {
            world: self.world.clone(),
            neighbors: self.neighbor_list(),
            has_prev_acceleration: self.has_prev_acceleration,
            stage_index: self.stage_index,
            boundary_states: self.boundaries.iter().map(|b| b.module.save_state()).collect(),
            fluid_states: self.fluids.iter().map(|f| f.module.save_state()).collect(),
        };
        let bad = |e: postcard::Error| ModelError::Checkpoint(e.to_string());
        let mut payload = postcard::to_allocvec(&ck).map_err(bad)?;
        let mut extras = Vec::new();
        if !self.wall_friction.springs.is_empty() {
            let bytes = postcard::to_allocvec(&self.wall_friction.springs).map_err(bad)?;
            extras.push(Extra { name: EXTRA_WALL_SPRINGS.into(), bytes });
        }
        if self.grains_vary() {
            let ext = CheckpointExtension { grains_lost: self.grains_lost, next_id: self.next_id };
            let bytes = postcard::to_allocvec(&ext).map_err(bad)?;
            extras.push(Extra { name: EXTRA_GRAIN_COUNTERS.into(), bytes });
        }
        if !extras.is_empty() {
            payload.extend(postcard::to_allocvec(&extras).map_err(bad)?);
        }
        Ok(encode_checkpoint("dem", &payload))
    }

    /// Loads a restart file ([`crate::model::Model::restore`]).
    pub(super) fn read_restart(&mut self, bytes: &[u8]) -> Result<(), ModelError> {
        let payload = decode_checkpoint("dem", bytes)?;
        let (ck, extras) = read_payload(payload)?;
        let mut wall_springs = Vec::new();
        let mut ext: Option<CheckpointExtension> = None;
        for e in &extras {
            if e.name == EXTRA_WALL_SPRINGS {
                wall_springs = postcard::from_bytes(&e.bytes).map_err(|e| ModelError::Checkpoint(e.to_string()))?;
            } else if e.name == EXTRA_GRAIN_COUNTERS {
                ext = Some(
                    postcard::from_bytes(&e.bytes)
                        .map_err(|e| ModelError::Checkpoint(format!("the grain counters after the state: {e}")))?,
                );
            }
        }
        if ck.boundary_states.len() != self.boundaries.len() || ck.fluid_states.len() != self.fluids.len() {
            return Err(ModelError::Checkpoint("the checkpoint was written by a scene with other modules".into()));
        }
        for (b, s) in self.boundaries.iter_mut().zip(&ck.boundary_states) {
            b.module.load_state(s)?;
        }
        for (f, s) in self.fluids.iter_mut().zip(&ck.fluid_states) {
            f.module.load_state(s)?;
        }
        self.world = ck.world;
        let n = self.world.grains.len();
        self.grains_lost = ext.as_ref().map_or(0, |e| e.grains_lost);
        self.next_id = ext.map_or(0, |e| e.next_id).max(super::next_free_id(&self.world.grains));
        // The active pairs belong to the list being replaced.
        self.active = super::active::Active::Full;
        match HotPairs::from_neighbor_list(&ck.neighbors, n) {
            Some((pairs, reference)) => {
                self.pairs = pairs;
                self.load_view();
                self.grains.reference = reference;
            }
            None => {
                // A list that does not fit the grains: build it anew on the next step.
                self.pairs = HotPairs { skin: ck.neighbors.skin, builds: ck.neighbors.builds, ..Default::default() };
                self.load_view();
                self.grains.reference = Vec3s::default();
            }
        }
        self.has_prev_acceleration = ck.has_prev_acceleration;
        self.stage_index = ck.stage_index;
        self.drift = None;
        // Made from the old positions under the same build count: make it again.
        self.wall_candidates = WallCandidates::default();
        self.wall_friction.clear();
        self.wall_friction.springs = wall_springs;
        Ok(())
    }
}
