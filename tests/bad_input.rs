//! Bad input gives one clear error naming the file and carrying MuJoCo's own message: never a
//! panic, an abort, a hang or a MUJOCO_LOG.TXT. One test per case.

mod common;

use common::write;
use smal::agents::{AgentsError, Partition, Sidecar};
use smal::mujoco::{Data, MjError, Model};

fn load_err(path: &std::path::Path) -> (std::path::PathBuf, String) {
    match Model::load(path) {
        Err(MjError::Load { path, message }) => (path, message),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("{} loaded", path.display()),
    }
}

#[test]
fn missing_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nope.xml");
    let (p, msg) = load_err(&path);
    assert_eq!(p, path);
    assert!(
        msg.contains("FILE_NOT_FOUND") || msg.contains("not found"),
        "{msg}"
    );
    let shown = Model::load(&path).unwrap_err().to_string();
    assert!(shown.contains("nope.xml"), "{shown}");
}

#[test]
fn malformed_xml() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(
        dir.path(),
        "bad.xml",
        "<mujoco><worldbody><body></worldbody></mujoco>",
    );
    let (_, msg) = load_err(&path);
    assert!(msg.contains("XML"), "{msg}");
}

#[test]
fn schema_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "schema.xml", "<mujoco><bogus/></mujoco>");
    let (_, msg) = load_err(&path);
    assert!(
        msg.contains("Schema violation") && msg.contains("bogus"),
        "{msg}"
    );
}

#[test]
fn urdf_whose_mesh_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("meshes")).unwrap();
    let path = write(
        dir.path(),
        "robot.urdf",
        r#"<robot name="r">
             <mujoco><compiler meshdir="meshes" discardvisual="false"/></mujoco>
             <link name="base">
               <collision><geometry><mesh filename="package://r/meshes/foot.stl"/></geometry></collision>
             </link>
           </robot>"#,
    );
    let (p, msg) = load_err(&path);
    assert_eq!(p, path);
    assert!(msg.contains("foot.stl"), "{msg}");
}

#[test]
fn urdf_loads_with_its_link_tree_but_has_no_actuators() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(
        dir.path(),
        "arm.urdf",
        r#"<robot name="arm">
             <link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
               <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
             <link name="upper"><inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
               <collision><geometry><cylinder radius="0.02" length="0.3"/></geometry></collision></link>
             <joint name="shoulder" type="revolute">
               <parent link="base"/><child link="upper"/><axis xyz="0 1 0"/>
               <limit lower="-1.5" upper="1.5" effort="12" velocity="3"/>
             </joint>
           </robot>"#,
    );
    let m = Model::load(&path).unwrap();
    let info = m.urdf().expect("urdf metadata");
    assert_eq!(info.links, ["base", "upper"]);
    assert_eq!(info.joints[0].name, "shoulder");
    assert_eq!(info.joints[0].effort, 12.0);
    assert_eq!(info.joints[0].limit, [-1.5, 1.5]);
    assert_eq!(info.parents(), [None, Some("base".to_string())]);
    assert_eq!(m.nu(), 0);
    match Partition::derive(&m) {
        Err(e @ AgentsError::NoActuators { .. }) => {
            let s = e.to_string();
            assert!(s.contains("arm.urdf") && s.contains("<actuator>"), "{s}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn model_with_no_actuators() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(
        dir.path(),
        "passive.xml",
        r#"<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>"#,
    );
    let m = Model::load(&path).unwrap();
    let e = Partition::derive(&m).unwrap_err();
    assert!(matches!(e, AgentsError::NoActuators { .. }));
    assert!(e.to_string().contains("passive.xml"), "{e}");
}

#[test]
fn partition_naming_an_unknown_joint() {
    let m = Model::load(common::ant_path()).unwrap();
    let side = std::path::Path::new("ant.agents.toml");
    let s = Sidecar::parse(
        side,
        "[[agent]]\nname = \"a\"\njoints = [\"hip_1\", \"knee_9\"]\n",
    )
    .unwrap();
    match Partition::from_sidecar(&m, &s, side) {
        Err(e @ AgentsError::UnknownJoint { .. }) => {
            let t = e.to_string();
            assert!(t.contains("knee_9") && t.contains("ant.agents.toml"), "{t}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn partition_putting_one_actuator_in_two_agents() {
    let m = Model::load(common::ant_path()).unwrap();
    let side = std::path::Path::new("ant.agents.toml");
    let text = "[[agent]]\nname = \"a\"\njoints = [\"hip_1\", \"ankle_1\"]\n\
                [[agent]]\nname = \"b\"\njoints = [\"ankle_1\", \"hip_2\"]\n";
    let s = Sidecar::parse(side, text).unwrap();
    match Partition::from_sidecar(&m, &s, side) {
        Err(AgentsError::DuplicateActuator { first, second, .. }) => {
            assert_eq!((first.as_str(), second.as_str()), ("a", "b"));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn sidecar_with_an_unknown_key() {
    let side = std::path::Path::new("robot.agents.toml");
    let e = Sidecar::parse(side, "frame_skp = 4\n").unwrap_err();
    let t = e.to_string();
    assert!(
        t.contains("frame_skp") && t.contains("robot.agents.toml"),
        "{t}"
    );
    let e = Sidecar::parse(side, "frame_skip = \"five\"\n").unwrap_err();
    assert!(e.to_string().contains("frame_skip"), "{e}");
}

#[test]
fn explicit_partition_is_used() {
    let m = Model::load(common::ant_path()).unwrap();
    let side = std::path::Path::new("ant.agents.toml");
    let text = "[[agent]]\nname = \"front\"\njoints = [\"hip_1\", \"ankle_1\", \"hip_2\", \"ankle_2\"]\n\
                [[agent]]\nname = \"back\"\njoints = [\"hip_3\", \"ankle_3\", \"hip_4\", \"ankle_4\"]\n";
    let s = Sidecar::parse(side, text).unwrap();
    let p = Partition::for_model(&m, Some((&s, side))).unwrap();
    assert_eq!(p.agents.len(), 2);
    assert_eq!(p.agents[0].actuators, [2, 3, 4, 5]);
    assert_eq!(p.agents[1].actuators, [6, 7, 0, 1]);
}

const TINY_STACK: &str = r#"<mujoco>
  <size nstack="200"/>
  <worldbody>
    <geom type="plane" size="5 5 0.1"/>
    <body pos="0 0 0.5"><freejoint/><geom type="box" size="0.1 0.1 0.1"/>
      <body pos="0.2 0 0"><joint name="j" type="hinge"/><geom type="capsule" size="0.05" fromto="0 0 0 0.3 0 0"/></body>
    </body>
  </worldbody>
  <actuator><motor joint="j"/></actuator>
</mujoco>"#;

#[test]
fn tiny_nstack_gives_an_error_and_a_usable_reset_data() {
    let m = Model::from_xml_str("tiny.xml", TINY_STACK).unwrap();
    let mut d = Data::new(&m).unwrap();
    // the box falls freely (fine) until it touches the floor: contacts overflow the stack
    let e = (0..2000)
        .find_map(|_| d.step(1).err())
        .expect("an engine error");
    match &e {
        MjError::Engine { call, message } => {
            assert_eq!(*call, "mj_step");
            assert!(message.to_lowercase().contains("stack"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    // the data was reset and stays usable
    assert_eq!(d.time(), 0.0);
    assert_eq!(d.qpos(), m.qpos0());
    assert!(d.qvel().iter().all(|&v| v == 0.0));
    assert!(
        (0..2000).any(|_| d.step(1).is_err()),
        "still too small, and still an error, not an exit"
    );
    // a model with room steps fine in the same process
    let ok = Model::load(common::ant_path()).unwrap();
    let mut d2 = Data::new(&ok).unwrap();
    d2.step(10).unwrap();
}

#[test]
fn an_engine_error_on_one_thread_leaves_the_other_stepping() {
    let tiny = Model::from_xml_str("tiny.xml", TINY_STACK).unwrap();
    let ant = Model::load(common::ant_path()).unwrap();
    std::thread::scope(|s| {
        let a = s.spawn(|| {
            let mut d = Data::new(&tiny).unwrap();
            (0..2000).filter(|_| d.step(1).is_err()).count()
        });
        let b = s.spawn(|| {
            let mut d = Data::new(&ant).unwrap();
            (0..500).all(|_| d.step(1).is_ok())
        });
        assert!(a.join().unwrap() > 0);
        assert!(b.join().unwrap());
    });
}

#[test]
fn wrong_ctrl_length_and_non_finite_ctrl_are_rejected_before_c() {
    let m = Model::load(common::ant_path()).unwrap();
    let mut d = Data::new(&m).unwrap();
    assert!(matches!(
        d.set_ctrl(&[0.0; 3]),
        Err(MjError::Length {
            expected: 8,
            got: 3,
            ..
        })
    ));
    let mut c = [0.0; 8];
    c[5] = f64::NAN;
    assert!(matches!(
        d.set_ctrl(&c),
        Err(MjError::NonFinite { index: 5, .. })
    ));
}

#[test]
fn nan_state_is_counted_as_a_warning() {
    let m = Model::load(common::ant_path()).unwrap();
    let mut d = Data::new(&m).unwrap();
    let before = d.warnings();
    d.qvel_mut()[3] = f64::NAN;
    d.step(1).unwrap();
    assert!(d.warnings().blew_up_since(&before), "{:?}", d.warnings());
    assert!(d.qpos().iter().all(|v| v.is_finite()));
}
