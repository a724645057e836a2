//! `smal train --algo maddpg|cmaddpg` on every paper env with a tiny budget (run directory,
//! metrics, a checkpoint, `smal eval`), C-MADDPG's error on an env whose agents leave, and
//! train → eval → resume on the tiny test env.

mod common;
use common::{only_run, smal};

const TINY: &str = "hidden = 16\nwarmup = 20\nbatch = 8\nupdate_every = 10\nlog_every = 20\n";

fn smoke(algo: &str, env: &str, env_table: &str) {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("c.toml"),
        format!("[env]\n{env_table}\n[maddpg]\n{TINY}"),
    )
    .unwrap();
    let (ok, out, err) = smal(
        tmp.path(),
        &[
            "train", "--algo", algo, "--env", env, "--config", "c.toml", "--steps", "40", "--out",
            "runs",
        ],
    );
    assert!(ok, "{algo} on {env}:\n{out}\n{err}");
    assert!(out.contains("batch = 8"), "config printed at start: {out}");
    let run = only_run(&tmp.path().join("runs"));
    assert!(run
        .file_name()
        .unwrap()
        .to_string_lossy()
        .starts_with(&format!("{env}__{algo}__0__")));
    for f in [
        "config.toml",
        "episodes.csv",
        "updates.csv",
        "ckpt_40.safetensors",
    ] {
        assert!(run.join(f).exists(), "{f} missing in {}", run.display());
    }
    let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(cfg.contains(&format!("algo = \"{algo}\"")), "{cfg}");
    let updates = std::fs::read_to_string(run.join("updates.csv")).unwrap();
    assert_eq!(
        updates.lines().count(),
        1 + 3,
        "updates at steps 20, 30, 40"
    );
    assert!(
        updates.lines().skip(1).all(|l| !l.contains("NaN")),
        "{updates}"
    );
    let (ok, out, err) = smal(
        tmp.path(),
        &["eval", run.to_str().unwrap(), "--episodes", "1"],
    );
    assert!(ok, "eval {algo} on {env}:\n{out}\n{err}");
    assert!(out.contains(&format!("{algo} checkpoint")), "{out}");
}

#[test]
fn maddpg_trains_on_every_paper_env() {
    for env in ["waterworld", "multiwalker", "multiant"] {
        smoke("maddpg", env, "");
    }
}

#[test]
fn cmaddpg_trains_on_every_paper_env_with_a_fixed_set_of_agents() {
    smoke("cmaddpg", "waterworld", "");
    smoke("cmaddpg", "multiwalker", "terminate_on_fall = true");
    smoke("cmaddpg", "multiant", "");
}

#[test]
fn cmaddpg_refuses_an_env_whose_agents_leave() {
    let tmp = tempfile::tempdir().unwrap();
    let (ok, out, err) = smal(
        tmp.path(),
        &[
            "train",
            "--algo",
            "cmaddpg",
            "--env",
            "multiwalker",
            "--steps",
            "10",
            "--out",
            "runs",
        ],
    );
    assert!(!ok, "{out}");
    assert!(
        err.contains("fixed set of agents") && err.contains("terminate_on_fall"),
        "{err}"
    );
    assert!(!tmp.path().join("runs").exists(), "no run directory made");
}

#[test]
fn maddpg_train_eval_resume_and_config_errors() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("c.toml"),
        "[env]\nn_agents = 3\n[maddpg]\npreset = \"official\"\nhidden = 16\nwarmup = 100\nbatch = 32\nupdate_every = 10\ncheckpoint_every = 200\n",
    )
    .unwrap();
    let (ok, out, err) = smal(
        tmp.path(),
        &[
            "train", "--algo", "maddpg", "--env", "signal", "--config", "c.toml", "--steps", "600",
            "--out", "runs",
        ],
    );
    assert!(ok, "{out}\n{err}");
    // the preset's values, with the file's overrides
    assert!(out.contains("preset = \"official\"") && out.contains("clip = \"per_tensor\""));
    assert!(
        out.contains("hidden = 16") && out.contains("lr_actor = 0.01"),
        "{out}"
    );
    let run = only_run(&tmp.path().join("runs"));
    let r = run.to_str().unwrap();
    let (ok, out, err) = smal(tmp.path(), &["eval", r, "--episodes", "3", "--seed", "5"]);
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("return") && out.contains("±"), "{out}");
    assert_eq!(
        std::fs::read_to_string(run.join("eval_5.csv"))
            .unwrap()
            .lines()
            .count(),
        4
    );
    let (ok, out, err) = smal(tmp.path(), &["train", "--resume", r, "--steps", "800"]);
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("resumed maddpg run"), "{out}");
    assert!(run.join("ckpt_800.safetensors").exists());
    // unknown keys are named; a table for another algorithm is refused
    std::fs::write(tmp.path().join("bad.toml"), "[maddpg]\nhiden = 16\n").unwrap();
    let (ok, _, err) = smal(
        tmp.path(),
        &[
            "train", "--algo", "maddpg", "--env", "signal", "--config", "bad.toml", "--steps", "10",
        ],
    );
    assert!(!ok && err.contains("hiden"), "{err}");
    let (ok, _, err) = smal(
        tmp.path(),
        &[
            "train", "--algo", "smal", "--env", "signal", "--config", "bad.toml", "--steps", "10",
        ],
    );
    assert!(!ok && err.contains("[maddpg]"), "{err}");
}
