//! A model made to blow up (motors with a gear of 1e14): every episode ends (terminated, the
//! generic env's default for a non-finite state) at its
//! first step, counted in `episodes.csv`'s `physics_faults` column and in `smal eval`'s CSV,
//! warned about once per run with the episode and step, and training goes on to its budget.

mod common;

use common::{only_run, root, smal};

#[test]
fn a_model_that_blows_up_is_counted_warned_once_and_trained_through() {
    let tmp = tempfile::tempdir().unwrap();
    let model = root().join("tests/data/boom.xml");
    let (ok, stdout, stderr) = smal(
        tmp.path(),
        &[
            "train",
            "--env",
            model.to_str().unwrap(),
            "--steps",
            "40",
            "--out",
            "runs",
        ],
    );
    assert!(ok, "{stdout}\n{stderr}");
    assert_eq!(
        stderr.matches("warning: the physics blew up").count(),
        1,
        "{stderr}"
    );
    assert!(
        stderr.contains("episode 0 (it ended at env step 1)"),
        "{stderr}"
    );
    assert!(stdout.contains("done: 40 env steps"), "{stdout}");
    let run = only_run(&tmp.path().join("runs"));
    let csv = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "physics_faults").unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 40, "one step per episode");
    assert!(rows.iter().all(|r| r[col] == "1" && r[2] == "1"), "{csv}");
    // evaluation counts them too
    let (ok, stdout, stderr) = smal(
        tmp.path(),
        &[
            "eval",
            run.to_str().unwrap(),
            "--episodes",
            "2",
            "--out",
            "eval.csv",
        ],
    );
    assert!(ok, "{stderr}");
    assert!(stdout.contains("blew up in 2 of 2 episodes"), "{stdout}");
    let eval = std::fs::read_to_string(tmp.path().join("eval.csv")).unwrap();
    assert!(
        eval.lines().next().unwrap().ends_with(",physics_faults"),
        "{eval}"
    );
    assert!(eval.lines().skip(1).all(|l| l.ends_with(",1")), "{eval}");
}

#[test]
fn a_healthy_model_has_no_physics_faults() {
    let tmp = tempfile::tempdir().unwrap();
    let (ok, _, stderr) = smal(
        tmp.path(),
        &[
            "train", "--env", "multiant", "--steps", "120", "--out", "runs",
        ],
    );
    assert!(ok && !stderr.contains("blew up"), "{stderr}");
    let csv =
        std::fs::read_to_string(only_run(&tmp.path().join("runs")).join("episodes.csv")).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",physics_faults"));
}
