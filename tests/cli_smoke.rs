//! The `smal` binary end to end: `inspect` on the bundled ant, and bad input through the CLI
//! (one clear message naming the file, a non-zero exit, no hang, no MUJOCO_LOG.TXT).

mod common;

use std::path::Path;
use std::process::{Command, Output, Stdio};

fn smal(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_smal"))
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .output()
        .expect("run smal")
}

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn inspect_ant_shows_four_legs_of_two_actuators() {
    let out = smal(&common::root(), &["inspect", "models/ant.xml"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("agents (4, derived"), "{stdout}");
    for (k, acts) in [
        (1, "2 -> hip_1, actuator 3 -> ankle_1"),
        (4, "0 -> hip_4, actuator 1 -> ankle_4"),
    ] {
        let line = stdout
            .lines()
            .find(|l| l.contains(&format!("hip_{k},")) || l.contains(&format!("-> hip_{k}")))
            .unwrap_or_else(|| panic!("no agent line for leg {k}: {stdout}"));
        assert!(
            line.contains("2 actuators") && line.contains(acts),
            "{line}"
        );
    }
    assert!(
        stdout.contains("integrator RK4") && stdout.contains("timestep 0.01"),
        "{stdout}"
    );
}

#[test]
fn inspect_runs_from_any_directory_on_the_bundled_copy() {
    let dir = tempfile::tempdir().unwrap();
    let out = smal(dir.path(), &["inspect", "ant"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("models/ant.xml (bundled)"), "{stdout}");
}

/// Runs `smal inspect FILE` in a fresh folder and checks the failure is clean.
fn inspect_fails(name: &str, content: Option<&str>, expect: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    if let Some(c) = content {
        std::fs::write(dir.path().join(name), c).unwrap();
    }
    let out = smal(dir.path(), &["inspect", name]);
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(name), "{stderr}");
    for e in expect {
        assert!(stderr.contains(e), "expected {e:?} in {stderr}");
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!dir.path().join("MUJOCO_LOG.TXT").exists());
}

#[test]
fn inspect_a_missing_file() {
    inspect_fails("missing.xml", None, &["not a bundled model"]);
}

#[test]
fn inspect_malformed_xml() {
    inspect_fails("bad.xml", Some("<mujoco><worldbody>"), &["XML"]);
}

#[test]
fn inspect_a_schema_error() {
    inspect_fails(
        "schema.xml",
        Some("<mujoco><bogus/></mujoco>"),
        &["Schema violation"],
    );
}

#[test]
fn inspect_a_model_without_actuators() {
    inspect_fails(
        "passive.xml",
        Some("<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"),
        &["no actuators"],
    );
}

#[test]
fn inspect_with_a_bad_sidecar() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(common::ant_path(), dir.path().join("ant.xml")).unwrap();
    std::fs::write(
        dir.path().join("ant.agents.toml"),
        "[[agent]]\nname = \"x\"\njoints = [\"elbow\"]\n",
    )
    .unwrap();
    let out = smal(dir.path(), &["inspect", "ant.xml"]);
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("ant.agents.toml") && stderr.contains("elbow"),
        "{stderr}"
    );
}

#[test]
fn bench_physics_reports_both_rates() {
    let out = smal(
        &common::root(),
        &[
            "bench", "physics", "--steps", "500", "--rounds", "1", "--json",
        ],
    );
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    let json = stdout.lines().last().unwrap();
    let v: serde_json::Value = serde_json::from_str(json).unwrap();
    assert!(v["smal_steps_per_s"].as_f64().unwrap() > 0.0);
    assert!(v["testspeed_steps_per_s"].as_f64().unwrap() > 0.0);
    assert!(v["ratio"].as_f64().unwrap() > 0.0);
}

#[test]
fn bench_train_runs_only_the_methods_asked_for() {
    let out = smal(
        &common::root(),
        &[
            "bench",
            "train",
            "--env",
            "waterworld",
            "--algo",
            "maddpg",
            "--seconds",
            "0.3",
            "--json",
        ],
    );
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 1, "{stdout}");
    assert_eq!(runs[0]["algo"], "maddpg");
    assert!(runs[0]["env_steps_per_s"].as_f64().unwrap() > 0.0);
    assert!(runs[0]["machine_gemm_gflops"].as_f64().unwrap() > 0.0);
    let out = smal(&common::root(), &["bench", "train", "--algo", "ppo"]);
    let (_, stderr) = text(&out);
    assert!(!out.status.success());
    assert!(stderr.contains("ppo"), "{stderr}");
}

#[test]
fn rollout_records_and_replays_and_names_the_agent_of_a_bad_row() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("r.csv");
    let out = smal(
        dir.path(),
        &[
            "rollout",
            "--env",
            "multiant",
            "--episodes",
            "2",
            "--seed",
            "3",
            "--out",
            csv.to_str().unwrap(),
        ],
    );
    let (first, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    let spec = format!("actions:{}", csv.display());
    let out = smal(
        dir.path(),
        &[
            "rollout",
            "--env",
            "multiant",
            "--episodes",
            "2",
            "--seed",
            "3",
            "--policy",
            &spec,
        ],
    );
    let (second, _) = text(&out);
    assert!(out.status.success());
    // the replayed actions give the same returns
    assert_eq!(
        first.lines().next(),
        second
            .lines()
            .next()
            .map(|l| l.replace(&spec, "random"))
            .as_deref()
    );
    // the action columns are named by actuator, in the model's order
    let text_csv = std::fs::read_to_string(&csv).unwrap();
    let header = text_csv.lines().next().unwrap().to_string();
    assert!(
        header.starts_with("episode,t,agent,act/hip_4,act/ankle_4,act/hip_1,"),
        "{header}"
    );
    // a file without one actuator's column is refused, naming the actuator and its agent
    let mut bad = Vec::new();
    for line in text_csv.lines() {
        let mut f: Vec<&str> = line.split(',').collect();
        f.remove(3);
        bad.push(f.join(","));
    }
    std::fs::write(&csv, bad.join("\n")).unwrap();
    let out = smal(
        dir.path(),
        &["rollout", "--env", "multiant", "--policy", &spec],
    );
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr.contains("actuator \"hip_4\" (agent 3)"), "{stderr}");
}

#[test]
fn rollout_takes_a_train_config_with_or_without_an_env_table() {
    let dir = tempfile::tempdir().unwrap();
    let returns = |config: &str| {
        let path = dir.path().join("c.toml");
        std::fs::write(&path, config).unwrap();
        let out = smal(
            dir.path(),
            &[
                "rollout",
                "--env",
                "multiant",
                "--policy",
                "zero",
                "--episodes",
                "1",
                "--config",
                path.to_str().unwrap(),
            ],
        );
        let (stdout, stderr) = text(&out);
        assert!(out.status.success(), "{config}\n{stderr}");
        stdout
    };
    // a train config without [env] is the env's defaults, as `smal train` reads it
    let defaults = returns("[smal]\nlearner = \"ac\"\n");
    assert!(defaults.contains("length 500.0"), "{defaults}");
    // its [env] table, or a bare env config, is the env's config
    for config in [
        "[smal]\nlearner = \"ac\"\n[env]\nmax_steps = 7\n",
        "max_steps = 7\n",
    ] {
        let short = returns(config);
        assert!(short.contains("length 7.0"), "{config}: {short}");
    }
}

#[test]
fn rollout_on_an_unknown_env_lists_the_valid_names() {
    let out = smal(&common::root(), &["rollout", "--env", "pong"]);
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr.contains("waterworld")
            && stderr.contains("multiwalker")
            && stderr.contains("multiant"),
        "{stderr}"
    );
}

#[test]
fn sweep_lists_trains_collects_and_writes_a_slurm_script() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("tiny.toml"),
        "steps = 60\n[env]\nn_agents = 2\nepisode_len = 4\n\
         [smal]\nhidden = 8\nh_dim = 2\nm_dim = 2\ng_dim = 2\nwarmup = 10\nupdate_every = 10\n\
         batch = 4\nbuffer = 200\ncheckpoint_every = 20\npg = { rollout = 20 }\n\
         [axes]\nenv = \"signal\"\nseeds = [0, 1]\n\
         [slurm]\ntime = \"00:05:00\"\ncpus_per_task = 1\nextra = [\"--account=smal\"]\n",
    )
    .unwrap();
    let (a, b) = ("signal__smal__seed=0", "signal__smal__seed=1");
    // --dry-run lists the runs and writes nothing
    let out = smal(dir.path(), &["sweep", "tiny.toml", "--dry-run"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stdout.contains(&format!("pending  {a}")) && stdout.contains(b),
        "{stdout}"
    );
    assert!(stdout.contains("smal train --run-dir"), "{stdout}");
    assert!(!dir.path().join("runs").exists());
    // --slurm writes the job array script
    let out = smal(dir.path(), &["sweep", "tiny.toml", "--slurm"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    let sweep_dir = dir.path().join("runs/sweeps/tiny");
    let script = std::fs::read_to_string(sweep_dir.join("sweep.sbatch")).unwrap();
    assert!(stdout.contains("2 in its array"), "{stdout}");
    for want in [
        "#SBATCH --array=0-1\n",
        "#SBATCH --cpus-per-task=1\n",
        "#SBATCH --time=00:05:00\n",
        "#SBATCH --account=smal\n",
        &format!("0) RUN={a};"),
        "train --run-dir \"$DIR\"",
    ] {
        assert!(script.contains(want), "{want:?} not in\n{script}");
    }
    // trained here: every run done, the tables written
    let out = smal(dir.path(), &["sweep", "tiny.toml", "--jobs", "2"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("runs: 2 done, 0 running, 0 left"),
        "{stderr}"
    );
    assert!(stderr.contains("env steps 120/120"), "{stderr}");
    assert!(stdout.contains("sweep tiny: 2 runs (2 done)"), "{stdout}");
    let csv = std::fs::read_to_string(sweep_dir.join("sweep.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("name,status,env,algo,seed,budget,steps,episodes,final_return,eval_return,eval_episodes")
    );
    let row: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &row[..8],
        [a, "done", "signal", "smal", "0", "60", "60", "15"]
    );
    let groups = std::fs::read_to_string(sweep_dir.join("sweep_groups.csv")).unwrap();
    assert!(
        groups
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("signal__smal,signal,smal,2,2,"),
        "{groups}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sweep_dir.join("sweep.json")).unwrap())
            .unwrap();
    assert_eq!(json["groups"][0]["final_return"]["n"], 2);
    // with every run done, --slurm writes an empty array and --submit has nothing to send
    let out = smal(dir.path(), &["sweep", "tiny.toml", "--slurm", "--submit"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("nothing to submit"), "{stdout}");
    // --collect again after an eval: the eval column fills in
    let run_a = sweep_dir.join(a);
    let out = smal(
        dir.path(),
        &["eval", run_a.to_str().unwrap(), "--episodes", "3"],
    );
    assert!(out.status.success(), "{}", text(&out).1);
    let out = smal(dir.path(), &["sweep", "tiny.toml", "--collect"]);
    assert!(out.status.success(), "{}", text(&out).1);
    let csv = std::fs::read_to_string(sweep_dir.join("sweep.csv")).unwrap();
    let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    assert!(!row[9].is_empty() && row[10] == "3", "{csv}");
}

#[test]
fn plot_draws_the_curves_of_two_seeds_trained_here() {
    let dir = tempfile::tempdir().unwrap();
    let runs = dir.path().join("runs");
    // the waterworld preset's ac learner, updating from step 500 so that updates.csv has rows
    std::fs::write(dir.path().join("c.toml"), "[smal]\nwarmup = 500\n").unwrap();
    for seed in ["0", "1"] {
        let out = smal(
            dir.path(),
            &[
                "train",
                "--env",
                "waterworld",
                "--config",
                "c.toml",
                "--steps",
                "2500",
                "--seed",
                seed,
                "--out",
                runs.to_str().unwrap(),
            ],
        );
        assert!(out.status.success(), "{}", text(&out).1);
    }
    let figs = dir.path().join("figs");
    let out = smal(
        dir.path(),
        &[
            "plot",
            runs.to_str().unwrap(),
            "--out",
            figs.to_str().unwrap(),
            "--metric",
            "team_return",
            "--metric",
            "reward/food",
            "--metric",
            "entropy",
            "--smooth",
            "2",
        ],
    );
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stdout.contains("2 runs in 1 group:")
            && stdout.contains("waterworld · smal (2 seeds): seeds 0, 1"),
        "{stdout}"
    );
    for stem in ["team_return", "reward_food", "entropy"] {
        let png = std::fs::read(figs.join(format!("{stem}.png"))).unwrap();
        assert!(
            png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 5000,
            "{stem}.png"
        );
        let svg = std::fs::read_to_string(figs.join(format!("{stem}.svg"))).unwrap();
        assert!(
            svg.contains("env steps") && svg.contains("(2 seeds)"),
            "{stem}.svg"
        );
    }

    // a column that neither file has: exit 1, naming the column and the files
    let out = smal(
        dir.path(),
        &[
            "plot",
            runs.to_str().unwrap(),
            "--out",
            "x",
            "--metric",
            "reward/fod",
        ],
    );
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("\"reward/fod\"")
            && stderr.contains("episodes.csv")
            && stderr.contains("reward/food"),
        "{stderr}"
    );
}
