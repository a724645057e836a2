//! `smal train` on a tiny budget, `smal eval` on its run directory, `--resume`, and a bad
//! config key named in the error.

mod common;
use common::smal;

#[test]
fn train_then_eval_then_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[env]\nn_agents = 3\n[smal]\nhidden = 16\nwarmup = 100\nbatch = 32\ncheckpoint_every = 200\nlog_every = 100\n",
    )
    .unwrap();
    let (ok, out, err) = smal(
        tmp.path(),
        &[
            "train", "--env", "signal", "--config", "c.toml", "--steps", "600", "--out", "runs",
        ],
    );
    assert!(ok, "{out}\n{err}");
    assert!(
        out.contains("hidden = 16"),
        "config printed at start: {out}"
    );
    assert!(
        err.contains("step 600/600"),
        "plain log lines when stderr is not a terminal: {err}"
    );
    let run = std::fs::read_dir(tmp.path().join("runs"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    for f in [
        "config.toml",
        "episodes.csv",
        "updates.csv",
        "ckpt_600.safetensors",
    ] {
        assert!(run.join(f).exists(), "{f} missing in {}", run.display());
    }
    let episodes = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
    assert!(episodes.starts_with("episode,step,length,team_return,agent_return,reward/task,edges"));
    assert_eq!(episodes.lines().count(), 1 + 150);
    let r = run.to_str().unwrap();
    let (ok, out, err) = smal(tmp.path(), &["eval", r, "--episodes", "3", "--seed", "5"]);
    assert!(ok, "{out}\n{err}");
    assert!(
        out.contains("return") && out.contains("±") && out.contains("edges"),
        "{out}"
    );
    assert_eq!(
        std::fs::read_to_string(run.join("eval_5.csv"))
            .unwrap()
            .lines()
            .count(),
        4
    );
    let (ok, out, err) = smal(tmp.path(), &["train", "--resume", r, "--steps", "800"]);
    assert!(ok, "{out}\n{err}");
    assert!(run.join("ckpt_800.safetensors").exists());
}

#[test]
fn unknown_config_key_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("bad.toml"), "[smal]\nhiden = 16\n").unwrap();
    let (ok, _, err) = smal(
        tmp.path(),
        &[
            "train", "--env", "signal", "--config", "bad.toml", "--steps", "10",
        ],
    );
    assert!(!ok);
    assert!(err.contains("hiden"), "{err}");
    std::fs::write(tmp.path().join("bad2.toml"), "[enviro]\nx = 1\n").unwrap();
    let (ok, _, err) = smal(
        tmp.path(),
        &[
            "train",
            "--env",
            "signal",
            "--config",
            "bad2.toml",
            "--steps",
            "10",
        ],
    );
    assert!(!ok);
    assert!(err.contains("enviro"), "{err}");
}
