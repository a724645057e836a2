//! Every file in `models/` loads, from disk and from the bundled copy; the ant's agents are the
//! four legs, mapped through the actuators' joints.

mod common;

use smal::agents::Partition;
use smal::models::{bundled_models, Source};
use smal::mujoco::{Integrator, Model, ObjType};

#[test]
fn every_model_file_loads_from_disk_and_bundled() {
    let names = bundled_models();
    assert!(names.contains(&"ant.xml"), "bundled: {names:?}");
    for name in names {
        let disk = Model::load(common::root().join("models").join(name))
            .unwrap_or_else(|e| panic!("{name} from disk: {e}"));
        let bundled = Source::Bundled(name)
            .load()
            .unwrap_or_else(|e| panic!("{name} bundled: {e}"));
        assert_eq!(
            (disk.nq(), disk.nv(), disk.nu()),
            (bundled.nq(), bundled.nv(), bundled.nu())
        );
        assert!(disk.warnings().is_empty(), "{name}: {:?}", disk.warnings());
        // every model builds its agents
        Partition::derive(&disk).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

#[test]
fn every_file_on_disk_is_bundled() {
    let mut on_disk: Vec<String> = std::fs::read_dir(common::root().join("models"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    on_disk.sort();
    let bundled: Vec<String> = smal::models::BUNDLED
        .iter()
        .map(|(n, _)| n.to_string())
        .collect();
    assert_eq!(on_disk, bundled);
}

#[test]
fn ant_is_gymnasiums() {
    let m = Model::load(common::ant_path()).unwrap();
    assert_eq!((m.nq(), m.nv(), m.nu(), m.nbody()), (15, 14, 8, 14));
    assert_eq!(m.timestep(), 0.01);
    assert_eq!(m.integrator(), Integrator::Rk4);
    for a in 0..m.nu() {
        assert_eq!(m.actuator_gear()[6 * a], 150.0);
        assert_eq!(&m.actuator_ctrlrange()[2 * a..2 * a + 2], &[-1.0, 1.0]);
    }
    let total: f64 = m.body_mass().iter().sum();
    assert!((total - 0.9109).abs() < 1e-3, "mass {total}");
    // one mjData costs about 1 MB (800 kB stack + about 0.5 MB of arrays), not the default 13.5 MB
    let bytes = m.nstack() * 8 + m.nbuffer();
    assert!(bytes < 1_500_000, "mjData of {bytes} bytes");
}

#[test]
fn ant_has_four_legs_of_hip_and_ankle() {
    let m = Model::load(common::ant_path()).unwrap();
    let p = Partition::derive(&m).unwrap();
    assert_eq!(m.label(ObjType::Body, p.root), "torso");
    let names: Vec<&str> = p.agents.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "front_left_leg",
            "front_right_leg",
            "back_leg",
            "right_back_leg"
        ]
    );
    for (k, agent) in p.agents.iter().enumerate() {
        let joints: Vec<String> = agent
            .actuators
            .iter()
            .map(|&a| m.label(ObjType::Joint, m.actuator_trnid()[2 * a] as usize))
            .collect();
        assert_eq!(
            joints,
            [format!("hip_{}", k + 1), format!("ankle_{}", k + 1)]
        );
        assert_eq!(agent.bodies.len(), 3);
    }
    // the file lists the fourth leg's motors first: the mapping went through trnid
    assert_eq!(p.agents[3].actuators, [0, 1]);
    assert_eq!(p.agents[0].actuators, [2, 3]);
}

#[test]
fn a_path_on_disk_wins_over_the_bundled_copy() {
    let dir = tempfile::tempdir().unwrap();
    let path = common::write(
        dir.path(),
        "ant.xml",
        r#"<mujoco><worldbody><body><joint name="j" type="hinge"/><geom size="0.1"/></body></worldbody>
           <actuator><motor joint="j"/></actuator></mujoco>"#,
    );
    let src = Source::resolve(path.to_str().unwrap()).unwrap();
    assert_eq!(src, Source::File(path.clone()));
    assert_eq!(src.load().unwrap().nu(), 1);
    assert_eq!(Source::resolve("ant").unwrap(), Source::Bundled("ant.xml"));
    assert_eq!(
        Source::resolve("models/ant.xml")
            .unwrap()
            .load()
            .unwrap()
            .nu(),
        8
    );
}

#[test]
fn models_load_from_memory_through_the_vfs() {
    let xml = std::fs::read_to_string(common::ant_path()).unwrap();
    let m = Model::from_xml_str("ant_copy.xml", &xml).unwrap();
    assert_eq!(m.nu(), 8);
    let c = m.try_clone().unwrap();
    assert_eq!(c.nq(), 15);
}

#[test]
fn names_and_ids_are_checked() {
    let m = Model::load(common::ant_path()).unwrap();
    assert_eq!(m.id(ObjType::Joint, "hip_3").unwrap(), 5);
    assert!(m.id(ObjType::Joint, "hip_9").is_err());
    assert!(m.name(ObjType::Body, 99).is_err());
    assert_eq!(m.name(ObjType::Body, 4).unwrap(), None);
}
