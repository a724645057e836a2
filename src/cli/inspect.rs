//! `smal inspect MODEL`: what a model holds and which agents smal derives from it.

use crate::agents::{Partition, PartitionSource, Sidecar};
use crate::models::Source;
use crate::mujoco::{Model, ObjType};
use anyhow::Context;
use std::fmt::Write;

/// Arguments of `smal inspect`.
#[derive(Debug, clap::Args)]
pub struct InspectArgs {
    /// a model file (MJCF or URDF), or a bundled name such as `ant`
    pub model: String,
}

/// Loads the model and its partition and prints the report.
pub fn run(args: &InspectArgs) -> anyhow::Result<()> {
    let source = Source::resolve(&args.model)?;
    let model = source.load()?;
    let sidecar = match source.sidecar()? {
        Some((path, text)) => Some((Sidecar::parse(&path, &text)?, path)),
        None => None,
    };
    let partition = Partition::for_model(&model, sidecar.as_ref().map(|(s, p)| (s, p.as_path())))
        .with_context(|| format!("cannot derive agents of {}", source.display()))?;
    super::outln!("{}", report(&source, &model, &partition).trim_end());
    Ok(())
}

/// The text `smal inspect` prints.
pub fn report(source: &Source, model: &Model, partition: &Partition) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "model     {} ({})", source.display(), model.model_name());
    let _ = writeln!(
        s,
        "physics   timestep {} s, integrator {}, gravity {:?}",
        model.timestep(),
        model.integrator().label(),
        model.gravity()
    );
    let _ = writeln!(
        s,
        "sizes     nq {}, nv {}, nu {}, nbody {}, njnt {}, ngeom {}; nstack {}, njmax {}, nconmax {}",
        model.nq(),
        model.nv(),
        model.nu(),
        model.nbody(),
        model.njnt(),
        model.ngeom(),
        model.nstack(),
        model.njmax(),
        model.nconmax()
    );
    for w in model.warnings() {
        let _ = writeln!(s, "warning   {w}");
    }

    // bodies
    let _ = writeln!(s, "\nbodies ({})", model.nbody());
    let _ = writeln!(
        s,
        "  {:>3}  {:<20} {:<20} {:>9}",
        "id", "name", "parent", "mass kg"
    );
    for b in 0..model.nbody() {
        let parent = if b == 0 {
            "-".to_string()
        } else {
            model.label(ObjType::Body, model.body_parentid()[b] as usize)
        };
        let _ = writeln!(
            s,
            "  {:>3}  {:<20} {:<20} {:>9.4}",
            b,
            model.label(ObjType::Body, b),
            parent,
            model.body_mass()[b]
        );
    }

    // joints
    let _ = writeln!(s, "\njoints ({})", model.njnt());
    let _ = writeln!(
        s,
        "  {:>3}  {:<12} {:<6} {:<20} {:>5} {:>5}  range",
        "id", "name", "type", "body", "qpos", "dof"
    );
    for j in 0..model.njnt() {
        let t = model.jnt_type(j);
        let range = if model.jnt_limited()[j] != 0 {
            let r = &model.jnt_range()[2 * j..2 * j + 2];
            if t == crate::mujoco::JointType::Hinge {
                format!("[{:.1}, {:.1}] deg", r[0].to_degrees(), r[1].to_degrees())
            } else {
                format!("[{}, {}]", r[0], r[1])
            }
        } else {
            "unlimited".into()
        };
        let _ = writeln!(
            s,
            "  {:>3}  {:<12} {:<6} {:<20} {:>5} {:>5}  {}",
            j,
            model.label(ObjType::Joint, j),
            t.label(),
            model.label(ObjType::Body, model.jnt_bodyid()[j] as usize),
            model.jnt_qposadr()[j],
            model.jnt_dofadr()[j],
            range
        );
    }

    // actuators
    let _ = writeln!(s, "\nactuators ({})", model.nu());
    let _ = writeln!(
        s,
        "  {:>3}  {:<14} {:<12} {:>7}  ctrlrange",
        "id", "name", "joint", "gear"
    );
    for a in 0..model.nu() {
        let trn = model.actuator_trnid()[2 * a];
        let joint = if model.actuator_trntype()[a] <= 1 && trn >= 0 {
            model.label(ObjType::Joint, trn as usize)
        } else {
            "-".into()
        };
        let range = if model.actuator_ctrllimited()[a] != 0 {
            let r = &model.actuator_ctrlrange()[2 * a..2 * a + 2];
            format!("[{}, {}]", r[0], r[1])
        } else {
            "unlimited".into()
        };
        let _ = writeln!(
            s,
            "  {:>3}  {:<14} {:<12} {:>7}  {}",
            a,
            model.label(ObjType::Actuator, a),
            joint,
            model.actuator_gear()[6 * a],
            range
        );
    }

    // agents
    let how = match &partition.source {
        PartitionSource::Derived => format!(
            "derived: one per child subtree of root body {:?}",
            model.label(ObjType::Body, partition.root)
        ),
        PartitionSource::Sidecar(p) => format!("from {}", p.display()),
    };
    let _ = writeln!(s, "\nagents ({}, {how})", partition.agents.len());
    for (i, agent) in partition.agents.iter().enumerate() {
        let acts: Vec<String> = agent
            .actuators
            .iter()
            .map(|&a| {
                let j = model.actuator_trnid()[2 * a] as usize;
                format!(
                    "{} -> {}",
                    model.label(ObjType::Actuator, a),
                    model.label(ObjType::Joint, j)
                )
            })
            .collect();
        let bodies: Vec<String> = agent
            .bodies
            .iter()
            .map(|&b| model.label(ObjType::Body, b))
            .collect();
        let _ = writeln!(
            s,
            "  {i}  {:<18} {} actuators [{}]; bodies [{}]",
            agent.name,
            agent.actuators.len(),
            acts.join(", "),
            bodies.join(", ")
        );
    }
    s
}
