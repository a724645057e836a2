//! MCAP recordings read back: with the mcap crate (channels, schemas, message counts, time
//! order, poses against a replay of the rollout CSV of the same seed), with the independent
//! Python `mcap` reader, and through the CLI (`smal record`, `smal eval --record` on a tiny
//! trained SMAL run, graph channels included).

mod common;

use serde_json::Value;
use smal::envs::registry::make;
use smal::envs::rollout::{rollout, ActionOrder, Policy};
use smal::envs::View;
use smal::visual::{record_rollout, McapRecorder, TOPICS};
use std::collections::BTreeMap;
use std::path::Path;

const ANT: &str = "max_steps = 30\n";
const WATER: &str = "max_cycles = 25\nn_pursuers = 3\n";

/// Every message of a file: (topic, schema name, log time, JSON).
fn messages(bytes: &[u8]) -> Vec<(String, String, u64, Value)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "jsonschema");
            assert_eq!(m.channel.message_encoding, "json");
            // every schema is a JSON Schema object named as the topic table says
            let s: Value = serde_json::from_slice(&schema.data).unwrap();
            assert_eq!(s["type"], "object");
            assert_eq!(s["title"], schema.name.as_str());
            (
                m.channel.topic.clone(),
                schema.name.clone(),
                m.log_time,
                serde_json::from_slice(&m.data).unwrap(),
            )
        })
        .collect()
}

/// Asserts the number of messages on each topic.
fn assert_counts(msgs: &[(String, String, u64, Value)], expected: &[(&str, usize)]) {
    for &(topic, n) in expected {
        assert_eq!(count(msgs, topic), n, "{topic}");
    }
}

fn count(msgs: &[(String, String, u64, Value)], topic: &str) -> usize {
    msgs.iter().filter(|m| m.0 == topic).count()
}

/// Records one random episode of `env` (config `cfg`) with seed 7; returns the file's bytes
/// and the CSV the recording run wrote.
fn record(dir: &Path, env: &str, cfg: &str, name: &str) -> (Vec<u8>, String) {
    let path = dir.join(name);
    let mut rec = McapRecorder::create(&path, &BTreeMap::new()).unwrap();
    let mut csv = Vec::new();
    record_rollout(
        make(env, Some(cfg)).unwrap(),
        &Policy::Random,
        1,
        7,
        Some(&mut csv),
        false,
        &mut [&mut rec],
    )
    .unwrap();
    (
        std::fs::read(&path).unwrap(),
        String::from_utf8(csv).unwrap(),
    )
}

/// The summary section: statistics, chunk indexes (zstd) and message indexes are there, and
/// its counts agree with the messages read.
fn check_summary(bytes: &[u8], n_messages: usize) {
    let summary = mcap::Summary::read(bytes)
        .unwrap()
        .expect("a summary section");
    let stats = summary.stats.as_ref().expect("statistics");
    assert_eq!(stats.message_count as usize, n_messages);
    assert!(!summary.chunk_indexes.is_empty());
    for c in &summary.chunk_indexes {
        assert_eq!(c.compression, "zstd");
        assert!(
            !c.message_index_offsets.is_empty(),
            "a chunk without message indexes"
        );
    }
    for ch in summary.channels.values() {
        let want = TOPICS.iter().find(|(t, _)| *t == ch.topic).unwrap().1;
        assert_eq!(ch.schema.as_ref().unwrap().name, want, "{}", ch.topic);
    }
}

fn assert_time_order(msgs: &[(String, String, u64, Value)]) {
    for w in msgs.windows(2) {
        assert!(
            w[0].2 <= w[1].2,
            "{} at {} after {} at {}",
            w[1].0,
            w[1].2,
            w[0].0,
            w[0].2
        );
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

#[test]
fn multiant_recording_reads_back_with_the_poses_of_a_csv_replay() {
    let dir = tempfile::tempdir().unwrap();
    let (bytes, csv) = record(dir.path(), "multiant", ANT, "ant.mcap");
    let msgs = messages(&bytes);
    check_summary(&bytes, msgs.len());
    assert_time_order(&msgs);

    // the tap changes nothing: a plain rollout of the same seed writes the same CSV
    let mut plain = Vec::new();
    let mut env = make("multiant", Some(ANT)).unwrap();
    rollout(env.as_mut(), &Policy::Random, 1, 7, Some(&mut plain)).unwrap();
    assert_eq!(csv, String::from_utf8(plain).unwrap());
    let steps = csv.lines().skip(1).count() / 4;
    assert!(
        (10..=30).contains(&steps),
        "{steps} steps (max_steps 30; the ant may fall)"
    );

    // channels and counts: one frame per reset and step, actions and rewards per step
    let frames = steps + 1;
    for (topic, n) in [
        ("/tf", frames),
        ("/episode", frames),
        ("/observations", frames),
        ("/alive", frames),
        ("/actions", steps),
        ("/rewards", steps),
        ("/scene", 1),
        ("/graph/edges", 0),
    ] {
        assert_eq!(count(&msgs, topic), n, "{topic}");
    }
    let scene = &msgs.iter().find(|m| m.0 == "/scene").unwrap().3;
    let entities = scene["entities"].as_array().unwrap();
    assert!(entities
        .iter()
        .any(|e| e["frame_id"] == "torso" && !e["spheres"].as_array().unwrap().is_empty()));
    assert!(entities.iter().any(|e| e["id"] == "geom/floor"));

    // replay the CSV's actions on a fresh env: every body's pose equals the /tf message's
    let csv_path = dir.path().join("ant.csv");
    std::fs::write(&csv_path, &csv).unwrap();
    // a robot's CSV names its action columns by actuator (`act/<name>`)
    let Policy::Actuators(by) = Policy::from_csv(&csv_path, ActionOrder::Agent).unwrap() else {
        panic!("a Multi-Ant rollout CSV names its actions by actuator")
    };
    let mut env = make("multiant", Some(ANT)).unwrap();
    let map = env.actuators().expect("Multi-Ant names its actuators");
    let columns = by.names.clone().expect("act/<actuator> columns");
    // agent `id`'s actions at step t, in its slot order
    let recorded = |t: usize, id: usize| -> Vec<f64> {
        let row = &by.steps[&(0, t)];
        map.slots[id]
            .iter()
            .map(|&k| {
                let c = columns.iter().position(|n| *n == map.names[k]).unwrap();
                row[c].expect("the agent's own columns are filled")
            })
            .collect()
    };
    env.reset(smal::envs::vec::copy_seed(7, 0)).unwrap();
    let tfs: Vec<&Value> = msgs.iter().filter(|m| m.0 == "/tf").map(|m| &m.3).collect();
    let actions: Vec<&Value> = msgs
        .iter()
        .filter(|m| m.0 == "/actions")
        .map(|m| &m.3)
        .collect();
    let mut compared = 0;
    for t in 0..frames {
        if t > 0 {
            let alive = env.last().alive.clone();
            let mut a = Vec::new();
            assert_eq!(actions[t - 1]["t"], t);
            for &id in &alive {
                let row = recorded(t, id as usize);
                // the recorded action is the CSV's
                let json: Vec<f64> = actions[t - 1][format!("agent_{id}")]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                assert!(json.iter().zip(&row).all(|(x, y)| close(*x, *y)));
                a.extend_from_slice(&row);
            }
            env.step(&a).unwrap();
        }
        let Some(View::Mujoco(v)) = env.view() else {
            panic!("multiant has a MuJoCo view")
        };
        let (xpos, xquat) = (v.data.xpos(), v.data.xquat());
        let list = tfs[t]["transforms"].as_array().unwrap();
        // bodies 1.. then the follow frame
        assert_eq!(list.len(), v.data.model().nbody());
        for (b, tf) in list.iter().take(v.data.model().nbody() - 1).enumerate() {
            let b = b + 1;
            let tr = &tf["translation"];
            let q = &tf["rotation"];
            for (k, key) in ["x", "y", "z"].iter().enumerate() {
                assert!(
                    close(tr[key].as_f64().unwrap(), xpos[3 * b + k]),
                    "t {t} body {b}"
                );
            }
            for (k, key) in ["w", "x", "y", "z"].iter().enumerate() {
                assert!(
                    close(q[key].as_f64().unwrap(), xquat[4 * b + k]),
                    "t {t} body {b}"
                );
            }
            compared += 1;
        }
    }
    assert_eq!(compared, frames * 13);
}

#[test]
fn waterworld_recording_has_the_discs_of_every_step() {
    let dir = tempfile::tempdir().unwrap();
    let (bytes, csv) = record(dir.path(), "waterworld", WATER, "ww.mcap");
    let msgs = messages(&bytes);
    check_summary(&bytes, msgs.len());
    assert_time_order(&msgs);
    let steps = csv.lines().skip(1).count() / 3;
    assert_eq!(steps, 25);
    for (topic, n) in [
        ("/scene", steps + 1),
        ("/tf", 0),
        ("/episode", steps + 1),
        ("/actions", steps),
        ("/rewards", steps),
    ] {
        assert_eq!(count(&msgs, topic), n, "{topic}");
    }
    // replay: the pursuers' discs sit where the env has them at each step
    let csv_path = dir.path().join("ww.csv");
    std::fs::write(&csv_path, &csv).unwrap();
    let Policy::Actions(recorded) = Policy::from_csv(&csv_path, ActionOrder::Agent).unwrap() else {
        unreachable!()
    };
    let mut env = make("waterworld", Some(WATER)).unwrap();
    env.reset(smal::envs::vec::copy_seed(7, 0)).unwrap();
    let scenes: Vec<&Value> = msgs
        .iter()
        .filter(|m| m.0 == "/scene")
        .map(|m| &m.3)
        .collect();
    for (t, scene) in scenes.iter().enumerate() {
        if t > 0 {
            let alive = env.last().alive.clone();
            let a: Vec<f64> = alive
                .iter()
                .flat_map(|&id| recorded[&(0, t, id)].clone())
                .collect();
            env.step(&a).unwrap();
        }
        let pursuers = scene["entities"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["id"] == "pursuer")
            .unwrap();
        let discs = pursuers["cylinders"].as_array().unwrap();
        let pos = env.positions();
        assert_eq!(discs.len(), pos.len());
        for (d, p) in discs.iter().zip(&pos) {
            let c = &d["pose"]["position"];
            assert!(close(c["x"].as_f64().unwrap(), p[0]) && close(c["y"].as_f64().unwrap(), p[1]));
        }
        assert_eq!(pursuers["texts"].as_array().unwrap().len(), 3);
    }
}

/// A Python interpreter with the `mcap` and `jsonschema` packages, in a venv under the target
/// directory made
/// on first use; `None` (with the reason) when PyPI cannot be reached.
fn python_with_mcap() -> Result<std::path::PathBuf, String> {
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("mcap-venv");
    let py = venv.join("bin/python");
    let has = |py: &Path| {
        std::process::Command::new(py)
            .args(["-c", "import mcap.reader, jsonschema"])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if has(&py) {
        return Ok(py);
    }
    let run = |cmd: &mut std::process::Command| {
        let out = cmd.output().map_err(|e| e.to_string())?;
        if out.status.success() {
            Ok(())
        } else {
            Err(String::from_utf8_lossy(&out.stderr).into_owned())
        }
    };
    run(std::process::Command::new("python3")
        .args(["-m", "venv"])
        .arg(&venv))
    .map_err(|e| format!("python3 -m venv failed: {e}"))?;
    run(std::process::Command::new(&py).args(["-m", "pip", "install", "-q", "mcap", "jsonschema"]))
        .map_err(|e| format!("pip install mcap jsonschema failed (is PyPI reachable?): {e}"))?;
    if has(&py) {
        Ok(py)
    } else {
        Err("the venv has no mcap package after pip install".into())
    }
}

#[test]
fn python_mcap_reads_the_same_messages() {
    let dir = tempfile::tempdir().unwrap();
    let (bytes, _) = record(dir.path(), "multiant", ANT, "ant.mcap");
    let msgs = messages(&bytes);
    let py = match python_with_mcap() {
        Ok(py) => py,
        Err(why) => {
            // the one case this test cannot check: no Python package index here
            if why.contains("pip install") {
                eprintln!("SKIPPED: the Python mcap reader is not available: {why}");
                return;
            }
            panic!("{why}");
        }
    };
    let script = r#"
import sys, json, collections
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    counts = collections.Counter()
    last = -1
    for schema, channel, message in r.iter_messages(log_time_order=False):
        json.loads(message.data)
        assert message.log_time >= last
        last = message.log_time
        counts[channel.topic + " " + schema.name] += 1
    total = r.get_summary().statistics.message_count
print(json.dumps({"total": total, "counts": counts}))
"#;
    let out = std::process::Command::new(&py)
        .args(["-c", script])
        .arg(dir.path().join("ant.mcap"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["total"].as_u64().unwrap() as usize, msgs.len());
    let mut ours = BTreeMap::new();
    for m in &msgs {
        *ours.entry(format!("{} {}", m.0, m.1)).or_insert(0u64) += 1;
    }
    let theirs: BTreeMap<String, u64> = v["counts"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, n)| (k.clone(), n.as_u64().unwrap()))
        .collect();
    assert_eq!(ours, theirs);
}

#[test]
fn smal_record_and_eval_record_keep_the_graph_of_a_trained_run() {
    let dir = tempfile::tempdir().unwrap();
    let (run, msgs) = tiny_waterworld_recording(
        dir.path(),
        "smal",
        "[smal]\nwarmup = 40\nhidden = 16\nbatch = 8\n",
    );
    let run = run.as_str();
    // 20 steps per episode: the graph of every step, with messages and lines
    assert_counts(
        &msgs,
        &[
            ("/graph/edges", 40),
            ("/graph/messages", 40),
            ("/graph/scene", 40),
            ("/episode", 42),
        ],
    );
    let edges = &msgs.iter().find(|m| m.0 == "/graph/edges").unwrap().3;
    assert_eq!(edges["weights"].as_array().unwrap().len(), 3);
    assert!(edges["from_1_to_0"].is_number());
    let sent = &msgs.iter().find(|m| m.0 == "/graph/messages").unwrap().3;
    assert!(!sent["agent_0"]["sent"].as_array().unwrap().is_empty());

    // eval --record: one file per episode, the same returns as a plain eval
    eval_is_unchanged_by_recording(dir.path(), run);
    for k in 0..2 {
        let file = dir.path().join(format!("recs/episode_{k}.mcap"));
        let msgs = messages(&std::fs::read(&file).unwrap());
        assert_eq!(count(&msgs, "/graph/edges"), 20, "{}", file.display());
        assert_eq!(msgs[0].2, 0, "each episode's file starts at time 0");
    }

    // a bad input is an error naming the problem, not a panic
    let (ok, _, err) = common::smal(dir.path(), &["record", run]);
    assert!(!ok && err.contains("nothing to write"), "{err}");
    let (ok, _, err) = common::smal(dir.path(), &["record", "no_such_run", "--out", "x.mcap"]);
    assert!(!ok && err.contains("no_such_run"), "{err}");
}

/// IC3Net's gated communication is its graph: every step's kernel K_ji = g_i·g_j/(n − 1)
/// becomes `/graph/edges` (so each weight is 0 or 1/(n − 1), and symmetric), with the hidden
/// states sent and received; recording does not change the evaluation.
#[test]
fn ic3net_records_its_gated_communication_as_the_graph() {
    let dir = tempfile::tempdir().unwrap();
    let (run, msgs) = tiny_waterworld_recording(
        dir.path(),
        "ic3net",
        "[ic3net]\nhidden = 8\nbatch_steps = 40\n",
    );
    assert_counts(
        &msgs,
        &[
            ("/graph/edges", 40),
            ("/graph/messages", 40),
            ("/graph/scene", 40),
        ],
    );
    let mut talked = false;
    for m in msgs.iter().filter(|m| m.0 == "/graph/edges") {
        let w = &m.3;
        for (i, j) in [(0, 1), (0, 2), (1, 2)] {
            let (a, b) = (
                &w[format!("from_{j}_to_{i}")],
                &w[format!("from_{i}_to_{j}")],
            );
            let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            assert_eq!(a, b, "the kernel is symmetric: {w}");
            assert!(a == 0.0 || (a - 0.5).abs() < 1e-6, "0 or 1/(n − 1): {w}");
            talked |= a > 0.0;
        }
    }
    // the untrained gate's p is near 1/2, on either side per agent: some pair talks
    assert!(talked, "no edge in 40 steps");
    let sent = &msgs.iter().find(|m| m.0 == "/graph/messages").unwrap().3;
    assert_eq!(sent["agent_0"]["sent"].as_array().unwrap().len(), 8);
    eval_is_unchanged_by_recording(dir.path(), &run);
}

/// Trains a tiny Waterworld run (3 pursuers, 20-step episodes) of `algo` with `table` in
/// `dir`, then records 2 episodes of seed 3 into `dir/ep.mcap`: the run's directory and the
/// recording's messages.
fn tiny_waterworld_recording(
    dir: &Path,
    algo: &str,
    table: &str,
) -> (String, Vec<(String, String, u64, Value)>) {
    std::fs::write(
        dir.join("c.toml"),
        format!("[env]\nmax_cycles = 20\nn_pursuers = 3\n{table}"),
    )
    .unwrap();
    let run = common::train_in(
        dir,
        80,
        &["--env", "waterworld", "--algo", algo, "--config", "c.toml"],
    );
    let run = run.to_str().unwrap().to_string();
    let (ok, out, err) = common::smal(
        dir,
        &[
            "record",
            &run,
            "--episodes",
            "2",
            "--seed",
            "3",
            "--out",
            "ep.mcap",
        ],
    );
    assert!(ok, "{err}");
    assert!(out.contains("recording ep.mcap: 2 episodes"), "{out}");
    let msgs = messages(&std::fs::read(dir.join("ep.mcap")).unwrap());
    assert_time_order(&msgs);
    (run, msgs)
}

/// `smal eval RUN` with and without `--record recs` (2 episodes, seed 3): the same return line;
/// and so with `--sample`, whose episodes are not the mean policy's.
fn eval_is_unchanged_by_recording(dir: &Path, run: &str) {
    let line = |extra: &[&str]| {
        let mut args = vec!["eval", run, "--episodes", "2", "--seed", "3"];
        args.extend_from_slice(extra);
        let (ok, out, err) = common::smal(dir, &args);
        assert!(ok, "{err}");
        out.lines()
            .find(|l| l.starts_with("return"))
            .unwrap()
            .to_string()
    };
    assert_eq!(line(&[]), line(&["--record", "recs"]));
    let sampled = line(&["--sample"]);
    assert_eq!(sampled, line(&["--sample", "--record", "recs_sampled"]));
    assert_ne!(sampled, line(&[]));
}

/// Foxglove's own schemas (its `@foxglove/schemas` npm package, fetched by
/// `scripts/foxglove_check.py`) accept every Foxglove-typed message smal writes: the ant's
/// transforms and geoms, and a trained Waterworld run's 2-D scene and graph lines; and the
/// check fails on a transform whose translation is not a vector.
#[test]
fn foxglove_schemas_accept_every_scene_and_transform_message() {
    let dir = tempfile::tempdir().unwrap();
    let (ant, _) = record(dir.path(), "multiant", ANT, "ant.mcap");
    let n_tf = count(&messages(&ant), "/tf");
    let ww = tempfile::tempdir().unwrap();
    tiny_waterworld_recording(
        ww.path(),
        "smal",
        "[smal]\nwarmup = 40\nhidden = 16\nbatch = 8\n",
    );
    let py = match python_with_mcap() {
        Ok(py) => py,
        Err(why) if why.contains("pip install") => {
            eprintln!("SKIPPED: the Python mcap and jsonschema packages are not available: {why}");
            return;
        }
        Err(why) => panic!("{why}"),
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/foxglove_check.py");
    let cache = Path::new(env!("CARGO_TARGET_TMPDIR")).join("foxglove-schemas");
    let check = |files: &[std::path::PathBuf]| {
        let out = std::process::Command::new(&py)
            .arg(&script)
            .arg("--cache")
            .arg(&cache)
            .args(files)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        (out.status.success(), text, err)
    };
    let (ok, out, err) = check(&[dir.path().join("ant.mcap"), ww.path().join("ep.mcap")]);
    if !ok && err.contains("urlopen") {
        eprintln!("SKIPPED: the npm registry is not reachable: {err}");
        return;
    }
    assert!(ok, "{out}\n{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert!(v["errors"].as_array().unwrap().is_empty(), "{out}");
    // the ant: transforms per frame and one scene; Waterworld: 2 episodes of 21 frames (the
    // plane's scene) and 40 graph scenes
    assert!(n_tf > 1);
    assert_eq!(
        v["checked"]["foxglove.FrameTransforms"], n_tf as u64,
        "{out}"
    );
    assert_eq!(v["checked"]["foxglove.SceneUpdate"], 1 + 42 + 40, "{out}");

    // a broken transform is caught
    let bad = dir.path().join("bad.mcap");
    let writer = format!(
        r#"
import json
from mcap.writer import Writer
with open({bad:?}, "wb") as f:
    w = Writer(f)
    w.start()
    s = w.register_schema("foxglove.FrameTransforms", "jsonschema", b"{{}}")
    c = w.register_channel("/tf", "json", s)
    t = {{"parent_frame_id": "world", "child_frame_id": "torso",
         "timestamp": {{"sec": 0, "nsec": 0}}, "translation": "up",
         "rotation": {{"x": 0, "y": 0, "z": 0, "w": 1}}}}
    w.add_message(c, 0, json.dumps({{"transforms": [t]}}).encode(), 0)
    w.finish()
"#
    );
    let out = std::process::Command::new(&py)
        .args(["-c", &writer])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (ok, out, _) = check(&[bad]);
    assert!(!ok && out.contains("translation"), "{out}");
}
