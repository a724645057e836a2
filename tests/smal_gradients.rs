//! Finite differences (f64) of the whole SMAL loss J = critic + actor + graph (+ temperature)
//! terms, for both learners and the main options, on a tiny instance (N = 3, two steps): every
//! parameter of π, f, φ, ψ, the critic (both critics of `twin_q`) and log α (`autotune`), with
//! the paths through the messages (f via BPTT, φ/ψ via v → m̄ → π), through the minimum of the
//! twin critics, and λ J2. Stop-gradient inputs come from a frozen copy of the base point.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smal::algos::smal::config::{
    Gate, GraphEncoder, Learner, MessageNorm, Mode, PgConfig, SmalConfig,
};
use smal::algos::smal::losses::{critic_input, loss, Batch};
use smal::algos::smal::networks::{build, Arch, Layout, PolicyHead, Stores};
use smal::nn::gradcheck::{compare, STEP};
use smal::nn::params::ParamStore;

fn rand_mat(r: usize, c: usize, s: f64, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-s..s))
}

fn graph(n: usize, lo: f64, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    DMatrix::from_fn(n, n, |i, j| {
        if i == j {
            0.0
        } else {
            rng.random_range(lo..1.0)
        }
    })
}

fn tiny_batch(arch: &Arch, ns: &[usize], rng: &mut ChaCha8Rng) -> Batch<f64> {
    let d = &arch.dims;
    let layout = Layout::from_counts(ns);
    let b = layout.cols();
    let pairs = layout.pairs().len();
    let lo = if arch.cfg.mode == Mode::Competitive {
        -1.0
    } else {
        0.05
    };
    Batch {
        obs: rand_mat(d.obs, b, 1.0, rng),
        h: rand_mat(d.h, b, 0.5, rng),
        m: rand_mat(d.m, b, 0.8, rng),
        mbar: rand_mat(d.m, b, 0.5, rng),
        u: rand_mat(d.act, b, 1.0, rng),
        r: rand_mat(1, b, 1.0, rng),
        done: DMatrix::from_fn(1, b, |_, c| if c == 1 { 1.0 } else { 0.0 }),
        next_obs: rand_mat(d.obs, b, 1.0, rng),
        next_h: rand_mat(d.h, b, 0.5, rng),
        next_mbar: rand_mat(d.m, b, 0.5, rng),
        v: ns.iter().map(|&n| graph(n, lo, rng)).collect(),
        v_share: ns.iter().map(|&n| graph(n, lo, rng)).collect(),
        h_src: rand_mat(d.h, b, 0.5, rng),
        g_src: ns.iter().map(|&n| graph(n, 0.2, rng)).collect(),
        has_prev: (0..b).map(|c| c % 3 != 2).collect(),
        prev_in: rand_mat(d.f_in(), b, 0.8, rng),
        eps_next: rand_mat(d.act, b, 1.0, rng),
        eps_act: rand_mat(d.act, b, 1.0, rng),
        eps_graph: rand_mat(d.act, b, 1.0, rng),
        gate_noise: (0..pairs).map(|_| rng.random_range(0.35..0.65)).collect(),
        logp_old: rand_mat(1, b, 1.0, rng).map(|x| x - 1.0),
        adv: rand_mat(1, b, 1.0, rng),
        ret_s: rand_mat(1, b, 1.0, rng),
        ret_r: rand_mat(1, b, 1.0, rng),
        adv_team: rand_mat(1, b, 1.0, rng),
        v_old: rand_mat(2, b, 1.0, rng),
        entropy_coef: None,
        train_graph: true,
        denom: None,
        layout,
    }
}

fn tiny(cfg: SmalConfig, seed: u64) -> (Arch, Stores<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cfg = SmalConfig {
        hidden: 8,
        h_dim: 2,
        m_dim: 2,
        g_dim: 4,
        alpha: 0.1,
        lambda: 0.7,
        ..cfg
    };
    let (arch, mut stores) = build::<f64, _>(&cfg, 2, 1, 3, &mut rng).unwrap();
    // logits near 0 so the gates are inside (0, 1) and carry gradient
    let last = arch.phi.layers[arch.phi.layers.len() - 1].bias;
    stores.graph.value_mut(last).fill(0.0);
    // a target different from the critic
    for id in stores.target.ids().collect::<Vec<_>>() {
        stores.target.value_mut(id).apply(|x| *x *= 0.9);
    }
    (arch, stores)
}

fn total(arch: &Arch, live: &Stores<f64>, base: &Stores<f64>, b: &Batch<f64>) -> f64 {
    let mut live = live.clone();
    let mut frozen = base.clone();
    loss(arch, &mut live, &mut frozen, b).unwrap().total
}

/// The trained groups: agent, graph, critic, alpha (empty unless α is learned).
const GROUPS: usize = 4;

fn group(s: &mut Stores<f64>, g: usize) -> &mut ParamStore<f64> {
    match g {
        0 => &mut s.agent,
        1 => &mut s.graph,
        2 => &mut s.critic,
        _ => &mut s.alpha,
    }
}

fn check(cfg: SmalConfig, label: &str) {
    check_twin(cfg, label, None)
}

/// [`check`], with twin critics: the second critic's output bias moved by `shift` (both
/// heads), or by default so that it lies below the first in half the columns of each head at
/// the stored actions (so the minimum comes from each critic somewhere).
fn check_twin(cfg: SmalConfig, label: &str, shift: Option<f64>) {
    let (arch, mut base) = tiny(cfg, 11);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let b = tiny_batch(&arch, &[3, 3], &mut rng);
    if let Some(c2) = &arch.critic2 {
        let x = critic_input(&b.obs, &b.h, &b.mbar, Some(&b.u.map(f64::tanh)));
        let q = |base: &Stores<f64>| {
            let mut cache = Default::default();
            let q1 = arch
                .critic
                .forward(&base.critic, &x, &mut cache)
                .unwrap()
                .clone();
            q1 - c2.forward(&base.critic, &x, &mut cache).unwrap()
        };
        let gap = q(&base);
        let bias = c2.layers[c2.layers.len() - 1].bias;
        for r in 0..2 {
            let mut d: Vec<f64> = gap.row(r).iter().copied().collect();
            d.sort_by(f64::total_cmp);
            let mid = (d[d.len() / 2 - 1] + d[d.len() / 2]) / 2.0;
            base.critic.value_mut(bias)[(r, 0)] += shift.unwrap_or(mid);
        }
        if shift.is_none() {
            let gap = q(&base);
            for r in 0..2 {
                let below = gap.row(r).iter().filter(|&&g| g > 0.0).count();
                assert!(
                    0 < below && below < x.ncols(),
                    "{label}: head {r}: critic 2 below critic 1 in {below} of {} columns",
                    x.ncols()
                );
            }
        }
    }
    let mut live = base.clone();
    let mut frozen = base.clone();
    for g in 0..GROUPS {
        group(&mut live, g).zero_grad();
    }
    loss(&arch, &mut live, &mut frozen, &b).unwrap();
    for g in 0..GROUPS {
        let names: Vec<_> = group(&mut live.clone(), g).ids().collect();
        for id in names {
            let analytic = group(&mut live, g).grad(id).clone();
            let mut numeric = DMatrix::zeros(analytic.nrows(), analytic.ncols());
            let mut probe = base.clone();
            for k in 0..analytic.len() {
                let x0 = group(&mut probe, g).value(id).as_slice()[k];
                group(&mut probe, g).value_mut(id).as_mut_slice()[k] = x0 + STEP;
                let fp = total(&arch, &probe, &base, &b);
                group(&mut probe, g).value_mut(id).as_mut_slice()[k] = x0 - STEP;
                let fm = total(&arch, &probe, &base, &b);
                group(&mut probe, g).value_mut(id).as_mut_slice()[k] = x0;
                numeric.as_mut_slice()[k] = (fp - fm) / (2.0 * STEP);
            }
            let name = format!("{label}: {}", group(&mut live, g).name(id));
            assert!(
                analytic.iter().any(|&x| x != 0.0),
                "{name}: zero gradient (path not covered)"
            );
            compare(&name, analytic.as_slice(), numeric.as_slice(), 1e-4).unwrap();
        }
    }
}

/// The `ac` learner with the learning defaults (the default learner is `pg`).
fn ac() -> SmalConfig {
    SmalConfig {
        learner: Learner::Ac,
        ..Default::default()
    }
}

#[test]
fn ac_loss_matches_finite_differences() {
    // the learning defaults: twin critics and a learned α
    let d = ac();
    assert!(d.twin_q && d.autotune);
    let (arch, stores) = tiny(d.clone(), 11);
    assert!(arch.critic2.is_some() && stores.alpha.len() == 1);
    assert!(stores
        .critic
        .ids()
        .any(|id| stores.critic.name(id).starts_with("critic2.")));
    check(d.clone(), "ac");
    // the minimum always from the second critic, then always from the first
    check_twin(d.clone(), "ac critic 2 lowest", Some(-50.0));
    check_twin(d, "ac critic 1 lowest", Some(50.0));
    // a target entropy of its own (the α gradient changes sign with it)
    check(
        SmalConfig {
            target_entropy: Some(3.0),
            ..ac()
        },
        "ac target_entropy 3",
    );
    // A.2's single critic with a fixed α: nothing in the alpha group
    let paper = SmalConfig {
        twin_q: false,
        autotune: false,
        ..ac()
    };
    let (arch, stores) = tiny(paper.clone(), 11);
    assert!(arch.critic2.is_none() && stores.alpha.is_empty());
    check(paper, "ac single critic fixed alpha");
    // each alone
    check(
        SmalConfig {
            autotune: false,
            ..ac()
        },
        "ac twin critics fixed alpha",
    );
    check(
        SmalConfig {
            twin_q: false,
            ..ac()
        },
        "ac single critic learned alpha",
    );
}

/// The temperature term by hand: its gradient w.r.t. log α is the term itself,
/// `−α · mean(log π + target_entropy)`, so raising the target entropy above the policy's
/// entropy pushes α up (a negative gradient) and lowering it pushes α down.
#[test]
fn the_temperature_gradient_follows_the_entropy_gap() {
    for (target, sign) in [(50.0, -1.0), (-50.0, 1.0)] {
        let cfg = SmalConfig {
            target_entropy: Some(target),
            ..ac()
        };
        let (arch, base) = tiny(cfg, 11);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let b = tiny_batch(&arch, &[3, 3], &mut rng);
        let (mut live, mut frozen) = (base.clone(), base.clone());
        live.alpha.zero_grad();
        let st = loss(&arch, &mut live, &mut frozen, &b).unwrap();
        let id = live.alpha.ids().next().unwrap();
        let g = live.alpha.grad(id)[(0, 0)];
        assert_eq!(g, st.alpha_loss, "target {target}");
        assert!(g * sign > 0.0, "target {target}: gradient {g}");
        // the frozen α is the store's exp(log α), the config's alpha at the start
        assert!((arch.alpha(&base.alpha) - 0.1).abs() < 1e-15);
    }
}

#[test]
fn ac_options_match_finite_differences() {
    check(
        SmalConfig {
            mode: Mode::Competitive,
            message_norm: MessageNorm::Weighted,
            graph_encoder: GraphEncoder::Spectral,
            agent_id_input: true,
            ..ac()
        },
        "ac competitive weighted spectral",
    );
    check(
        SmalConfig {
            gate: Gate::Sigmoid,
            message_norm: MessageNorm::Sum,
            graph_encoder: GraphEncoder::Mean,
            ..ac()
        },
        "ac sigmoid sum mean-encoder",
    );
}

/// A labelled gradient-check case of the pg learner: its `pg` options and a change to the rest.
type PgCase = (&'static str, PgConfig, fn(&mut SmalConfig));

#[test]
fn pg_loss_matches_finite_differences() {
    // the clipped pg learner with `pg` options and the other keys set by `with`
    let pg = |opts: PgConfig, with: fn(&mut SmalConfig)| {
        let mut c = SmalConfig {
            learner: Learner::Pg,
            pg: PgConfig { clip: 0.5, ..opts },
            ..Default::default()
        };
        with(&mut c);
        c
    };
    let entropy = PgConfig {
        entropy_coef: 0.05,
        ..Default::default()
    };
    check(
        pg(
            PgConfig {
                clip: 0.0,
                ..entropy.clone()
            },
            |_| {},
        ),
        "pg",
    );
    check(pg(entropy.clone(), |_| {}), "pg clipped");
    let cases: [PgCase; 5] = [
        // CleanRL's clipped value loss around the rollout's values (random v_old: some
        // columns clipped, some not)
        (
            "pg clipped value",
            PgConfig {
                clip_value: true,
                ..Default::default()
            },
            |_| {},
        ),
        // a raised floor of log σ changes the squash and its derivative
        ("pg log_std_min -2", entropy.clone(), |c| {
            c.log_std_min = -2.0
        }),
        // CleanRL's free log σ: the raw output clamped, slope 1 inside the range
        ("pg clamped log σ", entropy.clone(), |c| {
            c.log_std_squash = false;
            c.state_dependent_std = false;
            c.init_sigma = 0.6;
        }),
        // a weighted critic loss
        (
            "pg vf_coef 0.25",
            PgConfig {
                clip_value: true,
                vf_coef: 0.25,
                ..Default::default()
            },
            |_| {},
        ),
        // π without h: f learns through the messages only
        ("pg π without h", PgConfig::default(), |c| {
            c.pi_reads_h = false
        }),
    ];
    for (label, opts, with) in cases {
        check(pg(opts, with), label);
    }
    check(
        SmalConfig {
            log_std_min: -2.0,
            ..ac()
        },
        "ac log_std_min -2",
    );
    check(
        SmalConfig {
            pi_reads_h: false,
            ..ac()
        },
        "ac π without h",
    );
}

/// A batch's own entropy weight (what `pg.anneal_entropy` sets each update) stands in for
/// `pg.entropy_coef`: `Some(β)` gives the loss of a config with β, `Some(0)` drops the bonus.
#[test]
fn a_batch_entropy_weight_replaces_the_configs() {
    let pg = |beta| SmalConfig {
        learner: Learner::Pg,
        pg: PgConfig {
            entropy_coef: beta,
            ..Default::default()
        },
        ..Default::default()
    };
    let (arch, stores) = tiny(pg(0.05), 7);
    // the same shapes: one set of parameters serves both
    let (arch0, _) = tiny(pg(0.0), 7);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut b = tiny_batch(&arch, &[3, 2], &mut rng);
    let with = total(&arch, &stores, &stores, &b);
    let without = total(&arch0, &stores, &stores, &b);
    assert!((with - without).abs() > 1e-6, "{with} {without}");
    b.entropy_coef = Some(0.0);
    assert_eq!(
        total(&arch, &stores, &stores, &b).to_bits(),
        without.to_bits()
    );
    b.entropy_coef = Some(0.05);
    assert_eq!(
        total(&arch0, &stores, &stores, &b).to_bits(),
        with.to_bits()
    );
}

/// `pg.anneal_entropy`'s schedule: the bonus falls linearly from `entropy_coef` at the start
/// to 0 at `anneal_entropy_until` of the budget and stays there; at the default (1) it is
/// `entropy_coef × (1 − done)`, the learning rates' factor, to the bit; off, there is none.
#[test]
fn the_entropy_bonus_reaches_zero_at_its_fraction_of_the_budget() {
    let pg = |anneal, until| PgConfig {
        entropy_coef: 0.002,
        anneal_entropy: anneal,
        anneal_entropy_until: until,
        ..Default::default()
    };
    let half = pg(true, 0.5);
    let at = |c: &PgConfig, done: f64| c.annealed_entropy_coef(done).unwrap();
    assert_eq!(at(&half, 0.0), 0.002);
    assert!((at(&half, 0.25) - 0.001).abs() < 1e-15);
    assert_eq!(at(&half, 0.5), 0.0);
    assert_eq!(at(&half, 0.9), 0.0);
    let whole = pg(true, 1.0);
    for done in [0.0, 0.1, 0.3337, 0.75, 1.0] {
        let left = (1.0f64 - done).clamp(0.0, 1.0);
        assert_eq!(
            at(&whole, done).to_bits(),
            (0.002 * left).to_bits(),
            "{done}"
        );
    }
    assert_eq!(at(&whole, 1.2), 0.0);
    assert_eq!(pg(false, 1.0).annealed_entropy_coef(0.3), None);
}

/// `reward_clip_start` ramps the clip of the scaled reward in a straight line to
/// `reward_clip` over the budget; without it the clip is `reward_clip` to the bit.
#[test]
fn the_reward_clip_ramps_from_its_start_to_its_end_over_the_budget() {
    let cfg = |start| SmalConfig {
        reward_clip: 30.0,
        reward_clip_start: start,
        ..SmalConfig::learning()
    };
    let ramp = cfg(Some(10.0));
    assert_eq!(ramp.reward_clip_at(0.0), 10.0);
    assert!((ramp.reward_clip_at(0.25) - 15.0).abs() < 1e-12);
    assert!((ramp.reward_clip_at(0.5) - 20.0).abs() < 1e-12);
    assert_eq!(ramp.reward_clip_at(1.0), 30.0);
    assert_eq!(ramp.reward_clip_at(1.3), 30.0);
    let flat = cfg(None);
    for done in [0.0, 0.4, 1.0, 2.0] {
        assert_eq!(flat.reward_clip_at(done).to_bits(), 30f64.to_bits());
    }
    assert!(ramp.validate().is_ok());
    assert_eq!(SmalConfig::learning().reward_clip_start, None);
}

/// A minibatch of steps picked in any order is a batch of its own: picking every step in
/// order gives the whole batch's loss, and a contiguous pick gives the loss of
/// `Batch::steps` over the same range.
#[test]
fn selected_steps_are_a_batch_of_their_own() {
    let (arch, base) = tiny(
        SmalConfig {
            learner: Learner::Pg,
            ..Default::default()
        },
        5,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let b = tiny_batch(&arch, &[3, 2, 3, 3, 2], &mut rng);
    let value = |x: &Batch<f64>| total(&arch, &base, &base, x);
    assert_eq!(value(&b.select(&[0, 1, 2, 3, 4])), value(&b));
    assert_eq!(value(&b.select(&[1, 2, 3])), value(&b.steps(1, 4)));
    let picked = b.select(&[4, 0, 2]);
    assert_eq!(picked.layout.n, vec![2, 3, 3]);
    assert_eq!(picked.obs.column(0), b.obs.column(b.layout.off[4]));
    assert_eq!(picked.gate_noise.len(), 2 + 6 + 6);
}

/// An update cut into shards of consecutive steps (run in parallel by the trainer) has the
/// whole batch's loss and gradients: the shards divide by the whole batch's sizes.
#[test]
fn shards_add_up_to_the_whole_batch() {
    for learner in [Learner::Ac, Learner::Pg] {
        let (arch, base) = tiny(
            SmalConfig {
                learner,
                ..Default::default()
            },
            3,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let b = tiny_batch(&arch, &[3, 2, 3, 3, 2], &mut rng);
        let run = |batches: &[Batch<f64>]| {
            let mut live = base.clone();
            for g in 0..GROUPS {
                group(&mut live, g).zero_grad();
            }
            let mut total = 0.0;
            for sb in batches {
                let mut frozen = base.clone();
                total += loss(&arch, &mut live, &mut frozen, sb).unwrap().total;
            }
            (total, live)
        };
        let (whole, gw) = run(std::slice::from_ref(&b));
        for n in [2, 3, 5, 9] {
            let shards = b.shards(n);
            assert_eq!(shards.len(), n.min(5));
            assert_eq!(
                shards.iter().map(|s| s.layout.cols()).sum::<usize>(),
                b.layout.cols()
            );
            let (sum, gs) = run(&shards);
            assert!(
                (whole - sum).abs() < 1e-12,
                "{learner:?} {n} shards: loss {sum} vs {whole}"
            );
            for g in 0..GROUPS {
                let (a, c) = (
                    group(&mut gw.clone(), g).clone(),
                    group(&mut gs.clone(), g).clone(),
                );
                for id in a.ids() {
                    let diff = (a.grad(id) - c.grad(id)).abs().max();
                    assert!(
                        diff < 1e-12,
                        "{learner:?} {n} shards: {} off by {diff}",
                        a.name(id)
                    );
                    assert!(
                        a.grad(id).iter().any(|&x| x != 0.0),
                        "{} has no gradient",
                        a.name(id)
                    );
                }
            }
        }
    }
}

/// `init_sigma` sets the policy's initial σ through the bias of its log-σ outputs; CleanRL's
/// orthogonal init (gain 0.01 on π's output) keeps the input's effect on it small.
#[test]
fn the_policy_starts_at_init_sigma() {
    use smal::algos::smal::networks::LOG_STD_MIN;
    for (sigma, floor, squash) in [
        (1.0, LOG_STD_MIN, true),
        (0.3, LOG_STD_MIN, true),
        (0.3, -2.0, true),
        (1.0, LOG_STD_MIN, false),
        (0.3, -2.0, false),
    ] {
        let cfg = SmalConfig {
            init_sigma: sigma,
            orthogonal_init: true,
            log_std_min: floor,
            log_std_squash: squash,
            ..Default::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let (arch, stores) = build::<f64, _>(&cfg, 6, 3, 4, &mut rng).unwrap();
        let x = DMatrix::from_fn(arch.dims.pi_in(), 5, |r, c| ((r * 7 + c) as f64).sin());
        let mut cache = Default::default();
        let out = arch
            .pi
            .forward(&stores.agent, &x, &mut cache)
            .unwrap()
            .clone();
        let head = PolicyHead::sample(&out, &DMatrix::zeros(3, 5), true, cfg.log_std()).unwrap();
        for &ls in head.dist.log_std.iter() {
            assert!(
                (ls.exp() - sigma).abs() < 0.05 * sigma,
                "σ {} vs {sigma}",
                ls.exp()
            );
        }
        // however negative π's log-σ output, log σ stays above the floor
        let mut low = out.clone();
        low.rows_mut(3, 3).fill(-1e3);
        let head = PolicyHead::sample(&low, &DMatrix::zeros(3, 5), true, cfg.log_std()).unwrap();
        assert!(head
            .dist
            .log_std
            .iter()
            .all(|&ls| ls >= floor && ls < floor + 1e-9));
    }
    // the floor must stay below the ceiling
    let bad = SmalConfig::from_table(&"log_std_min = 0.5".parse::<toml::Table>().unwrap());
    assert!(bad.unwrap_err().to_string().contains("log_std_min"));
}

/// With `state_dependent_std = false` only the bias of π's log-σ outputs learns: their weights
/// are still 0 after training, while the mean's weights moved.
#[test]
fn a_state_independent_sigma_keeps_its_weights_at_zero() {
    use smal::algos::core::{NullObserver, RunSpec};
    use smal::algos::smal::Trainer;
    let spec = RunSpec {
        env: "signal".into(),
        env_toml: "n_agents = 3\nepisode_len = 5".into(),
        seed: 1,
        steps: 400,
        algo: SmalConfig {
            hidden: 16,
            state_dependent_std: false,
            pg: PgConfig {
                rollout: 100,
                ..Default::default()
            },
            ..Default::default()
        },
    };
    let mut tr = Trainer::new(spec).unwrap();
    let w = tr.arch.pi.layers[tr.arch.pi.layers.len() - 1].weight;
    let before = tr.stores.agent.value(w).clone();
    tr.run(&mut NullObserver).unwrap();
    let after = tr.stores.agent.value(w);
    let act = tr.arch.dims.act;
    assert!(after.rows(act, act).iter().all(|&x| x == 0.0));
    assert!(after.rows(0, act) != before.rows(0, act));
}
