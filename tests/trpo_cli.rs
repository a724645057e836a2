//! `smal train --algo trpo` on every paper env with a tiny budget (run directory, metrics, a
//! checkpoint, `smal eval`); an interrupted and resumed run equals a straight one (metrics bit
//! for bit but the `sps` column, and the final checkpoint's parameters); config errors.

use std::path::{Path, PathBuf};

mod common;
use common::{only_run, smal, strip_sps};

// 10-step paths, an iteration every ≥ 20 agent-steps
const TINY: &str = "hidden = 16\nbatch = 20\nmax_path = 10\nlog_every = 20\n";

fn smoke(env: &str, extra: &str) {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("c.toml"),
        format!("[env]\n\n[trpo]\n{TINY}{extra}"),
    )
    .unwrap();
    let (ok, out, err) = smal(
        tmp.path(),
        &[
            "train", "--algo", "trpo", "--env", env, "--config", "c.toml", "--steps", "40",
            "--out", "runs",
        ],
    );
    assert!(ok, "trpo on {env}:\n{out}\n{err}");
    assert!(out.contains("batch = 20"), "config printed at start: {out}");
    let run = only_run(&tmp.path().join("runs"));
    assert!(run
        .file_name()
        .unwrap()
        .to_string_lossy()
        .starts_with(&format!("{env}__trpo__0__")));
    for f in [
        "config.toml",
        "episodes.csv",
        "updates.csv",
        "ckpt_40.safetensors",
    ] {
        assert!(run.join(f).exists(), "{f} missing in {}", run.display());
    }
    let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(
        cfg.contains("algo = \"trpo\"") && cfg.contains("[trpo]"),
        "{cfg}"
    );
    let updates = std::fs::read_to_string(run.join("updates.csv")).unwrap();
    let rows: Vec<&str> = updates.lines().skip(1).collect();
    // one update per ≥ 20 agent-steps, at most one per env step
    assert!(!rows.is_empty() && rows.len() <= 40, "{updates}");
    assert!(rows.iter().all(|l| !l.contains("NaN")), "{updates}");
    let episodes = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
    assert!(episodes.lines().count() >= 2, "{episodes}");
    let (ok, out, err) = smal(
        tmp.path(),
        &["eval", run.to_str().unwrap(), "--episodes", "1"],
    );
    assert!(ok, "eval trpo on {env}:\n{out}\n{err}");
    assert!(out.contains("trpo checkpoint"), "{out}");
}

#[test]
fn trpo_trains_on_every_paper_env() {
    for env in ["waterworld", "multiwalker", "multiant"] {
        smoke(env, "");
    }
}

#[test]
fn trpo_baselines_preset_trains_on_waterworld() {
    smoke("waterworld", "preset = \"trpo_baselines\"\n");
}

fn train(cwd: &Path, out: &str, steps: &str) -> PathBuf {
    let (ok, o, e) = smal(
        cwd,
        &[
            "train", "--algo", "trpo", "--env", "signal", "--config", "c.toml", "--steps", steps,
            "--seed", "4", "--out", out,
        ],
    );
    assert!(ok, "{o}\n{e}");
    only_run(&cwd.join(out))
}

#[test]
fn trpo_resume_equals_straight_run() {
    for preset in ["gupta", "trpo_baselines"] {
        let tmp = tempfile::tempdir().unwrap();
        // 3 agents × 5 steps: an iteration is 4 episodes (60 agent-steps, 20 env steps)
        std::fs::write(
            tmp.path().join("c.toml"),
            format!(
                "[env]\nn_agents = 3\nepisode_len = 5\n[trpo]\npreset = \"{preset}\"\nhidden = \
                 16\nbatch = 60\nvf_minibatch = 16\ncheckpoint_every = 60\n"
            ),
        )
        .unwrap();
        let a = train(tmp.path(), "straight", "600");
        // interrupted at 263: mid-iteration, so its final checkpoint is not a resume point
        let b = train(tmp.path(), "resumed", "263");
        let (ok, out, err) = smal(
            tmp.path(),
            &["train", "--resume", b.to_str().unwrap(), "--steps", "600"],
        );
        assert!(ok, "{out}\n{err}");
        assert!(out.contains("resumed trpo run"), "{out}");
        assert!(
            err.contains("ckpt_240.safetensors"),
            "resumed from 240: {err}"
        );
        let ep_a = std::fs::read_to_string(a.join("episodes.csv")).unwrap();
        let ep_b = std::fs::read_to_string(b.join("episodes.csv")).unwrap();
        assert_eq!(ep_a.lines().count(), 1 + 120);
        assert_eq!(ep_a, ep_b, "{preset}: episodes differ");
        let up_a = std::fs::read_to_string(a.join("updates.csv")).unwrap();
        let up_b = std::fs::read_to_string(b.join("updates.csv")).unwrap();
        assert_eq!(up_a.lines().count(), 1 + 30);
        assert_eq!(
            strip_sps(&up_a),
            strip_sps(&up_b),
            "{preset}: updates differ"
        );
        // the final checkpoints are the same file: parameters, baselines, normalisers, RNG
        let fa = std::fs::read(a.join("ckpt_600.safetensors")).unwrap();
        let fb = std::fs::read(b.join("ckpt_600.safetensors")).unwrap();
        assert!(fa == fb, "{preset}: final checkpoints differ");
        // and the run moved: most TRPO steps were accepted (graph_step = 1)
        let accepted = up_a
            .lines()
            .skip(1)
            .filter(|l| l.split(',').nth(9) == Some("1"))
            .count();
        assert!(accepted >= 20, "{preset}: {accepted} of 30 steps accepted");
    }
}

#[test]
fn trpo_config_errors_name_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("bad.toml"), "[trpo]\nmax_kll = 0.1\n").unwrap();
    let (ok, _, err) = smal(
        tmp.path(),
        &[
            "train", "--algo", "trpo", "--env", "signal", "--config", "bad.toml", "--steps", "10",
        ],
    );
    assert!(!ok && err.contains("max_kll"), "{err}");
    let (ok, _, err) = smal(
        tmp.path(),
        &[
            "train", "--algo", "maddpg", "--env", "signal", "--config", "bad.toml", "--steps", "10",
        ],
    );
    assert!(!ok && err.contains("[trpo]"), "{err}");
    std::fs::write(tmp.path().join("bad2.toml"), "[trpo]\nmax_kl = -1.0\n").unwrap();
    let (ok, _, err) = smal(
        tmp.path(),
        &[
            "train",
            "--algo",
            "trpo",
            "--env",
            "signal",
            "--config",
            "bad2.toml",
            "--steps",
            "10",
        ],
    );
    assert!(!ok && err.contains("max_kl"), "{err}");
    assert!(!tmp.path().join("runs").exists(), "no run directory made");
}

#[test]
fn centralised_trpo_refuses_agents_that_leave() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("c.toml"),
        "[trpo]\nhidden = 16\nbatch = 20\nsharing = \"centralised\"\n",
    )
    .unwrap();
    // multiwalker's walkers leave when they fall (terminate_on_fall = false)
    let (ok, out, err) = smal(
        tmp.path(),
        &[
            "train",
            "--algo",
            "trpo",
            "--env",
            "multiwalker",
            "--config",
            "c.toml",
            "--steps",
            "2000",
            "--out",
            "runs",
        ],
    );
    assert!(!ok, "{out}");
    assert!(
        err.contains("sharing") && err.contains("fixed set of agents"),
        "{err}"
    );
}
