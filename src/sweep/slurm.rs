//! A sweep as a Slurm job array: one array task per run, each task the run's one `smal train
//! --run-dir …` command ([`Sweep::train_args`]), which starts it, resumes it from its last
//! checkpoint or does nothing if it is done, chosen when the task runs. Resubmitting the same
//! script after a node failure or a time-out therefore finishes the sweep; the array lists
//! only the runs that were not done when the script was written.
//!
//! Every path in the script is absolute (`SMAL`, the binary, and `SWEEP_DIR`, the sweep's
//! output directory; both can be overridden from the environment of `sbatch`), so the output
//! directory must be on a filesystem every node mounts at the same path.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::plan::{Status, Sweep};
use super::{io_err, Result, SweepError};

/// The resources of each array task: the sweep file's `[slurm]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmConfig {
    /// partition (`--partition`); none: the cluster's default
    pub partition: Option<String>,
    /// wall-clock limit of each task (`--time`) in Slurm's format (`MM`, `HH:MM:SS`,
    /// `D-HH:MM:SS`; default `24:00:00`). A task stopped by it resumes when resubmitted.
    pub time: String,
    /// CPU cores of each task (`--cpus-per-task`), also its rayon threads
    /// (`RAYON_NUM_THREADS`; default 2)
    pub cpus_per_task: usize,
    /// memory of each task (`--mem`, e.g. `16G`; default `4G`)
    pub mem: String,
    /// array tasks running at once (`--array=…%K`); none: as many as the cluster gives
    pub max_parallel: Option<usize>,
    /// the job's name (`--job-name`; default the sweep's name)
    pub job_name: Option<String>,
    /// more sbatch options, one per entry (`"--account=proj"`, `"--qos=long"`; a line that
    /// starts with `#SBATCH` is kept as it is)
    pub extra: Vec<String>,
    /// shell lines each task runs before `smal` (`module load …`, `cd …`)
    pub setup: Vec<String>,
}

impl Default for SlurmConfig {
    fn default() -> Self {
        SlurmConfig {
            partition: None,
            time: "24:00:00".into(),
            cpus_per_task: 2,
            mem: "4G".into(),
            max_parallel: None,
            job_name: None,
            extra: Vec::new(),
            setup: Vec::new(),
        }
    }
}

impl SlurmConfig {
    /// Parses the `[slurm]` table of the sweep file `path`: unknown keys and bad values are
    /// errors naming the key.
    pub fn from_table(path: &Path, table: toml::Table) -> Result<Self> {
        let bad = |key: &str, message: String| SweepError::Key {
            path: path.to_path_buf(),
            key: format!("slurm.{key}"),
            message,
        };
        let cfg: SlurmConfig =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    let message = e.message().trim().to_string();
                    let key = message.split('`').nth(1).unwrap_or("").to_string();
                    bad(&key, message)
                })?;
        if cfg.cpus_per_task == 0 {
            return Err(bad("cpus_per_task", "must be ≥ 1".into()));
        }
        if cfg.max_parallel == Some(0) {
            return Err(bad("max_parallel", "must be ≥ 1".into()));
        }
        for (key, v) in [("time", &cfg.time), ("mem", &cfg.mem)] {
            if v.trim().is_empty() {
                return Err(bad(key, "must not be empty".into()));
            }
        }
        let one_line = [
            ("time", Some(&cfg.time)),
            ("mem", Some(&cfg.mem)),
            ("partition", cfg.partition.as_ref()),
            ("job_name", cfg.job_name.as_ref()),
        ]
        .into_iter()
        .filter_map(|(k, v)| v.map(|v| (k, v)))
        .chain(cfg.extra.iter().map(|v| ("extra", v)))
        .chain(cfg.setup.iter().map(|v| ("setup", v)));
        for (key, v) in one_line {
            if v.contains('\n') || v.contains('\r') {
                return Err(bad(key, format!("{v:?}: one line per entry")));
            }
        }
        Ok(cfg)
    }
}

/// `s` quoted for a POSIX shell.
pub fn sh_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@%".contains(c))
    {
        return s.to_string();
    }
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Array indices as Slurm writes them: `0-3,5,7-9`.
fn index_ranges(idx: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut k = 0;
    while k < idx.len() {
        let mut j = k;
        while j + 1 < idx.len() && idx[j + 1] == idx[j] + 1 {
            j += 1;
        }
        parts.push(if j == k {
            idx[k].to_string()
        } else {
            format!("{}-{}", idx[k], idx[j])
        });
        k = j + 1;
    }
    parts.join(",")
}

/// The job-array script of `sweep`, with `program` the `smal` binary and `out` the sweep's
/// output directory (both absolute); `pending` are the array indices to run (the runs not
/// done).
pub fn script(sweep: &Sweep, program: &Path, out: &Path, pending: &[usize]) -> String {
    let cfg = &sweep.file.slurm;
    let q = |p: &Path| sh_quote(&p.display().to_string());
    let mut s = String::new();
    let name = cfg
        .job_name
        .clone()
        .unwrap_or_else(|| sweep.file.name.clone());
    s.push_str("#!/bin/bash\n");
    let file = std::path::absolute(&sweep.file.path).unwrap_or_else(|_| sweep.file.path.clone());
    s.push_str(&format!(
        "# The smal sweep `{name}` as a Slurm job array of {n} runs, written by\n\
         #   smal sweep {file} --slurm\n\
         # and submitted with `sbatch {script}`.\n\
         # Array task K trains run K of the table below in $SWEEP_DIR/RUN with\n\
         #   smal train --run-dir DIR --env ENV --algo ALGO --config DIR/train.toml \\\n\
         #       --seed SEED --steps STEPS\n\
         # which starts the run, resumes it from its last checkpoint, or does nothing when\n\
         # DIR/done exists: resubmit this script after a node failure or a time-out and the\n\
         # sweep goes on where it stopped. The array holds the runs not done when the script was\n\
         # written (`sbatch --array=0-{last} …` overrides). Gather the results with\n\
         #   smal sweep {file} --collect --out {out}\n",
        name = sweep.file.name,
        n = sweep.runs.len(),
        file = file.display(),
        script = out.join("sweep.sbatch").display(),
        last = sweep.runs.len().saturating_sub(1),
        out = out.display(),
    ));
    let mut array = index_ranges(pending);
    if let Some(k) = cfg.max_parallel {
        array.push_str(&format!("%{k}"));
    }
    s.push_str(&format!("#SBATCH --job-name={}\n", sh_quote(&name)));
    s.push_str(&format!("#SBATCH --array={array}\n"));
    s.push_str(&format!("#SBATCH --cpus-per-task={}\n", cfg.cpus_per_task));
    s.push_str(&format!("#SBATCH --mem={}\n", cfg.mem));
    s.push_str(&format!("#SBATCH --time={}\n", cfg.time));
    if let Some(p) = &cfg.partition {
        s.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    s.push_str(&format!(
        "#SBATCH --output={}\n",
        out.join("slurm").join("%A_%a.out").display()
    ));
    for line in &cfg.extra {
        let line = line.trim();
        if line.starts_with("#SBATCH") {
            s.push_str(&format!("{line}\n"));
        } else {
            s.push_str(&format!("#SBATCH {line}\n"));
        }
    }
    s.push_str("\nset -euo pipefail\n");
    s.push_str(&format!("SMAL=\"${{SMAL:-{}}}\"\n", q(program)));
    s.push_str(&format!("SWEEP_DIR=\"${{SWEEP_DIR:-{}}}\"\n", q(out)));
    s.push_str(&format!(
        "# one rayon thread per core Slurm gives the task\n\
         export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-{}}}\"\n",
        cfg.cpus_per_task
    ));
    for line in &cfg.setup {
        s.push_str(&format!("{line}\n"));
    }
    s.push_str(
        "\ncase \"${SLURM_ARRAY_TASK_ID:?run this script with sbatch, as an array task}\" in\n",
    );
    for (k, run) in sweep.runs.iter().enumerate() {
        s.push_str(&format!(
            "  {k}) RUN={}; ENV={}; ALGO={}; SEED={}; STEPS={} ;;\n",
            sh_quote(&run.name),
            sh_quote(&run.env),
            sh_quote(run.algo),
            run.seed,
            run.steps
        ));
    }
    s.push_str("  *) echo \"no run for array task $SLURM_ARRAY_TASK_ID\" >&2; exit 1 ;;\nesac\n");
    s.push_str(
        "DIR=\"$SWEEP_DIR/$RUN\"\n\
         echo \"array task $SLURM_ARRAY_TASK_ID on $(hostname): $RUN\"\n\
         \"$SMAL\" train --run-dir \"$DIR\" --env \"$ENV\" --algo \"$ALGO\" \\\n    \
         --config \"$DIR/train.toml\" --seed \"$SEED\" --steps \"$STEPS\" 2>&1 | tee -a \"$DIR/train.log\"\n",
    );
    s
}

/// Writes the job-array script of `sweep` to `OUT/sweep.sbatch` (and makes the run
/// directories, and `OUT/slurm/` for the tasks' output), with `program` the `smal` binary.
/// Returns the script's path and the number of runs in its array (those not done).
pub fn write(sweep: &Sweep, program: &Path) -> Result<(PathBuf, usize)> {
    sweep.prepare()?;
    let out = std::path::absolute(&sweep.out).map_err(io_err(&sweep.out))?;
    let program = std::path::absolute(program).map_err(io_err(program))?;
    let logs = out.join("slurm");
    std::fs::create_dir_all(&logs).map_err(io_err(&logs))?;
    let mut pending = Vec::new();
    for (k, run) in sweep.runs.iter().enumerate() {
        if sweep.status(run)? != Status::Done {
            pending.push(k);
        }
    }
    let path = out.join("sweep.sbatch");
    let text = script(sweep, &program, &out, &pending);
    crate::record::atomic_write(&path, text.as_bytes())?;
    Ok((path, pending.len()))
}

/// Submits `script` with `sbatch --parsable` and returns the job id.
pub fn submit(script: &Path) -> Result<String> {
    let err = |message: String| SweepError::Process {
        program: "sbatch".into(),
        message,
    };
    let out = std::process::Command::new("sbatch")
        .arg("--parsable")
        .arg(script)
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| {
            err(format!(
                "cannot run sbatch ({e}): submit from a machine with Slurm's client commands"
            ))
        })?;
    if !out.status.success() {
        return Err(err(format!(
            "{} on {}: {}",
            out.status,
            script.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    // `--parsable` prints `jobid` or `jobid;cluster`
    let text = String::from_utf8_lossy(&out.stdout);
    let id = text.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() {
        return Err(err(format!("no job id in its output {text:?}")));
    }
    Ok(id)
}
