//! `smal train --algo ic3net` on every paper env with a tiny budget (run directory, metrics, a
//! checkpoint, `smal eval`), a run interrupted and resumed through the CLI that equals a run
//! straight through (bitwise metrics but the `sps` column), and config errors that name the key.

use std::path::{Path, PathBuf};

mod common;
use common::{only_run, smal, strip_sps};

const TINY: &str = "hidden = 16\nbatch_steps = 20\nlog_every = 20\ncheckpoint_every = 20\n";

fn smoke(env: &str, env_table: &str, n_updates: usize) {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("c.toml"),
        format!("[ic3net]\n{TINY}\n[env]\n{env_table}\n"),
    )
    .unwrap();
    let (ok, out, err) = smal(
        tmp.path(),
        &[
            "train", "--algo", "ic3net", "--env", env, "--config", "c.toml", "--steps", "40",
            "--out", "runs",
        ],
    );
    assert!(ok, "ic3net on {env}:\n{out}\n{err}");
    assert!(
        out.contains("batch_steps = 20"),
        "config printed at start: {out}"
    );
    let run = only_run(&tmp.path().join("runs"));
    assert!(run
        .file_name()
        .unwrap()
        .to_string_lossy()
        .starts_with(&format!("{env}__ic3net__0__")));
    for f in [
        "config.toml",
        "episodes.csv",
        "updates.csv",
        "ckpt_40.safetensors",
    ] {
        assert!(run.join(f).exists(), "{f} missing in {}", run.display());
    }
    let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(cfg.contains("algo = \"ic3net\""), "{cfg}");
    let updates = std::fs::read_to_string(run.join("updates.csv")).unwrap();
    assert_eq!(updates.lines().count(), 1 + n_updates, "{env}: {updates}");
    assert!(
        updates.lines().skip(1).all(|l| !l.contains("NaN")),
        "{updates}"
    );
    let episodes = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
    assert!(episodes.lines().count() > 1, "{episodes}");
    let (ok, out, err) = smal(
        tmp.path(),
        &["eval", run.to_str().unwrap(), "--episodes", "1"],
    );
    assert!(ok, "eval ic3net on {env}:\n{out}\n{err}");
    assert!(out.contains("ic3net checkpoint"), "{out}");
    assert!(out.contains("return") && out.contains("±"), "{out}");
}

#[test]
fn ic3net_trains_on_every_paper_env() {
    // waterworld: 15-step episodes, a pursuer leaves after step 6 and one joins after step 10
    smoke(
        "waterworld",
        "max_cycles = 15\n[[env.schedule]]\nafter_step = 6\nn_pursuers = 3\n\
         [[env.schedule]]\nafter_step = 10\nn_pursuers = 4\n",
        2,
    );
    // multiwalker: walkers that fall leave the episode (the default)
    smoke("multiwalker", "max_cycles = 15\n", 2);
    smoke("multiant", "max_steps = 15\n", 2);
}

fn train(dir: &Path, out: &str, steps: &str) -> PathBuf {
    let (ok, o, e) = smal(
        dir,
        &[
            "train", "--algo", "ic3net", "--env", "signal", "--config", "c.toml", "--steps", steps,
            "--seed", "3", "--out", out,
        ],
    );
    assert!(ok, "{o}\n{e}");
    only_run(&dir.join(out))
}

#[test]
fn ic3net_resumed_run_equals_straight_run() {
    let tmp = tempfile::tempdir().unwrap();
    // 5-step episodes, batches of 4 episodes, a resume point every 40 steps
    std::fs::write(
        tmp.path().join("c.toml"),
        "[env]\nn_agents = 3\nepisode_len = 5\n[ic3net]\nhidden = 16\nbatch_steps = 20\n\
         checkpoint_every = 40\nlr = 0.01\n",
    )
    .unwrap();
    let a = train(tmp.path(), "a", "430");
    // interrupted at 263: mid-batch, and the budget cuts an episode there, so the final
    // checkpoint is not a resume point and the resume starts from step 240
    let b = train(tmp.path(), "b", "263");
    assert!(b.join("ckpt_240.safetensors").exists());
    let (ok, out, err) = smal(
        tmp.path(),
        &["train", "--resume", b.to_str().unwrap(), "--steps", "430"],
    );
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("resumed ic3net run"), "{out}");
    assert!(err.contains("ckpt_240"), "{err}");
    let ep_a = std::fs::read_to_string(a.join("episodes.csv")).unwrap();
    let ep_b = std::fs::read_to_string(b.join("episodes.csv")).unwrap();
    assert!(ep_a.lines().count() > 80);
    assert_eq!(ep_a, ep_b);
    let up_a = std::fs::read_to_string(a.join("updates.csv")).unwrap();
    let up_b = std::fs::read_to_string(b.join("updates.csv")).unwrap();
    assert!(up_a.lines().count() > 20);
    assert_eq!(strip_sps(&up_a), strip_sps(&up_b));
    // the final checkpoints hold the same parameters (the files differ only in the metadata's
    // spec, which is identical too)
    let (ca, cb) = (
        std::fs::read(a.join("ckpt_430.safetensors")).unwrap(),
        std::fs::read(b.join("ckpt_430.safetensors")).unwrap(),
    );
    assert!(ca == cb, "final checkpoints differ");
    // and the policy moved: the losses change from update to update
    let losses: Vec<&str> = up_a
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(3).unwrap())
        .collect();
    assert!(losses.windows(2).any(|w| w[0] != w[1]));
}

#[test]
fn ic3net_config_errors_name_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    for (text, key) in [
        ("[ic3net]\nhiden = 16\n", "hiden"),
        ("[ic3net]\ndetach_gap = 0\n", "detach_gap"),
        ("[ic3net]\npreset = \"nope\"\n", "preset"),
    ] {
        std::fs::write(tmp.path().join("bad.toml"), text).unwrap();
        let (ok, _, err) = smal(
            tmp.path(),
            &[
                "train", "--algo", "ic3net", "--env", "signal", "--config", "bad.toml", "--steps",
                "10", "--out", "runs",
            ],
        );
        assert!(!ok && err.contains(key), "{text}: {err}");
        assert!(!tmp.path().join("runs").exists(), "no run directory made");
    }
    // a table for another algorithm is refused
    std::fs::write(tmp.path().join("bad.toml"), "[ic3net]\nhidden = 16\n").unwrap();
    let (ok, _, err) = smal(
        tmp.path(),
        &[
            "train", "--algo", "maddpg", "--env", "signal", "--config", "bad.toml", "--steps", "10",
        ],
    );
    assert!(!ok && err.contains("[ic3net]"), "{err}");
    // the reference preset restores γ = 1
    std::fs::write(
        tmp.path().join("ref.toml"),
        "[ic3net]\npreset = \"ic3net_reference\"\nhidden = 8\nbatch_steps = 8\n",
    )
    .unwrap();
    let (ok, out, err) = smal(
        tmp.path(),
        &[
            "train", "--algo", "ic3net", "--env", "signal", "--config", "ref.toml", "--steps",
            "16", "--out", "runs",
        ],
    );
    assert!(ok, "{out}\n{err}");
    assert!(
        out.contains("gamma = 1.0") && out.contains("hidden = 8"),
        "{out}"
    );
}
