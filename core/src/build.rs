//! Turns a loaded scenario into a runnable [`Model`]: builds exactly the modules the
//! scene declares and assembles the grain scene (or returns the model module).

use crate::dem::{decode_checkpoint, DemScene, ScheduledBoundary, ScheduledFluid};
use crate::error::ModelError;
use crate::geometry::Domain;
use crate::model::Model;
use crate::packing;
use crate::plugin::{BuildContext, ContactLaw, ModuleInstance, World};
use crate::scenario::{GrainSource, LoadedScenario};

/// Builds the model a scenario describes.
pub fn build_model(loaded: &LoadedScenario) -> Result<Box<dyn Model>, ModelError> {
    let s = &loaded.scenario;
    let ctx = BuildContext {
        scenario_dir: loaded.dir(),
        seed: s.seed,
        stage_names: s.stages.iter().map(|st| st.name.clone()).collect(),
    };
    let mut contact: Option<Box<dyn ContactLaw>> = None;
    let mut boundaries = Vec::new();
    let mut fluids = Vec::new();
    let mut model: Option<Box<dyn Model>> = None;
    for m in &s.modules {
        match m.params.build(&ctx)? {
            ModuleInstance::Contact(c) => {
                if let Some(prev) = &contact {
                    return Err(ModelError::Setup(format!(
                        "two contact laws (`{}` and `{}`); a scene has one",
                        prev.name(),
                        m.plugin
                    )));
                }
                contact = Some(c);
            }
            ModuleInstance::Boundary(b) => boundaries.push(ScheduledBoundary { stages: m.stages.clone(), module: b, active: false }),
            ModuleInstance::Fluid(f) => fluids.push(ScheduledFluid { stages: m.stages.clone(), module: f, active: false }),
            ModuleInstance::Model(md) => {
                if model.is_some() {
                    return Err(ModelError::Setup("two model modules; a scene has one".into()));
                }
                model = Some(md);
            }
        }
    }
    if let Some(md) = model {
        if s.grains.is_some() || contact.is_some() || !boundaries.is_empty() || !fluids.is_empty() {
            return Err(ModelError::Setup(format!(
                "module `{}` is a whole model; it cannot be combined with grains or grain modules",
                md.kind()
            )));
        }
        return Ok(md);
    }
    let Some(source) = &s.grains else {
        return Err(ModelError::Setup("the scene has neither grains nor a model module".into()));
    };
    let grains = match source {
        GrainSource::File(path) => {
            let p = ctx.scenario_dir.join(path);
            let bytes = std::fs::read(&p).map_err(|source| ModelError::Io { path: p.clone(), source })?;
            load_grains(&bytes).map_err(|e| ModelError::Setup(format!("grain file {}: {e}", p.display())))?
        }
        other => packing::generate(other, s.seed)?,
    };
    if grains.is_empty() {
        return Err(ModelError::Setup("the scene has no grains".into()));
    }
    let Some(contact) = contact else {
        return Err(ModelError::Setup(
            "grains need a contact law: add a module such as `(plugin: \"hookean-coulomb\")`".into(),
        ));
    };
    let d = s.domain.as_ref().ok_or_else(|| ModelError::Setup("a scene with grains needs a domain".into()))?;
    let domain = Domain { lo: d.lo, hi: d.hi, periodic: [d.periodic.0, d.periodic.1, d.periodic.2] };
    let world = World { grains, domain, ..Default::default() };
    Ok(Box::new(DemScene::new(world, contact, boundaries, fluids, s.integration.clone())))
}

/// Reads the grains of a DEM checkpoint (`restart.esk`) to start a new scene from them.
/// Velocities are kept; displacements, accelerations and forces are reset.
pub fn load_grains(bytes: &[u8]) -> Result<crate::grains::GrainSet, ModelError> {
    let payload = decode_checkpoint("dem", bytes)?;
    let world: World = crate::dem::world_from_checkpoint(payload)?;
    let mut g = world.grains;
    for v in [&mut g.acceleration, &mut g.prev_acceleration, &mut g.angular_acceleration, &mut g.prev_angular_acceleration, &mut g.force, &mut g.torque, &mut g.displacement] {
        v.iter_mut().for_each(|x| *x = glam::DVec3::ZERO);
    }
    Ok(g)
}
