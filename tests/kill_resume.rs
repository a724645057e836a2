//! Crash safety of `smal train`: a run killed with SIGKILL at moments drawn from a fixed seed
//! (one of them while a checkpoint is being written), and resumed with `--resume` after each
//! kill, ends with the same final checkpoint, `episodes.csv` and `updates.csv` (but for the
//! wall-clock `sps` column), byte for byte, as a run straight through; a truncated or
//! bit-flipped newest checkpoint makes `--resume` fall back to the previous one with a warning
//! naming the file and why, and still end equal; and a full disk (ENOSPC, from `/dev/full`)
//! stops the run with a clear message, leaving no partial checkpoint and the last one intact.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{smal, strip_sps};

const SEED: &str = "5";

/// `smal train` arguments of a run of `steps` into exactly `dir`.
fn train_args(dir: &Path, steps: u64) -> Vec<String> {
    train_args_in("--run-dir", dir, steps)
}

/// `smal train` arguments of a run of `steps` with `flag dir` (`--run-dir` or `--out`).
fn train_args_in(flag: &str, dir: &Path, steps: u64) -> Vec<String> {
    [
        "train",
        "--env",
        "signal",
        "--config",
        "c.toml",
        "--seed",
        SEED,
        "--steps",
        &steps.to_string(),
        flag,
        dir.to_str().unwrap(),
    ]
    .map(String::from)
    .to_vec()
}

fn run(cwd: &Path, args: &[String]) -> (bool, String, String) {
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    smal(cwd, &a)
}

/// `smal train --resume dir` (to the stored budget, or `steps`), as a child.
fn resume_args(dir: &Path, steps: Option<u64>) -> Vec<String> {
    let mut a = vec![
        "train".to_string(),
        "--resume".into(),
        dir.display().to_string(),
    ];
    if let Some(s) = steps {
        a.extend(["--steps".into(), s.to_string()]);
    }
    a
}

fn spawn(cwd: &Path, args: &[String]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_smal"))
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The files compared with the straight run: the final checkpoint, `episodes.csv`, and
/// `updates.csv` without `sps`.
fn outcome(dir: &Path, steps: u64) -> (Vec<u8>, Vec<u8>, String) {
    let read = |f: &str| std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    (
        read(&format!("ckpt_{steps}.safetensors")),
        read("episodes.csv"),
        strip_sps(&String::from_utf8(read("updates.csv")).unwrap()),
    )
}

/// Names of the checkpoint and temporary files in `dir`, sorted.
fn ckpt_files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("ckpt_") || n.ends_with(".tmp"))
        .collect();
    v.sort();
    v
}

fn assert_same(dir: &Path, straight: &(Vec<u8>, Vec<u8>, String), steps: u64, what: &str) {
    let got = outcome(dir, steps);
    assert!(got.0 == straight.0, "{what}: final checkpoints differ");
    assert!(got.1 == straight.1, "{what}: episodes.csv differs");
    assert!(got.2 == straight.2, "{what}: updates.csv differs");
}

/// The step of the last complete row of `dir/episodes.csv` (0 without one).
fn logged_step(dir: &Path) -> u64 {
    let Ok(text) = std::fs::read_to_string(dir.join("episodes.csv")) else {
        return 0;
    };
    let complete = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
    complete
        .lines()
        .skip(1)
        .last()
        .and_then(|l| l.split(',').nth(1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(0)
}

fn checkpoint_being_written(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .any(|e| {
            let n = e.file_name();
            let n = n.to_string_lossy();
            n.starts_with(".ckpt_") && n.ends_with(".tmp")
        })
}

/// splitmix64: the kill moments from a fixed seed.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// When to kill.
#[derive(Clone, Copy, Debug)]
enum Moment {
    /// once episodes.csv has a row at or after this env step
    Step(u64),
    /// as soon as a checkpoint's temporary file is seen (the write is under way), or at this
    /// env step at the latest (a write can be over between two looks)
    CheckpointWrite { by: u64 },
}

/// Waits for `moment` and kills `child` with SIGKILL; false if it ended first. The second
/// value says whether a checkpoint's temporary file was left (the kill cut a write).
fn kill_at(child: &mut Child, dir: &Path, moment: Moment) -> (bool, bool) {
    let clock = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return (false, false);
        }
        let now = match moment {
            Moment::Step(s) => logged_step(dir) >= s,
            Moment::CheckpointWrite { by } => {
                checkpoint_being_written(dir) || logged_step(dir) >= by
            }
        };
        if now {
            child.kill().unwrap(); // SIGKILL
            child.wait().unwrap();
            return (true, checkpoint_being_written(dir));
        }
        assert!(clock.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_micros(100));
    }
}

#[test]
fn a_run_started_with_out_is_locked_against_a_resume_from_another_process() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    common::write(cwd, "c.toml", &common::tiny_signal(200));
    let mut child = spawn(cwd, &train_args_in("--out", Path::new("runs"), 100_000_000));
    // the run's directory, once it has a resume point
    let clock = Instant::now();
    let dir = loop {
        let found = std::fs::read_dir(cwd.join("runs"))
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .find(|d| ckpt_files(d).iter().any(|n| n.ends_with(".safetensors")));
        if let Some(d) = found {
            break d;
        }
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        assert!(clock.elapsed() < Duration::from_secs(120), "no checkpoint");
        std::thread::sleep(Duration::from_millis(5));
    };
    // a short budget: were the lock missing, this resume would end, and the test fail,
    // instead of training into the directory for the child's whole budget
    let newest = |dir: &Path| {
        ckpt_files(dir)
            .iter()
            .filter_map(|n| {
                n.strip_prefix("ckpt_")?
                    .strip_suffix(".safetensors")?
                    .parse()
                    .ok()
            })
            .max()
            .unwrap_or(0u64)
    };
    let (ok, out, err) = run(cwd, &resume_args(&dir, Some(newest(&dir) + 200)));
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!ok, "a second trainer resumed a running run\n{out}");
    assert!(
        err.contains("another smal process is training") && err.contains(".lock"),
        "{err}"
    );
    // with its trainer gone, the run resumes (a little past its newest checkpoint)
    let (ok, out, err) = run(cwd, &resume_args(&dir, Some(newest(&dir) + 200)));
    assert!(ok, "{out}\n{err}");
}

/// Env steps of the kill run: 15 resume points.
const KILL_STEPS: u64 = 3000;

#[test]
fn a_run_killed_at_random_moments_and_resumed_ends_byte_for_byte_as_one_run_straight_through() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    common::write(cwd, "c.toml", &common::tiny_signal(200));
    let clock = Instant::now();
    let (ok, out, err) = run(cwd, &train_args(&cwd.join("straight"), KILL_STEPS));
    assert!(ok, "{out}\n{err}");
    let straight_secs = clock.elapsed().as_secs_f64();
    let straight = outcome(&cwd.join("straight"), KILL_STEPS);

    // the moments: 5 env steps drawn from a fixed seed, one in each fifth of the run after
    // the first resume point (a kill soon after a resume may land while it starts), and a
    // kill in the middle of a checkpoint write after the second
    let mut rng = 0x5eed_u64;
    let span = (KILL_STEPS - 300) / 5;
    let steps: Vec<u64> = (0..5)
        .map(|k| 250 + k * span + splitmix(&mut rng) % span)
        .collect();
    let mut moments: Vec<Moment> = steps.iter().map(|&s| Moment::Step(s)).collect();
    moments.insert(2, Moment::CheckpointWrite { by: steps[2] });
    eprintln!("kill moments: {moments:?}");

    let dir = cwd.join("killed");
    let clock = Instant::now();
    let mut child = spawn(cwd, &train_args(&dir, KILL_STEPS));
    let (mut kills, mut cut_writes, mut resumes) = (0, 0, 0);
    let mut logs = String::new();
    for m in moments {
        let (killed, cut) = kill_at(&mut child, &dir, m);
        if !killed {
            break;
        }
        kills += 1;
        cut_writes += usize::from(cut);
        eprintln!(
            "killed at {m:?}: episodes.csv at step {}, checkpoints {:?}",
            logged_step(&dir),
            ckpt_files(&dir)
        );
        let mut err = String::new();
        std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
        logs.push_str(&err);
        child = spawn(cwd, &resume_args(&dir, None));
        resumes += 1;
    }
    let out = child.wait_with_output().unwrap();
    logs.push_str(&String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{logs}");
    let killed_secs = clock.elapsed().as_secs_f64();
    eprintln!(
        "straight run {straight_secs:.2} s; killed {kills} times ({cut_writes} in a checkpoint \
         write), {resumes} resumes, {killed_secs:.2} s in all"
    );
    assert!(kills >= 5, "only {kills} kills landed before the run ended");
    assert!(logs.matches("resuming from").count() >= 3, "{logs}");
    // a kill never leaves a damaged checkpoint (atomic writes): no resume needed a fallback
    assert!(!logs.contains("warning"), "{logs}");
    assert!(dir.join("done").exists());
    assert_same(&dir, &straight, KILL_STEPS, "killed run");
    // the newest two resume points are kept, as in the straight run, and no temporary file
    assert_eq!(ckpt_files(&dir), ckpt_files(&cwd.join("straight")));
    assert_eq!(
        ckpt_files(&dir),
        vec!["ckpt_2800.safetensors", "ckpt_3000.safetensors"]
    );
}

// ---------------------------------------------------------------------------------------------
// a damaged newest checkpoint, and a full disk

const FULL: u64 = 2000;
/// The interrupted run's budget: a resume point, so its directory holds ckpt_800 and ckpt_1000.
const PART: u64 = 1000;

/// A copy of the files of `from` in `to`.
fn copy_dir(from: &Path, to: &Path) -> PathBuf {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
    to.to_path_buf()
}

/// The straight run to `FULL` and a run to `PART` in `cwd`.
fn fixtures(cwd: &Path) -> ((Vec<u8>, Vec<u8>, String), PathBuf) {
    common::write(cwd, "c.toml", &common::tiny_signal(200));
    let (ok, out, err) = run(cwd, &train_args(&cwd.join("straight"), FULL));
    assert!(ok, "{out}\n{err}");
    let part = cwd.join("part");
    let (ok, out, err) = run(cwd, &train_args(&part, PART));
    assert!(ok, "{out}\n{err}");
    assert_eq!(
        ckpt_files(&part),
        vec!["ckpt_1000.safetensors", "ckpt_800.safetensors"]
    );
    (outcome(&cwd.join("straight"), FULL), part)
}

#[test]
fn a_truncated_or_flipped_newest_checkpoint_makes_resume_fall_back_to_the_previous_one() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    let (straight, part) = fixtures(cwd);
    let newest = |dir: &Path| dir.join("ckpt_1000.safetensors");
    let bytes = std::fs::read(newest(&part)).unwrap();
    let header_end = 8 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    // cut short: a header that does not parse (cut inside it), a length mismatch (cut in the
    // data); one changed bit in the data (the tensors), found by the checksum alone
    let cases: [(&str, Vec<u8>, &str); 3] = [
        ("header", bytes[..header_end / 2].to_vec(), "truncated"),
        ("data", bytes[..bytes.len() - 100].to_vec(), "truncated"),
        (
            "flipped",
            {
                let mut b = bytes.clone();
                let at = header_end + (bytes.len() - header_end) / 2;
                b[at] ^= 0x10;
                b
            },
            "CRC-32",
        ),
    ];
    for (what, damaged, why) in cases {
        let dir = copy_dir(&part, &cwd.join(what));
        std::fs::write(newest(&dir), &damaged).unwrap();
        let (ok, out, err) = run(cwd, &resume_args(&dir, Some(FULL)));
        assert!(ok, "{what}:\n{out}\n{err}");
        let warning = err
            .lines()
            .find(|l| l.starts_with("warning: cannot resume from"))
            .unwrap_or_else(|| panic!("{what}: no warning in\n{err}"));
        assert!(
            warning.contains(&newest(&dir).display().to_string()) && warning.contains(why),
            "{what}: {warning}"
        );
        eprintln!("{what}: {warning}");
        assert!(
            err.contains(&format!(
                "resuming from {}",
                dir.join("ckpt_800.safetensors").display()
            )),
            "{what}: {err}"
        );
        assert_same(&dir, &straight, FULL, what);
    }
    // both resume points damaged: refused, naming both
    let dir = copy_dir(&part, &cwd.join("both"));
    for step in [800, 1000] {
        let p = dir.join(format!("ckpt_{step}.safetensors"));
        let b = std::fs::read(&p).unwrap();
        std::fs::write(&p, &b[..b.len() / 2]).unwrap();
    }
    let (ok, _, err) = run(cwd, &resume_args(&dir, Some(FULL)));
    assert!(!ok, "{err}");
    assert!(
        err.contains("no checkpoint to resume from")
            && err.contains("ckpt_800.safetensors")
            && err.contains("ckpt_1000.safetensors"),
        "{err}"
    );
}

#[test]
fn a_full_disk_stops_the_run_naming_the_file_and_leaves_the_last_checkpoint_intact() {
    // the kernel's ENOSPC without root: the checkpoint's temporary file is a link to
    // /dev/full, which every write fails with "No space left on device" (a link is no regular
    // file, so the clean-up of a killed run's temporary files at start leaves it)
    if !Path::new("/dev/full").exists() {
        eprintln!("skipped: no /dev/full here");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    let (straight, part) = fixtures(cwd);
    let dir = copy_dir(&part, &cwd.join("full"));
    let good = std::fs::read(dir.join("ckpt_1000.safetensors")).unwrap();
    std::os::unix::fs::symlink("/dev/full", dir.join(".ckpt_1200.safetensors.tmp")).unwrap();
    let (ok, out, err) = run(cwd, &resume_args(&dir, Some(FULL)));
    assert!(!ok, "{out}\n{err}");
    let message = err
        .lines()
        .find(|l| l.starts_with("error:"))
        .unwrap_or_else(|| panic!("no error line in\n{err}"));
    eprintln!("{message}");
    assert!(
        message.contains("no space left on device")
            && message.contains(&dir.join("ckpt_1200.safetensors").display().to_string())
            && message.contains(&format!("smal train --resume {}", dir.display())),
        "{message}"
    );
    // no partial checkpoint, no temporary file, the last one as it was
    assert_eq!(
        ckpt_files(&dir),
        vec!["ckpt_1000.safetensors", "ckpt_800.safetensors"]
    );
    assert!(std::fs::read(dir.join("ckpt_1000.safetensors")).unwrap() == good);
    // space again: the run goes on from its last checkpoint and ends as the straight one
    let (ok, out, err) = run(cwd, &resume_args(&dir, Some(FULL)));
    assert!(ok, "{out}\n{err}");
    assert!(
        err.contains("ckpt_1000.safetensors") && !err.contains("warning"),
        "{err}"
    );
    assert_same(&dir, &straight, FULL, "after the full disk");
}
