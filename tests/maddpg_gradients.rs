//! Finite differences (f64) of the MADDPG losses w.r.t. every parameter group: the critic loss
//! w.r.t. every critic tensor and the actor loss w.r.t. every actor tensor (through the
//! critic's input gradient and the head), for the three actor modes, local (DDPG) critics and
//! C-MADDPG. Three slots, one of them empty in some samples (masked).

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smal::algos::maddpg::config::{ActorMode, MaddpgConfig};
use smal::algos::maddpg::losses::{
    actor_loss, critic_loss, critic_target, head_action, ActorCaches,
};
use smal::algos::maddpg::networks::{build, Arch, Group};
use smal::nn::gradcheck::{compare, numeric_param_gradient, STEP};
use smal::nn::mlp::MlpCache;
use smal::nn::params::ParamStore;

fn rand_mat(r: usize, c: usize, s: f64, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-s..s))
}

fn tiny(cfg: MaddpgConfig) -> (Arch, Vec<Group<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let cfg = MaddpgConfig {
        hidden: 6,
        actor_reg: 0.3,
        ..cfg
    };
    let (arch, mut groups) = build::<f64, _>(&cfg, 2, 2, 3, &mut rng).unwrap();
    // tanh mode starts with a tiny last layer; widen it so the head is not linear
    if cfg.actor == ActorMode::Tanh {
        let last = arch.actor.layers[arch.actor.layers.len() - 1].clone();
        for g in &mut groups {
            let w = rand_mat(last.out_dim, last.in_dim, 0.8, &mut rng);
            *g.actor.value_mut(last.weight) = w;
        }
    }
    (arch, groups)
}

fn check_store(
    name: &str,
    store: &ParamStore<f64>,
    analytic: &ParamStore<f64>,
    mut f: impl FnMut(&ParamStore<f64>) -> f64,
) {
    let mut probe = store.clone();
    for id in store.ids() {
        let a = analytic.grad(id).clone();
        assert!(
            a.iter().any(|&x| x != 0.0),
            "{name}: {} has a zero gradient",
            store.name(id)
        );
        let n = numeric_param_gradient(&mut probe, id, STEP, &mut f);
        compare(
            &format!("{name}: {}", store.name(id)),
            a.as_slice(),
            n.as_slice(),
            1e-4,
        )
        .unwrap();
    }
}

fn check(cfg: MaddpgConfig, label: &str) {
    let (arch, groups) = tiny(cfg);
    let d = arch.dims.clone();
    let b = 7;
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let x = rand_mat(d.critic_in, b, 1.0, &mut rng);
    let xn = rand_mat(d.critic_in, b, 1.0, &mut rng);
    let r = rand_mat(1, b, 1.0, &mut rng);
    let done = DMatrix::from_fn(1, b, |_, c| if c == 2 { 1.0 } else { 0.0 });
    // samples 1 and 4: the group's slot was empty
    let mask = DMatrix::from_fn(1, b, |_, c| if c == 1 || c == 4 { 0.0 } else { 1.0 });
    let actor_in = rand_mat(d.actor_in, b, 1.0, &mut rng);
    let eps = rand_mat(d.group_act, b, 1.0, &mut rng);
    let g = if arch.cfg.centralised { 0 } else { 1 };
    let grp = &groups[g];
    // the target through a target critic different from the critic
    let mut target = grp.critic.clone();
    for id in target.ids().collect::<Vec<_>>() {
        target.value_mut(id).apply(|v| *v *= 0.8);
    }
    let y = critic_target(
        &arch.critic,
        &target,
        &xn,
        &r,
        &done,
        0.95,
        &mut MlpCache::default(),
    )
    .unwrap();
    // critic loss w.r.t. every critic tensor
    let mut critic = grp.critic.clone();
    critic.zero_grad();
    let cs = critic_loss(
        &arch.critic,
        &mut critic,
        &x,
        &y,
        &mask,
        &mut MlpCache::default(),
    )
    .unwrap();
    assert!(cs.loss.is_finite() && cs.loss > 0.0);
    check_store(&format!("{label} critic"), &grp.critic, &critic, |s| {
        let mut s = s.clone();
        critic_loss(
            &arch.critic,
            &mut s,
            &x,
            &y,
            &mask,
            &mut MlpCache::default(),
        )
        .unwrap()
        .loss
    });
    // actor loss w.r.t. every actor tensor
    let rows = arch.action_rows(g);
    let mut actor = grp.actor.clone();
    actor.zero_grad();
    actor_loss(
        &arch,
        &mut actor,
        &grp.critic,
        &actor_in,
        &x,
        rows.clone(),
        &eps,
        &mask,
        &mut ActorCaches::default(),
    )
    .unwrap();
    check_store(&format!("{label} actor"), &grp.actor, &actor, |s| {
        let mut s = s.clone();
        actor_loss(
            &arch,
            &mut s,
            &grp.critic,
            &actor_in,
            &x,
            rows.clone(),
            &eps,
            &mask,
            &mut ActorCaches::default(),
        )
        .unwrap()
        .loss
    });
}

#[test]
fn maddpg_gaussian_losses_match_finite_differences() {
    check(MaddpgConfig::default(), "maddpg gaussian");
}

#[test]
fn maddpg_tanh_losses_match_finite_differences() {
    check(
        MaddpgConfig {
            actor: ActorMode::Tanh,
            ..Default::default()
        },
        "maddpg tanh",
    );
}

#[test]
fn maddpg_squashed_losses_match_finite_differences() {
    check(
        MaddpgConfig {
            actor: ActorMode::Squashed,
            ..Default::default()
        },
        "maddpg squashed",
    );
}

#[test]
fn ddpg_local_critic_losses_match_finite_differences() {
    check(
        MaddpgConfig {
            local_q: true,
            ..Default::default()
        },
        "local_q",
    );
}

#[test]
fn cmaddpg_losses_match_finite_differences() {
    for actor in [ActorMode::Gaussian, ActorMode::Tanh, ActorMode::Squashed] {
        check(
            MaddpgConfig {
                centralised: true,
                actor,
                ..Default::default()
            },
            &format!("cmaddpg {actor:?}"),
        );
    }
}

#[test]
fn masked_samples_do_not_move_the_losses() {
    // the losses read nothing of a masked sample: changing it changes neither loss
    let (arch, groups) = tiny(MaddpgConfig::default());
    let d = arch.dims.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut x = rand_mat(d.critic_in, 4, 1.0, &mut rng);
    let y = rand_mat(1, 4, 1.0, &mut rng);
    let mask = DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 1.0, 1.0]);
    let mut c = groups[0].critic.clone();
    let l0 = critic_loss(
        &arch.critic,
        &mut c,
        &x,
        &y,
        &mask,
        &mut MlpCache::default(),
    )
    .unwrap()
    .loss;
    x.column_mut(1).fill(5.0);
    let l1 = critic_loss(
        &arch.critic,
        &mut c,
        &x,
        &y,
        &mask,
        &mut MlpCache::default(),
    )
    .unwrap()
    .loss;
    assert_eq!(l0.to_bits(), l1.to_bits());
}

#[test]
fn squashed_actions_stay_inside_the_box() {
    // means and noise far outside [−1, 1]: the gaussian head leaves the box, the squashed one
    // does not, and acting deterministically is tanh(mean)
    let p = DMatrix::from_row_slice(4, 2, &[3.0, -7.0, -0.2, 40.0, 0.4, 0.0, -1.0, 0.5]);
    let eps = DMatrix::from_row_slice(2, 2, &[2.5, -3.0, 1.0, 4.0]);
    let g = head_action(ActorMode::Gaussian, &p, &eps, false);
    assert!(g.iter().any(|a: &f64| a.abs() > 1.0));
    let s = head_action(ActorMode::Squashed, &p, &eps, false);
    assert!(s.iter().all(|a: &f64| a.abs() <= 1.0));
    for (a, u) in s.iter().zip(g.iter()) {
        assert_eq!(*a, u.tanh());
    }
    let det = head_action(ActorMode::Squashed, &p, &eps, true);
    for c in 0..2 {
        for r in 0..2 {
            assert_eq!(det[(r, c)], p[(r, c)].tanh());
        }
    }
}
