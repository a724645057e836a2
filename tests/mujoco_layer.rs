//! The safe layer's accessors and checks: thread-safety markers, rays, contact forces, keyframes,
//! copies between models.

mod common;

use smal::mujoco::{Data, MjError, Model, ObjType};
use std::sync::Arc;

fn assert_send_sync<T: Send + Sync>() {}
fn assert_send<T: Send>() {}

#[test]
fn model_is_send_and_sync_data_is_send() {
    assert_send_sync::<Model>();
    assert_send::<Data<Arc<Model>>>();
    assert_send::<Data<&'static Model>>();
}

#[test]
fn a_ray_straight_down_hits_the_torso_then_the_floor() {
    let m = Model::load(common::ant_path()).unwrap();
    let mut d = Data::new(&m).unwrap();
    d.forward().unwrap();
    let torso = m.id(ObjType::Body, "torso").unwrap();
    let torso_geom = m.id(ObjType::Geom, "torso_geom").unwrap();
    let floor = m.id(ObjType::Geom, "floor").unwrap();
    // from 2 m above the origin: the torso sphere (radius 0.25 at z 0.75) is 1 m away
    let (dist, geom) = d
        .ray([0.0, 0.0, 2.0], [0.0, 0.0, -1.0], None, true)
        .unwrap();
    assert_eq!(geom, torso_geom);
    assert!((dist - 1.0).abs() < 1e-9, "{dist}");
    // excluding the torso body, the ray hits the legs' capsules, which start at its centre
    let (_, geom) = d
        .ray([0.0, 0.0, 2.0], [0.0, 0.0, -1.0], Some(torso), true)
        .unwrap();
    assert_ne!(geom, torso_geom);
    assert_eq!(m.geom_bodyid()[geom], 2);
    // away from the ant, the ray reaches the floor (a static geom); |vec| scales the distance
    let (dist, geom) = d
        .ray([3.0, 3.0, 2.0], [0.0, 0.0, -2.0], None, true)
        .unwrap();
    assert_eq!(geom, floor);
    assert!((dist - 1.0).abs() < 1e-9, "{dist}");
    // without static geoms nothing is left to hit
    assert!(d
        .ray([3.0, 3.0, 2.0], [0.0, 0.0, -1.0], None, false)
        .is_none());
}

#[test]
fn contacts_and_external_forces_appear_once_the_ant_lands() {
    let m = Model::load(common::ant_path()).unwrap();
    let mut d = Data::new(&m).unwrap();
    d.step(100).unwrap();
    assert!(d.ncon() > 0);
    let floor = m.id(ObjType::Geom, "floor").unwrap();
    let contacts = d.contacts();
    assert_eq!(contacts.len(), d.ncon());
    assert!(contacts
        .iter()
        .all(|c| c.geom1 == floor || c.geom2 == floor));
    let f = d.contact_force(0).unwrap();
    assert!(f[0] > 0.0, "normal force {f:?}");
    assert!(d.contact_force(d.ncon()).is_err());
    // cfrc_ext is filled only by rne_post_constraint
    assert!(d.cfrc_ext().iter().all(|&v| v == 0.0));
    d.rne_post_constraint().unwrap();
    assert!(d.cfrc_ext().iter().any(|&v| v != 0.0));
}

#[test]
fn keyframes_are_range_checked() {
    let xml = r#"<mujoco><worldbody><body><joint name="j" type="slide"/><geom size="0.1"/></body></worldbody>
        <keyframe><key name="up" qpos="0.5"/></keyframe></mujoco>"#;
    let m = Model::from_xml_str("key.xml", xml).unwrap();
    let mut d = Data::new(&m).unwrap();
    d.reset_keyframe(0).unwrap();
    assert_eq!(d.qpos(), &[0.5]);
    assert!(matches!(
        d.reset_keyframe(1),
        Err(MjError::BadId {
            kind: "keyframe",
            ..
        })
    ));
    assert_eq!(m.id(ObjType::Key, "up").unwrap(), 0);
}

#[test]
fn copying_between_models_is_refused() {
    let a = Model::load(common::ant_path()).unwrap();
    let b = a.try_clone().unwrap();
    let mut da = Data::new(&a).unwrap();
    let db = Data::new(&b).unwrap();
    assert!(da.copy_from(&db).is_err());
}

#[test]
fn compiler_warnings_are_kept_not_printed() {
    // a body with mass but no inertia source compiles with a warning in some versions; a model
    // that compiles cleanly must report none
    let m = Model::load(common::ant_path()).unwrap();
    assert!(m.warnings().is_empty());
    assert_eq!(m.model_name(), "ant");
}
