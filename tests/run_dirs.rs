//! Output directories of `smal train` and `smal sweep`: one that cannot be written is refused
//! before training starts, naming it; a run directory is never overwritten (`--run-dir` on
//! another run's directory, or on a directory with files that are no run's, is refused) and
//! `--force` removes a run directory's old run to start afresh.

use std::path::Path;

mod common;
use common::smal;

/// `smal train` of 100 steps with `seed` and the extra arguments `more`.
fn train(cwd: &Path, seed: &str, more: &[&str]) -> (bool, String, String) {
    let mut a = vec![
        "train", "--env", "signal", "--config", "c.toml", "--seed", seed, "--steps", "100",
    ];
    a.extend_from_slice(more);
    smal(cwd, &a)
}

/// Whether this process runs as root, for whom permission bits do not stop writes.
fn root(dir: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    let p = common::write(dir, "owner", "");
    std::fs::metadata(p).unwrap().uid() == 0
}

/// Every way to name an output directory refuses `bad` (a path that cannot be written in),
/// naming it, before anything trains.
fn refused_everywhere(cwd: &Path, bad: &str) {
    let sweep = format!(
        "steps = 20\n{}\n[axes]\nenv = \"signal\"\nseeds = [0]\n",
        common::tiny_signal(50)
    );
    common::write(cwd, "s.toml", &sweep);
    let cases: [(&str, Vec<&str>); 3] = [
        ("--out", vec!["train", "--out", bad]),
        ("--run-dir", vec!["train", "--run-dir", bad]),
        ("sweep --out", vec!["sweep", "s.toml", "--out", bad]),
    ];
    for (what, args) in cases {
        let (ok, out, err) = if args[0] == "train" {
            train(cwd, "0", &args[1..])
        } else {
            smal(cwd, &args)
        };
        assert!(!ok, "{what} {bad}: accepted\n{out}\n{err}");
        assert!(
            err.contains(&format!("cannot write in the directory {bad}")),
            "{what} {bad}: {err}"
        );
        // refused before anything ran: no run directory announced, no episode logged
        assert!(!out.contains("run directory"), "{what} {bad}: {out}");
        assert!(!err.contains("step "), "{what} {bad}: {err}");
        eprintln!("{what} {bad}: {}", err.trim());
    }
}

#[test]
fn an_output_directory_that_cannot_be_written_is_refused_before_training_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    common::write(cwd, "c.toml", &common::tiny_signal(50));
    // under a regular file: fails for everyone, root included
    common::write(cwd, "file.txt", "not a directory");
    refused_everywhere(cwd, "file.txt/runs");
    // a read-only directory: permission bits stop only other users than root
    if root(cwd) {
        eprintln!("running as root: the read-only directory case is skipped");
        return;
    }
    use std::os::unix::fs::PermissionsExt;
    let ro = cwd.join("ro");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    refused_everywhere(cwd, "ro");
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
    assert_eq!(std::fs::read_dir(&ro).unwrap().count(), 0);
}

#[test]
fn a_run_directory_is_never_overwritten_and_force_starts_afresh() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    common::write(cwd, "c.toml", &common::tiny_signal(50));
    let (ok, out, err) = train(cwd, "3", &["--run-dir", "r"]);
    assert!(ok, "{out}\n{err}");
    let log = common::write(&cwd.join("r"), "train.log", "a sweep's log\n");
    // another config in the same directory: refused, the run left as it was
    let before = std::fs::read(cwd.join("r/episodes.csv")).unwrap();
    let (ok, _, err) = train(cwd, "4", &["--run-dir", "r"]);
    assert!(!ok && err.contains("another config"), "{err}");
    assert!(std::fs::read(cwd.join("r/episodes.csv")).unwrap() == before);
    // --force: the old run removed, a fresh one in its place, other files kept
    let (ok, out, err) = train(cwd, "4", &["--run-dir", "r", "--force"]);
    assert!(ok, "{out}\n{err}");
    assert!(
        out.contains(
            "--force: removed the run in r (ckpt_100.safetensors, ckpt_50.safetensors, \
                      config.toml, done, episodes.csv, updates.csv)"
        ),
        "{out}"
    );
    assert!(std::fs::read_to_string(&log).unwrap() == "a sweep's log\n");
    let config = std::fs::read_to_string(cwd.join("r/config.toml")).unwrap();
    assert!(config.contains("seed = 4"), "{config}");
    let (ok, out, err) = train(cwd, "4", &["--run-dir", "r4"]);
    assert!(ok, "{out}\n{err}");
    for f in ["episodes.csv", "config.toml", "ckpt_100.safetensors"] {
        assert!(
            std::fs::read(cwd.join("r").join(f)).unwrap()
                == std::fs::read(cwd.join("r4").join(f)).unwrap(),
            "{f} differs from a fresh run's"
        );
    }
    // a directory that holds no run but other files: refused, with --force too, untouched
    std::fs::create_dir(cwd.join("notes")).unwrap();
    common::write(&cwd.join("notes"), "notes.txt", "mine\n");
    for more in [
        &["--run-dir", "notes"][..],
        &["--run-dir", "notes", "--force"],
    ] {
        let (ok, out, err) = train(cwd, "3", more);
        assert!(!ok, "{more:?}: accepted\n{out}\n{err}");
        assert!(
            err.contains("notes is not a run directory (it has no config.toml)")
                && err.contains("notes.txt"),
            "{more:?}: {err}"
        );
        eprintln!("{more:?}: {}", err.trim());
    }
    let left: Vec<_> = std::fs::read_dir(cwd.join("notes"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left, vec!["notes.txt"]);
    // an empty directory is a fresh run's; --force needs --run-dir
    std::fs::create_dir(cwd.join("empty")).unwrap();
    let (ok, out, err) = train(cwd, "3", &["--run-dir", "empty"]);
    assert!(ok && out.contains("(fresh)"), "{out}\n{err}");
    let (ok, _, err) = train(cwd, "3", &["--out", "runs", "--force"]);
    assert!(!ok && err.contains("--run-dir"), "{err}");
}

#[test]
fn a_runs_own_config_starts_that_run_again_and_flags_win_over_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::write(dir, "c.toml", &common::tiny_signal(1000));
    let (ok, _, err) = train(dir, "3", &["--out", "first"]);
    assert!(ok, "{err}");
    let first = common::only_run(&dir.join("first"));
    let saved = first.join("config.toml");
    let saved = saved.to_str().unwrap();
    // no flag: algo, env, seed and steps come from the file's [run]
    let (ok, _, err) = smal(dir, &["train", "--config", saved, "--out", "again"]);
    assert!(ok, "{err}");
    let again = common::only_run(&dir.join("again"));
    let name = again.file_name().unwrap().to_str().unwrap().to_string();
    assert!(name.starts_with("signal__smal__3__"), "{name}");
    let episodes = |d: &Path| std::fs::read_to_string(d.join("episodes.csv")).unwrap();
    assert_eq!(episodes(&again), episodes(&first));
    // a flag wins over [run]
    let (ok, _, err) = smal(
        dir,
        &[
            "train", "--config", saved, "--seed", "4", "--steps", "50", "--out", "other",
        ],
    );
    assert!(ok, "{err}");
    let other = common::only_run(&dir.join("other"));
    let name = other.file_name().unwrap().to_str().unwrap().to_string();
    assert!(name.starts_with("signal__smal__4__"), "{name}");
    let cfg: toml::Table = std::fs::read_to_string(other.join("config.toml"))
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(cfg["run"]["steps"].as_integer(), Some(50));
}
