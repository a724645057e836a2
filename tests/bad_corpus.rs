//! The corpus of broken inputs in `tests/data/bad/`: MJCF and URDF models, OBJ and STL meshes,
//! generic-env sidecars, train configs, sweep files and checkpoints, each with one defect.
//! Every file is given to the `smal` command a user would give it to; the command must fail
//! with an error (no panic, no signal) whose message holds what `cases.toml` expects: the file,
//! and the defect by name. Inputs around the defects (a good checkpoint, a model without its
//! broken sidecar) are checked to work, so each refusal is the defect's.

mod common;

use std::path::{Path, PathBuf};

/// One entry of `cases.toml`.
#[derive(serde::Deserialize)]
struct Case {
    /// the input, relative to `tests/data/bad/`
    file: String,
    /// more arguments for the command
    #[serde(default)]
    args: Vec<String>,
    /// what the error message must hold
    expect: Vec<String>,
}

#[derive(serde::Deserialize)]
struct Cases {
    case: Vec<Case>,
}

fn corpus() -> PathBuf {
    common::root().join("tests/data/bad")
}

fn cases() -> Vec<Case> {
    let text = std::fs::read_to_string(corpus().join("cases.toml")).unwrap();
    toml::from_str::<Cases>(&text).unwrap().case
}

/// The corpus copied into a fresh directory (commands write nothing into the repository).
fn copy() -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    copy_dir(&corpus(), tmp.path());
    tmp
}

fn copy_dir(from: &Path, to: &Path) {
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            std::fs::create_dir_all(&target).unwrap();
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// The command for `file` (by its folder); what it writes goes to `dir/out` (`out.csv`).
fn command(file: &str, dir: &Path) -> Vec<String> {
    let out = dir.join("out").display().to_string();
    let csv = format!("{out}.csv");
    let args: &[&str] = match file.split('/').next().unwrap() {
        "mjcf" | "urdf" | "mesh" | "sidecar" => &["inspect", file],
        "toml" => &["train", "--config", file, "--steps", "1", "--out", &out],
        "sweep" => &["sweep", file, "--dry-run", "--out", &out],
        "checkpoint" => &["eval", file, "--episodes", "1", "--out", &csv],
        other => panic!("{file}: no command for folder {other}/"),
    };
    args.iter().map(|a| a.to_string()).collect()
}

#[test]
fn every_broken_input_is_refused_with_its_reason() {
    let cases = cases();
    let tmp = copy();
    let mut failures = Vec::new();
    for c in &cases {
        let mut args = command(&c.file, tmp.path());
        args.extend(c.args.iter().cloned());
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let (ok, _, err) = common::smal(tmp.path(), &argv);
        let missing: Vec<&String> = c.expect.iter().filter(|e| !err.contains(*e)).collect();
        if ok || err.contains("panicked") || !err.starts_with("error: ") || !missing.is_empty() {
            failures.push(format!(
                "{} (smal {}): success {ok}, missing {missing:?}\n{err}",
                c.file,
                argv.join(" ")
            ));
        }
        for left in ["out", "out.csv"] {
            assert!(
                !tmp.path().join(left).exists(),
                "{}: the refused command left {left} behind",
                c.file
            );
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn the_corpus_is_large_and_every_input_has_a_case() {
    let cases = cases();
    assert!(cases.len() >= 60, "{} cases", cases.len());
    let listed: Vec<&str> = cases.iter().map(|c| c.file.as_str()).collect();
    let mut unlisted = Vec::new();
    for folder in [
        "mjcf",
        "urdf",
        "mesh",
        "sidecar",
        "toml",
        "sweep",
        "checkpoint",
    ] {
        let mut kinds = 0;
        for e in std::fs::read_dir(corpus().join(folder)).unwrap() {
            let name = e.unwrap().file_name().into_string().unwrap();
            let file = format!("{folder}/{name}");
            // the files a case's input refers to: an included part, a mesh or sidecar beside
            // its model, the good checkpoint the broken ones were made from, their maker
            let stem = name.split('.').next().unwrap();
            let helper = name.ends_with(".part.xml")
                || ((name.ends_with(".obj")
                    || name.ends_with(".stl")
                    || name.ends_with(".agents.toml"))
                    && listed.contains(&format!("{folder}/{stem}.xml").as_str()))
                || file == "checkpoint/good.safetensors"
                || file == "checkpoint/make.py";
            if listed.contains(&file.as_str()) {
                kinds += 1;
            } else if !helper {
                unlisted.push(file);
            }
        }
        assert!(kinds > 0, "{folder}/ holds no case");
    }
    assert!(
        unlisted.is_empty(),
        "inputs without a case in cases.toml: {unlisted:?}"
    );
}

#[test]
fn the_inputs_around_the_defects_work() {
    let tmp = copy();
    let dir = tmp.path();
    // the checkpoint the broken ones were made from evaluates
    let (ok, _, err) = common::smal(
        dir,
        &[
            "eval",
            "checkpoint/good.safetensors",
            "--episodes",
            "1",
            "--out",
            "good.csv",
        ],
    );
    assert!(ok, "{err}");
    // a sidecar case's model loads without its sidecar
    std::fs::remove_file(dir.join("sidecar/unknown_key.agents.toml")).unwrap();
    let (ok, out, err) = common::smal(dir, &["inspect", "sidecar/unknown_key.xml"]);
    assert!(ok, "{err}");
    assert!(out.contains("hip"), "{out}");
    // a mesh case's model loads with a good mesh
    let good_obj = std::fs::read_to_string(dir.join("mesh/obj_face_out_of_range.obj"))
        .unwrap()
        .replace("f 1 2 9\n", "");
    std::fs::write(dir.join("mesh/obj_face_out_of_range.obj"), good_obj).unwrap();
    let (ok, _, err) = common::smal(dir, &["inspect", "mesh/obj_face_out_of_range.xml"]);
    assert!(ok, "{err}");
}
