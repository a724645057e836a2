//! `smal sweep`: a sweep file expands into stable, readable run names; bad keys and values are
//! refused naming the file and the key; a sweep run is the `smal train` run of its merged
//! config; a sweep killed mid-way (the whole process group, as a dying machine, or only the
//! sweep, leaving its children running) and started again ends with the same files, bit for
//! bit, as one that ran straight through; and the collected statistics are right.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use smal::sweep::collect::{t975, Stats};
use smal::sweep::{Status, Sweep, SweepFile};

mod common;
use common::smal;

fn sweep_text(steps: u64, axes: &str) -> String {
    format!(
        "steps = {steps}\n{}\n[axes]\nenv = \"signal\"\n{axes}\n",
        common::tiny_signal(200)
    )
}

fn parse(text: &str) -> smal::sweep::Result<Sweep> {
    let path = Path::new("/nowhere/table1.toml");
    Sweep::new(SweepFile::parse(path, text)?, PathBuf::from("/nowhere/out"))
}

fn names(s: &Sweep) -> Vec<String> {
    s.runs.iter().map(|r| r.name.clone()).collect()
}

#[test]
fn a_sweep_expands_into_the_product_with_stable_names() {
    let text = sweep_text(
        100,
        "seeds = [0, 2]\n\"smal.share_messages\" = [true, false]\nsmal.lambda = [0.0, 0.1]\n",
    );
    let s = parse(&text).unwrap();
    assert_eq!(
        names(&s),
        [
            "signal__smal__lambda=0.0__share_messages=true__seed=0",
            "signal__smal__lambda=0.0__share_messages=true__seed=2",
            "signal__smal__lambda=0.0__share_messages=false__seed=0",
            "signal__smal__lambda=0.0__share_messages=false__seed=2",
            "signal__smal__lambda=0.1__share_messages=true__seed=0",
            "signal__smal__lambda=0.1__share_messages=true__seed=2",
            "signal__smal__lambda=0.1__share_messages=false__seed=0",
            "signal__smal__lambda=0.1__share_messages=false__seed=2",
        ]
    );
    // the same names every time, and the quoted and nested spellings of a key are one axis
    let again = text.replace("smal.lambda", "\"smal.lambda\"");
    assert_eq!(names(&parse(&again).unwrap()), names(&s));
    // each run's merged config has its values over the base tables
    let r = &s.runs[5];
    let cfg: toml::Table = r.config_toml.parse().unwrap();
    assert_eq!(cfg["smal"]["lambda"].as_float(), Some(0.1));
    assert_eq!(cfg["smal"]["share_messages"].as_bool(), Some(true));
    assert_eq!(cfg["smal"]["hidden"].as_integer(), Some(16));
    assert_eq!(cfg["smal"]["pg"]["rollout"].as_integer(), Some(20));
    assert_eq!(cfg["env"]["n_agents"].as_integer(), Some(3));
    assert_eq!((r.seed, r.steps, r.algo), (2, 100, "smal"));
    // `[run]` says what the command line says
    assert_eq!(cfg["run"]["seed"].as_integer(), Some(2));
    assert_eq!(cfg["run"]["steps"].as_integer(), Some(100));

    // an axis on [smal] applies to SMAL's runs only; env and nested keys; names stay
    // directory-safe
    let text = sweep_text(
        100,
        "algo = [\"smal\", \"maddpg\"]\n\"smal.lambda\" = [0.0, 1e-5]\n\
         \"env.episode_len\" = [5, 7]\n\"smal.pg.rollout\" = [20]\n\"maddpg.hidden\" = [16]\n",
    )
    .replace("[smal]", "[maddpg]\nhidden = 8\nbatch = 8\n[smal]");
    let s = parse(&text).unwrap();
    assert_eq!(
        names(&s),
        [
            "signal__smal__episode_len=5__lambda=0.0__rollout=20__seed=0",
            "signal__smal__episode_len=5__lambda=1e-5__rollout=20__seed=0",
            "signal__smal__episode_len=7__lambda=0.0__rollout=20__seed=0",
            "signal__smal__episode_len=7__lambda=1e-5__rollout=20__seed=0",
            "signal__maddpg__episode_len=5__hidden=16__seed=0",
            "signal__maddpg__episode_len=7__hidden=16__seed=0",
        ]
    );
    for r in &s.runs {
        assert!(
            r.name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "._+=-".contains(c)),
            "{}",
            r.name
        );
    }
    let maddpg: toml::Table = s.runs[4].config_toml.parse().unwrap();
    assert_eq!(maddpg["maddpg"]["hidden"].as_integer(), Some(16));
    assert!(maddpg.get("smal").is_none());
    // two axes with the same last segment are named by their whole keys
    let text = sweep_text(
        100,
        "algo = [\"smal\", \"maddpg\"]\n\"smal.pg.clip\" = [0.2]\n\"maddpg.clip\" = [\"none\"]\n",
    )
    .replace("[smal]", "[maddpg]\nhidden = 8\nbatch = 8\n[smal]");
    assert_eq!(
        names(&parse(&text).unwrap()),
        [
            "signal__smal__smal.pg.clip=0.2__seed=0",
            "signal__maddpg__maddpg.clip=none__seed=0",
        ]
    );
}

#[test]
fn bad_keys_and_values_name_the_file_and_the_key() {
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "\"smal.lamda\" = [0.1]\n",
            "",
            &["axes.smal.lamda", "lamda"],
        ),
        (
            "\"smal.lambda\" = [-1.0]\n",
            "",
            &["axes.smal.lambda", "-1.0", "≥ 0"],
        ),
        ("smal.lambda = 0.1\n", "", &["axes.smal.lambda", "list"]),
        (
            "\"maddpg.batch\" = [8]\n",
            "",
            &["axes.maddpg.batch", "[maddpg]"],
        ),
        (
            "\"foo.bar\" = [1]\n",
            "",
            &["axes.foo.bar", "unknown table"],
        ),
        ("lambda = [1]\n", "", &["axes.lambda", "unknown axis"]),
        ("seeds = [1, 1]\n", "", &["axes.seeds", "twice"]),
        ("seeds = [-1]\n", "", &["axes.seeds", "-1"]),
        ("algo = \"ppo\"\n", "", &["axes.algo", "ppo"]),
        (
            "\"env.episode_len\" = [5, \"x\"]\n",
            "",
            &["axes.env.episode_len", "\"x\""],
        ),
        ("", "[slurm]\npartion = \"x\"\n", &["slurm.partion"]),
        ("", "[slurm]\ncpus_per_task = 0\n", &["slurm.cpus_per_task"]),
        ("", "[maddpg]\nbatch = 8\n", &["`maddpg`", "no algorithm"]),
    ];
    for (axes, more, expect) in cases {
        let text = format!("{}{more}", sweep_text(100, axes));
        let e = parse(&text).map(|_| ()).unwrap_err().to_string();
        assert!(e.contains("/nowhere/table1.toml"), "{axes}{more}: {e}");
        for x in *expect {
            assert!(e.contains(x), "{axes}{more}: expected {x:?} in {e}");
        }
    }
    // top-level mistakes
    for (text, expect) in [
        ("seeds = [1]\nsteps = 5\n", "`seeds`"),
        ("steps = 5\nbudget = 3\n", "`budget`"),
        ("[axes]\nenv = \"signal\"\n", "`steps`"),
        ("steps = 0\n", "`steps`"),
    ] {
        let e = parse(text).map(|_| ()).unwrap_err().to_string();
        assert!(
            e.contains(expect) && e.contains("table1.toml"),
            "{text}: {e}"
        );
    }
    // through the CLI: exit status 1, one line naming the file and the key
    let tmp = tempfile::tempdir().unwrap();
    common::write(
        tmp.path(),
        "bad.toml",
        &sweep_text(10, "\"smal.lamda\" = [1.0]\n"),
    );
    let (ok, _, err) = smal(tmp.path(), &["sweep", "bad.toml", "--dry-run"]);
    assert!(
        !ok && err.contains("bad.toml") && err.contains("axes.smal.lamda"),
        "{err}"
    );
    assert!(!tmp.path().join("runs").exists());
}

#[test]
fn collected_statistics_are_students() {
    assert_eq!(t975(1), 12.706);
    assert_eq!(t975(30), 2.042);
    assert!((t975(31) - 2.0395).abs() < 1e-3, "{}", t975(31));
    assert!((t975(1000) - 1.9623).abs() < 1e-3, "{}", t975(1000));
    let s = Stats::of(&[1.0, 2.0, 3.0]).unwrap();
    assert_eq!((s.n, s.mean, s.std), (3, 2.0, Some(1.0)));
    assert!((s.ci95.unwrap() - 4.303 / 3f64.sqrt()).abs() < 1e-12);
    let one = Stats::of(&[5.0]).unwrap();
    assert_eq!((one.mean, one.std, one.ci95), (5.0, None, None));
    assert!(Stats::of(&[]).is_none());
}

// ---------------------------------------------------------------------------------------------
// a killed sweep, started again, ends as one that ran straight through

/// Env steps of each run of the kill tests: long enough that a kill lands inside a run.
const KILL_STEPS: u64 = 2000;

fn spawn_sweep(cwd: &Path, file: &str, out: &str, group: bool) -> Child {
    use std::os::unix::process::CommandExt;
    let mut c = Command::new(env!("CARGO_BIN_EXE_smal"));
    c.args([
        "sweep",
        file,
        "--out",
        out,
        "--jobs",
        "2",
        "--progress-every",
        "60",
    ])
    .current_dir(cwd)
    .stdin(Stdio::null())
    .stdout(Stdio::null())
    .stderr(Stdio::piped());
    if group {
        // its own process group, so that one signal kills the sweep and its runs
        c.process_group(0);
    }
    c.spawn().unwrap()
}

/// Waits until some run of `out` has a resume point and is not done: the moment to kill.
fn wait_for_a_checkpoint(out: &Path, sweep: &mut Child) {
    let clock = Instant::now();
    loop {
        let mid = std::fs::read_dir(out)
            .into_iter()
            .flatten()
            .flatten()
            .any(|e| {
                let d = e.path();
                !d.join("done").exists()
                    && std::fs::read_dir(&d)
                        .into_iter()
                        .flatten()
                        .flatten()
                        .any(|f| f.file_name().to_string_lossy().starts_with("ckpt_"))
            });
        if mid {
            return;
        }
        assert!(
            sweep.try_wait().unwrap().is_none(),
            "the sweep ended before any checkpoint was seen"
        );
        assert!(
            clock.elapsed() < Duration::from_secs(60),
            "no checkpoint in 60 s"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Each run's episodes.csv under `out`, by run name.
fn episodes(out: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(out)
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_dir())
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path().join("episodes.csv")).unwrap_or_default(),
            )
        })
        .collect();
    v.sort();
    v
}

fn finish(cwd: &Path, file: &str, out: &str) -> String {
    let (ok, stdout, err) = smal(
        cwd,
        &["sweep", file, "--out", out, "--progress-every", "60"],
    );
    assert!(ok, "{stdout}\n{err}");
    err
}

#[test]
fn a_killed_sweep_started_again_ends_bit_for_bit_as_one_run_straight_through() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    common::write(
        cwd,
        "kill.toml",
        &sweep_text(
            KILL_STEPS,
            "seeds = [0, 1]\n\"smal.share_messages\" = [true, false]\n",
        ),
    );
    finish(cwd, "kill.toml", "straight");
    let straight = episodes(&cwd.join("straight"));
    assert_eq!(straight.len(), 4);
    for (name, bytes) in &straight {
        let lines = bytes.iter().filter(|&&b| b == b'\n').count() as u64;
        assert_eq!(lines, 1 + KILL_STEPS / 5, "{name}");
    }

    // 1. the machine dies: the sweep and its runs are killed at once
    let mut sweep = spawn_sweep(cwd, "kill.toml", "killed", true);
    wait_for_a_checkpoint(&cwd.join("killed"), &mut sweep);
    let pgid = format!("-{}", sweep.id());
    let status = Command::new("kill")
        .args(["-KILL", "--", &pgid])
        .status()
        .unwrap();
    assert!(status.success());
    sweep.wait().unwrap();
    let s = Sweep::load(&cwd.join("kill.toml"), Some(&cwd.join("killed"))).unwrap();
    let partial: Vec<&str> = s
        .runs
        .iter()
        .filter(|r| s.status(r).unwrap() != Status::Done)
        .map(|r| r.name.as_str())
        .collect();
    assert!(!partial.is_empty(), "every run finished before the kill");
    let log = finish(cwd, "kill.toml", "killed");
    assert!(log.contains("resuming"), "{log}");
    let resumed = s
        .runs
        .iter()
        .filter(|r| {
            std::fs::read_to_string(s.dir(r).join("train.log"))
                .unwrap()
                .contains("resuming from")
        })
        .count();
    assert!(resumed >= 1, "no run resumed from a checkpoint:\n{log}");
    assert!(
        episodes(&cwd.join("killed")) == straight,
        "episodes differ after the kill"
    );

    // 2. only the sweep is killed: its runs go on, and the new sweep waits for them rather
    // than training them twice
    let mut sweep = spawn_sweep(cwd, "kill.toml", "orphans", false);
    wait_for_a_checkpoint(&cwd.join("orphans"), &mut sweep);
    sweep.kill().unwrap();
    sweep.wait().unwrap();
    let log = finish(cwd, "kill.toml", "orphans");
    assert!(
        log.contains("is being trained by another process")
            || log.contains("finished by another process"),
        "{log}"
    );
    assert!(
        episodes(&cwd.join("orphans")) == straight,
        "episodes differ"
    );

    // 3. a finished sweep started again trains nothing
    let log = finish(cwd, "kill.toml", "straight");
    assert!(log.contains("4 done already"), "{log}");
}

#[test]
fn a_sweep_run_is_the_train_run_of_its_config_and_its_directory_is_guarded() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    common::write(cwd, "one.toml", &sweep_text(300, "seeds = [3]\n"));
    finish(cwd, "one.toml", "out");
    let dir = cwd.join("out/signal__smal__seed=3");
    assert!(dir.join("done").exists() && dir.join("train.toml").exists());
    // the same run by hand, with its merged config
    let cfg = dir.join("train.toml");
    let (ok, out, err) = smal(
        cwd,
        &[
            "train",
            "--env",
            "signal",
            "--algo",
            "smal",
            "--config",
            cfg.to_str().unwrap(),
            "--seed",
            "3",
            "--steps",
            "300",
            "--out",
            "by_hand",
        ],
    );
    assert!(ok, "{out}\n{err}");
    let by_hand = common::only_run(&cwd.join("by_hand"));
    for f in ["episodes.csv", "config.toml", "ckpt_300.safetensors"] {
        assert!(
            std::fs::read(dir.join(f)).unwrap() == std::fs::read(by_hand.join(f)).unwrap(),
            "{f} differs"
        );
    }
    // --run-dir on a finished run does nothing; with another config it is refused
    let args = |seed: &str| {
        vec![
            "train".to_string(),
            "--run-dir".into(),
            dir.display().to_string(),
            "--env".into(),
            "signal".into(),
            "--config".into(),
            cfg.display().to_string(),
            "--seed".into(),
            seed.into(),
            "--steps".into(),
            "300".into(),
        ]
    };
    let run = |a: Vec<String>| {
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        smal(cwd, &a)
    };
    let (ok, out, _) = run(args("3"));
    assert!(ok && out.contains("done already"), "{out}");
    let (ok, _, err) = run(args("4"));
    assert!(!ok && err.contains("another config"), "{err}");
    // a changed sweep file (a key, or the budget) is refused before anything runs
    for changed in [
        sweep_text(300, "seeds = [3]\n").replace("hidden = 16", "hidden = 32"),
        sweep_text(400, "seeds = [3]\n"),
    ] {
        common::write(cwd, "one.toml", &changed);
        let (ok, _, err) = smal(cwd, &["sweep", "one.toml", "--out", "out"]);
        assert!(!ok && err.contains("train.toml"), "{err}");
    }
}

#[test]
fn the_example_sweep_files_expand() {
    let dir = common::root().join("configs/sweeps");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_some_and(|x| x == "toml") {
            let s = Sweep::load(&path, None).unwrap_or_else(|e| panic!("{e}"));
            assert!(!s.runs.is_empty(), "{}", path.display());
            n += 1;
        }
    }
    assert!(n >= 1);
    let t1 = Sweep::load(&dir.join("table1.toml"), None).unwrap();
    assert_eq!(t1.runs.len(), 36);
    assert_eq!(
        t1.runs[35].name,
        "multiant__smal__share_messages=true__share_rewards=true__seed=2"
    );
}

#[test]
fn run_files_survive_a_kill_in_the_middle_of_a_write_and_locks_are_seen() {
    use smal::record::metrics::CsvWriter;
    use smal::record::run_state::{self, RunLock};
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("episodes.csv");
    let header: Vec<String> = ["episode", "step", "team_return"]
        .map(String::from)
        .to_vec();
    // a kill cut the last row after "2,1" (its step would read 1, under the resume step)
    std::fs::write(&path, "episode,step,team_return\n0,5,1.5\n1,10,2.5\n2,1").unwrap();
    let mut w = CsvWriter::resume(&path, &header, "step", 12).unwrap();
    w.row(&["2".into(), "15".into(), "3.5".into()]).unwrap();
    assert_eq!(
        std::fs::read_to_string(&path).unwrap(),
        "episode,step,team_return\n0,5,1.5\n1,10,2.5\n2,15,3.5\n"
    );
    // the lock: seen while held, gone with its holder
    let dir = tmp.path();
    assert!(!run_state::is_locked(dir));
    let lock = RunLock::try_acquire(dir).unwrap().unwrap();
    assert!(run_state::is_locked(dir));
    assert!(RunLock::try_acquire(dir).unwrap().is_none());
    drop(lock);
    assert!(!run_state::is_locked(dir));
    // the done marker
    assert_eq!(run_state::read_done(dir).unwrap(), None);
    let done = run_state::Done {
        step: 15,
        episodes: 3,
        updates: 1,
    };
    run_state::write_done(dir, &done).unwrap();
    assert_eq!(run_state::read_done(dir).unwrap(), Some(done));
    run_state::clear_done(dir).unwrap();
    assert_eq!(run_state::read_done(dir).unwrap(), None);
}
