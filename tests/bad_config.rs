//! A corpus of broken config files, each given to `smal train` as a user would: every one is
//! refused before training starts, with the file, the line and the key in the message (and the
//! allowed range or the nearest known name), and nothing is left on disk.

mod common;

use common::{smal, write};

/// (file name, text, --algo, what the message must hold besides `NAME:LINE`)
const CORPUS: &[(&str, &str, &str, &[&str])] = &[
    // values TOML lets through
    (
        "nan.toml",
        "[smal]\nlambda = nan\n",
        "smal",
        &["nan.toml:2:", "smal.lambda", "not a finite number"],
    ),
    (
        "inf.toml",
        "[env]\nfood_reward = inf\n",
        "smal",
        &["inf.toml:2:", "env.food_reward", "not a finite number"],
    ),
    (
        "i64.toml",
        "[smal]\nbatch = 99999999999999999999\n",
        "smal",
        &["i64.toml:2:", "smal.batch", "64-bit"],
    ),
    // syntax
    (
        "dup.toml",
        "[smal]\nbatch = 1\nbatch = 2\n",
        "smal",
        &["dup.toml:3:", "duplicate key `batch`"],
    ),
    (
        "string.toml",
        "[smal]\nhidden = 8\nname = \"abc\n",
        "smal",
        &["string.toml:3:", "string"],
    ),
    // types and names
    (
        "type.toml",
        "[smal]\nbatch = \"250\"\n",
        "smal",
        &["type.toml:2:", "[smal] batch", "expected usize"],
    ),
    (
        "typo.toml",
        "[smal]\nhidden = 8\nbtach = 250\n",
        "smal",
        &["typo.toml:3:", "[smal] btach", "did you mean `batch`?"],
    ),
    (
        "nested.toml",
        "[smal.pg]\nrolout = 5\n",
        "smal",
        &[
            "nested.toml:2:",
            "[smal] pg.rolout",
            "did you mean `rollout`?",
        ],
    ),
    (
        "variant.toml",
        "[smal]\nlearner = \"acc\"\n",
        "smal",
        &["variant.toml:2:", "[smal] learner", "did you mean `ac`?"],
    ),
    (
        "table.toml",
        "[smla]\nbatch = 4\n",
        "smal",
        &["table.toml:1:", "[smla]", "did you mean [smal]?"],
    ),
    (
        "envkey.toml",
        "[env]\nmax_cyclez = 5\n",
        "smal",
        &[
            "envkey.toml:2:",
            "[env] max_cyclez",
            "did you mean `max_cycles`?",
        ],
    ),
    (
        "envneg.toml",
        "[env]\nmax_cycles = -5\n",
        "smal",
        &["envneg.toml:2:", "[env] max_cycles", "-5"],
    ),
    // ranges
    (
        "negative.toml",
        "[smal]\nlambda = -1.0\n",
        "smal",
        &["negative.toml:2:", "[smal] lambda", "≥ 0, got -1"],
    ),
    (
        "zero.toml",
        "[smal.pg]\nrollout = 0\n",
        "smal",
        &["zero.toml:2:", "[smal] pg.rollout", "≥ 1, got 0"],
    ),
    (
        "gamma.toml",
        "[smal]\ngamma = 1.5\n",
        "smal",
        &["gamma.toml:2:", "[smal] gamma", "[0, 1], got 1.5"],
    ),
    (
        "wide.toml",
        "[smal]\nhidden = 100000000\n",
        "smal",
        &["wide.toml:2:", "[smal] hidden", "at most 16384"],
    ),
    // keys that would do nothing
    (
        "anneal_nothing.toml",
        "[smal.pg]\nanneal_entropy = true\n",
        "smal",
        &[
            "anneal_nothing.toml:2:",
            "[smal] pg.anneal_entropy",
            "which is 0",
        ],
    ),
    (
        "until_alone.toml",
        "[smal.pg]\nanneal_entropy_until = 0.5\n",
        "smal",
        &[
            "until_alone.toml:2:",
            "[smal] pg.anneal_entropy_until",
            "only applies with",
        ],
    ),
    (
        "until.toml",
        "[smal.pg]\nentropy_coef = 0.001\nanneal_entropy = true\nanneal_entropy_until = 0\n",
        "smal",
        &["until.toml:4:", "[smal] pg.anneal_entropy_until", "(0, 1]"],
    ),
    (
        "clip_ramp_to_unclipped.toml",
        "[smal]\nreward_clip = 0\nreward_clip_start = 10\n",
        "smal",
        &[
            "clip_ramp_to_unclipped.toml:3:",
            "[smal] reward_clip_start",
            "which is 0",
        ],
    ),
    (
        "clip_ramp_unscaled.toml",
        "[smal]\nreward_scale = false\nreward_clip_start = 10\n",
        "smal",
        &[
            "clip_ramp_unscaled.toml:3:",
            "[smal] reward_clip_start",
            "only applies with `reward_scale = true`",
        ],
    ),
    (
        "clip_ramp_zero.toml",
        "[smal]\nreward_clip_start = 0\n",
        "smal",
        &[
            "clip_ramp_zero.toml:2:",
            "[smal] reward_clip_start",
            "positive",
        ],
    ),
    (
        "trpo_clip.toml",
        "[trpo]\nreward_clip = -1.0\n",
        "trpo",
        &["trpo_clip.toml:2:", "[trpo] reward_clip", "≥ 0"],
    ),
    (
        "ic3net_clip.toml",
        "[ic3net]\nreward_clip = -1.0\n",
        "ic3net",
        &["ic3net_clip.toml:2:", "[ic3net] reward_clip", "≥ 0"],
    ),
    // sizes memory cannot hold
    (
        "batch.toml",
        "[smal]\nlearner = \"ac\"\nbatch = 9223372036854775807\nwarmup = 10\n",
        "smal",
        &["batch.toml:3:", "[smal] batch", "at most buffer (500000)"],
    ),
    (
        "buffer.toml",
        "[smal]\nlearner = \"ac\"\nbuffer = 4611686018427387904\n",
        "smal",
        &[
            "buffer.toml:3:",
            "[smal] buffer",
            "MemTotal",
            "lower buffer",
        ],
    ),
    (
        "maddpg.toml",
        "[maddpg]\nbuffer = 4611686018427387904\n",
        "maddpg",
        &["maddpg.toml:2:", "[maddpg] buffer", "MemTotal"],
    ),
    (
        "trpo.toml",
        "[trpo]\nbatch = 4611686018427387904\n",
        "trpo",
        &["trpo.toml:2:", "[trpo] batch", "MemTotal"],
    ),
    (
        "ic3net.toml",
        "[ic3net]\nbatch_steps = 4611686018427387904\n",
        "ic3net",
        &["ic3net.toml:2:", "[ic3net] batch_steps", "MemTotal"],
    ),
];

#[test]
fn every_broken_config_is_refused_at_its_line_and_leaves_nothing_on_disk() {
    let tmp = tempfile::tempdir().unwrap();
    for (name, text, algo, want) in CORPUS {
        write(tmp.path(), name, text);
        let out = format!("runs_{name}");
        let (ok, stdout, stderr) = smal(
            tmp.path(),
            &[
                "train", "--algo", algo, "--config", name, "--steps", "50", "--out", &out,
            ],
        );
        assert!(!ok, "{name} was accepted:\n{stdout}");
        for w in *want {
            assert!(stderr.contains(w), "{name}: `{w}` not in\n{stderr}");
        }
        // one message, no panic, no backtrace
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
        assert!(
            !tmp.path().join(&out).exists(),
            "{name}: a run directory was made"
        );
        // --run-dir (what sweeps use) makes nothing either
        let dir = format!("rundir_{name}");
        let (ok, _, stderr) = smal(
            tmp.path(),
            &[
                "train",
                "--algo",
                algo,
                "--config",
                name,
                "--steps",
                "50",
                "--run-dir",
                &dir,
            ],
        );
        assert!(!ok && stderr.contains(want[0]), "{name}: {stderr}");
        assert!(!tmp.path().join(&dir).exists(), "{name}: {dir} was made");
    }
}

#[test]
fn a_missing_config_file_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let (ok, _, stderr) = smal(tmp.path(), &["train", "--config", "nope.toml"]);
    assert!(!ok && stderr.contains("cannot read nope.toml"), "{stderr}");
}

#[test]
fn a_sweep_with_a_non_finite_value_is_refused_at_its_line() {
    let tmp = tempfile::tempdir().unwrap();
    write(
        tmp.path(),
        "s.toml",
        "steps = 50\n[axes]\nseeds = [0]\n\"smal.lambda\" = [0.0, nan]\n",
    );
    let (ok, _, stderr) = smal(tmp.path(), &["sweep", "s.toml", "--out", "o"]);
    assert!(!ok, "{stderr}");
    assert!(
        stderr.contains("s.toml") && stderr.contains("line 4") && stderr.contains("not a finite"),
        "{stderr}"
    );
    assert!(!tmp.path().join("o").exists());
}
