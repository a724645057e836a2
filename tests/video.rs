//! MuJoCo's own renderer on the headless OSMesa context: a frame of the ant is not blank, and
//! two renders of the same state are byte-identical.

use smal::envs::multiant::{MultiAnt, MultiAntConfig};
use smal::envs::MultiAgentEnv;
use smal::mujoco::{Camera, Data, Renderer};

const W: usize = 96;
const H: usize = 72;

#[test]
fn ant_frame_shows_the_robot_and_renders_identically_twice() {
    let mut env = MultiAnt::new(MultiAntConfig::default()).unwrap();
    env.reset(3).unwrap();
    for _ in 0..5 {
        let n = env.last().alive.len() * env.spec().act_dim;
        env.step(&vec![0.3; n]).unwrap();
    }
    let mut model = env.model().try_clone().unwrap();
    model.set_offscreen_size(W, H);
    let mut data = Data::new(&model).unwrap();
    data.qpos_mut().copy_from_slice(env.data().qpos());
    data.forward().unwrap();
    let mut renderer = Renderer::new(&model, W, H).unwrap();
    let camera = Camera::track(env.torso());
    let (mut a, mut b) = (Vec::new(), Vec::new());
    renderer.render(&mut data, &camera, &mut a).unwrap();
    renderer.render(&mut data, &camera, &mut b).unwrap();
    assert_eq!(a.len(), W * H * 3);
    assert!(a == b, "two renders of one state differ");

    // the same scene with the robot moved far away is the background: the robot's pixels
    // are those that change
    let root = env.model().jnt_qposadr()[0] as usize;
    data.qpos_mut()[root] += 1000.0;
    data.forward().unwrap();
    let free = Camera {
        mode: smal::mujoco::CameraMode::Free,
        distance: Some(3.0),
        ..camera.clone()
    };
    let mut with = Vec::new();
    let mut without = Vec::new();
    renderer.render(&mut data, &free, &mut without).unwrap();
    data.qpos_mut()[root] -= 1000.0;
    data.forward().unwrap();
    renderer.render(&mut data, &free, &mut with).unwrap();
    let changed = with
        .chunks(3)
        .zip(without.chunks(3))
        .filter(|(p, q)| p != q)
        .count();
    assert!(
        changed > W * H / 50,
        "only {changed} of {} pixels show the robot",
        W * H
    );
    // and the frame is not one flat colour
    let first = &a[..3];
    assert!(a.chunks(3).any(|p| p != first), "the frame is blank");
}
