//! A smoke sweep through a real one-node Slurm cluster started on this machine
//! (`scripts/slurm_test.sh`: installs slurm-wlm and munge when missing, starts munged,
//! slurmctld and slurmd, submits with `smal sweep --slurm --submit`, collects, and compares
//! every run's episodes.csv with a local run of the same sweep, bit for bit). Skipped, with the
//! reason printed, only where the packages are missing and apt-get cannot install them.

use std::process::Command;

mod common;

#[test]
fn a_sweep_on_slurm_equals_the_same_sweep_run_here() {
    let clock = std::time::Instant::now();
    let out = Command::new("bash")
        .arg(common::root().join("scripts/slurm_test.sh"))
        .arg(env!("CARGO_BIN_EXE_smal"))
        .current_dir(common::root())
        .output()
        .expect("run scripts/slurm_test.sh");
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    match out.status.code() {
        Some(0) => {
            assert!(stdout.contains("OK: 4 runs"), "{stdout}\n{stderr}");
            eprintln!(
                "slurm smoke sweep: {:.1} s\n{}",
                clock.elapsed().as_secs_f64(),
                stdout.lines().last().unwrap_or("")
            );
        }
        Some(77) => eprintln!("skipped: {}", stderr.trim()),
        _ => panic!(
            "scripts/slurm_test.sh failed ({}):\n{stdout}\n{stderr}",
            out.status
        ),
    }
}
