//! The TRPO step keeps its trust region: after each of several updates on a small problem
//! (fixed seed, 2500 samples, so several shards), the mean KL(π_old ‖ π_new) measured
//! independently on the pooled batch is ≤ 1.5 × max_kl and the surrogate did not decrease;
//! the same holds for every iteration of a trainer on the `signal` env; and a run is the same
//! bit for bit on 1 and 3 threads.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smal::algos::core::{EpisodeRow, Observer, Result, UpdateRow};
use smal::algos::trpo::config::TrpoConfig;
use smal::algos::trpo::losses::{kl, log_prob, policy_forward, surrogate};
use smal::algos::trpo::networks::build;
use smal::algos::trpo::train::{trpo_step, StepProblem};
use smal::algos::trpo::{RunSpec, Trainer};
use smal::nn::flat::flat_params;
use smal::nn::init::standard_normal;

#[test]
fn each_update_stays_in_the_trust_region_and_improves_the_surrogate() {
    let cfg = TrpoConfig {
        hidden: 16,
        ..Default::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let (arch, mut groups) = build(&cfg, 3, 2, 2, &mut rng).unwrap();
    let n = 2500;
    let x = DMatrix::<f32>::from_fn(3, n, |_, _| rng.random_range(-1.0..1.0));
    let mut accepted = 0;
    for it in 0..6 {
        let store = &mut groups[0].policy;
        // actions from the current policy; advantage: closeness of a to a target of x
        let p = policy_forward(&arch.policy, arch.log_std, store, &x, cfg.min_std).unwrap();
        let u = DMatrix::from_fn(2, n, |r, c| {
            p.mean[(r, c)] + p.log_std_col[(r, 0)].exp() * standard_normal(&mut rng) as f32
        });
        let raw: Vec<f32> = (0..n)
            .map(|c| -((u[(0, c)] - x[(0, c)]).powi(2) + (u[(1, c)] + 0.5 * x[(1, c)]).powi(2)))
            .collect();
        let m = raw.iter().sum::<f32>() / n as f32;
        let sd = (raw.iter().map(|v| (v - m).powi(2)).sum::<f32>() / n as f32).sqrt();
        let adv = DMatrix::from_iterator(1, n, raw.iter().map(|v| (v - m) / sd));
        let logp_old = log_prob(&p, &u).unwrap();
        let old = store.clone();
        let prob = StepProblem::new(&arch, store, &x, &u, &adv).unwrap();
        let st = trpo_step(&prob, store).unwrap();
        // independent measurement on the pooled batch, in f32 one shard
        let pooled = |s: &smal::nn::ParamStore<f32>| {
            let mut s = s.clone();
            let l = surrogate(
                &arch.policy,
                arch.log_std,
                &mut s,
                &x,
                &u,
                &logp_old,
                &adv,
                0.0,
                cfg.min_std,
                n as f64,
                false,
            )
            .unwrap();
            let d = kl(
                &arch.policy,
                arch.log_std,
                &mut s,
                &x,
                &p.mean,
                &p.log_std_col,
                cfg.min_std,
                n as f64,
                false,
            )
            .unwrap();
            (l, d)
        };
        let (l_old, kl_old) = pooled(&old);
        let (l_new, kl_new) = pooled(store);
        eprintln!(
            "update {it}: accepted {} after {} backtracks, KL {kl_new:.5} (reported {:.5}), \
             surrogate {l_old:.5} → {l_new:.5}",
            st.accepted, st.backtracks, st.kl
        );
        assert!(kl_old.abs() < 1e-6, "KL(π_old ‖ π_old) = {kl_old}");
        assert!(kl_new <= 1.5 * cfg.max_kl, "KL {kl_new} > 1.5 δ");
        assert!(l_new >= l_old - 1e-6, "surrogate fell: {l_old} → {l_new}");
        if st.accepted {
            accepted += 1;
            assert!(kl_new > 0.0 && l_new > l_old, "an accepted step moves");
            assert!(flat_params(&old) != flat_params(store));
        } else {
            assert!(flat_params(&old) == flat_params(store), "rejected: θ kept");
        }
    }
    assert!(accepted >= 5, "only {accepted} of 6 steps accepted");
}

struct Rows(Vec<UpdateRow>);

impl Observer for Rows {
    fn episode(&mut self, _: &EpisodeRow) -> Result<()> {
        Ok(())
    }
    fn update(&mut self, row: &UpdateRow) -> Result<()> {
        self.0.push(row.clone());
        Ok(())
    }
    fn checkpoint(&mut self, _: u64, _: Vec<u8>, _: bool) -> Result<()> {
        Ok(())
    }
    fn wants_checkpoints(&self) -> bool {
        false
    }
}

fn spec(cfg: TrpoConfig, steps: u64) -> RunSpec {
    RunSpec {
        env: "signal".into(),
        env_toml: "n_agents = 3\nepisode_len = 4".into(),
        seed: 3,
        steps,
        algo: cfg,
    }
}

#[test]
fn trainer_iterations_respect_the_trust_region() {
    for cfg in [
        TrpoConfig {
            hidden: 16,
            batch: 600,
            ..Default::default()
        },
        TrpoConfig {
            hidden: 16,
            batch: 600,
            ..TrpoConfig::trpo_baselines()
        },
    ] {
        let mut tr = Trainer::new(spec(cfg.clone(), 2400)).unwrap();
        let mut rows = Rows(Vec::new());
        tr.run(&mut rows).unwrap();
        assert_eq!(
            rows.0.len(),
            12,
            "600 agent-steps = 50 episodes = 200 env steps"
        );
        let metric = |r: &UpdateRow, name: &str| {
            r.metrics
                .get(name)
                .unwrap_or_else(|| panic!("no {name} in {r:?}"))
        };
        for r in &rows.0 {
            assert!(
                metric(r, "kl") <= cfg.accept_kl_factor * cfg.max_kl,
                "KL {r:?}"
            );
            assert!(metric(r, "improvement") >= 0.0, "surrogate fell: {r:?}");
        }
        assert!(
            rows.0
                .iter()
                .filter(|r| metric(r, "accepted") == 1.0)
                .count()
                >= 10
        );
    }
}

#[test]
fn a_run_is_the_same_on_one_and_three_threads() {
    // 1500 agent-steps per iteration: two shards
    let cfg = TrpoConfig {
        hidden: 16,
        batch: 1500,
        ..Default::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut tr = Trainer::new(spec(cfg.clone(), 1500)).unwrap();
            let mut rows = Rows(Vec::new());
            tr.run(&mut rows).unwrap();
            let p: Vec<u32> = flat_params(&tr.groups[0].policy)
                .iter()
                .map(|v| v.to_bits())
                .collect();
            let stats: Vec<String> = rows.0.iter().map(|r| format!("{:?}", r.metrics)).collect();
            (p, stats)
        })
    };
    let (a, b) = (run(1), run(3));
    assert_eq!(a.1.len(), 3);
    assert_eq!(a.1, b.1);
    assert!(a.0 == b.0, "parameters differ between thread counts");
}
