//! Slurm job scripts for a batch: an array job with one task per chunk (`aviary batch run DIR`,
//! which reads `SLURM_ARRAY_TASK_ID`) and a stitch job that waits for the whole array
//! (`--dependency=afterok`), plus `submit.sh`, which submits both and prints their job ids.
//!
//! Every path and name that reaches a script is a single shell word, quoted by `shlex` (a
//! project called `a; rm -rf ~` stays a name). Values that go into `#SBATCH` lines, which Slurm
//! reads without a shell, are checked against the characters Slurm accepts there; output files
//! are relative to the job's `--chdir`, so the batch folder's name never meets Slurm's `%`
//! filename patterns.

use super::chunk::{chunk_statuses, ChunkState};
use super::manifest::Batch;
use crate::io::write_atomic;
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// What `aviary batch slurm` is asked for.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    /// Time limit per chunk task, Slurm's format (`MM`, `HH:MM:SS`, `D-HH:MM`…).
    pub time: Option<String>,
    pub cpus: Option<u32>,
    /// Memory per chunk task, Slurm's format (`4G`, `800M`).
    pub mem: Option<String>,
    /// The aviary executable the jobs run (default: this one).
    pub aviary: Option<PathBuf>,
}

/// The scripts written.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmScripts {
    pub chunks: PathBuf,
    pub stitch: PathBuf,
    pub submit: PathBuf,
    /// The array indices submitted (the chunks not done yet), Slurm's `--array` syntax; `None`
    /// when every chunk is done and only the stitch job is submitted.
    pub array: Option<String>,
}

/// The job ids of a submission.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Submitted {
    pub array_job: Option<String>,
    pub stitch_job: String,
}

/// One shell word for `s` (refused if it holds a NUL, which no shell word can).
pub fn shell_quote(s: &str) -> Result<String> {
    shlex::try_quote(s)
        .map(|c| c.into_owned())
        .map_err(|_| Error::Usage(format!("{s:?} cannot be passed to a shell (it holds a NUL byte)")))
}

fn path_word(p: &Path) -> Result<String> {
    let s = p.to_str().ok_or_else(|| Error::Usage(format!("{} is not valid UTF-8", p.display())))?;
    shell_quote(s)
}

fn check_sbatch_value(flag: &str, value: &str, allowed: impl Fn(char) -> bool, example: &str) -> Result<()> {
    if value.is_empty() || !value.chars().all(allowed) {
        return Err(Error::Usage(format!("--{flag} '{value}' is not a Slurm value (e.g. {example})")));
    }
    Ok(())
}

/// Compresses sorted indices into Slurm's array syntax: `0-3,5,7-9`.
pub fn array_spec(indices: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let mut j = i;
        while j + 1 < indices.len() && indices[j + 1] == indices[j] + 1 {
            j += 1;
        }
        parts.push(if i == j { indices[i].to_string() } else { format!("{}-{}", indices[i], indices[j]) });
        i = j + 1;
    }
    parts.join(",")
}

/// Writes `slurm/chunks.sbatch`, `slurm/stitch.sbatch` and `slurm/submit.sh` for the batch in
/// `dir`; the array covers the chunks not done yet.
pub fn write_scripts(dir: &Path, options: &SlurmOptions) -> anyhow::Result<SlurmScripts> {
    let batch = Batch::open(dir)?;
    let layout = &batch.layout;
    let mut directives = Vec::new();
    if let Some(p) = &options.partition {
        check_sbatch_value("partition", p, |c| c.is_ascii_alphanumeric() || "_-.,".contains(c), "normal")?;
        directives.push(format!("#SBATCH --partition={p}"));
    }
    if let Some(t) = &options.time {
        check_sbatch_value("time", t, |c| c.is_ascii_digit() || ":-".contains(c), "1:00:00")?;
        directives.push(format!("#SBATCH --time={t}"));
    }
    if let Some(c) = options.cpus {
        if c == 0 {
            return Err(Error::Usage("--cpus must be at least 1".into()).into());
        }
        directives.push(format!("#SBATCH --cpus-per-task={c}"));
    }
    if let Some(m) = &options.mem {
        check_sbatch_value("mem", m, |c| c.is_ascii_alphanumeric(), "4G")?;
        directives.push(format!("#SBATCH --mem={m}"));
    }
    let aviary = match &options.aviary {
        Some(p) => std::path::absolute(p)?,
        None => std::env::current_exe()?,
    };
    let aviary_w = path_word(&aviary)?;
    let dir_w = path_word(&layout.dir)?;
    let pending: Vec<usize> =
        chunk_statuses(&batch).into_iter().filter(|s| s.state != ChunkState::Done).map(|s| s.index).collect();
    let array = (!pending.is_empty()).then(|| array_spec(&pending));
    std::fs::create_dir_all(&layout.logs_dir)?;
    let head = directives.join("\n");
    let chunks_path = layout.slurm_dir.join("chunks.sbatch");
    let stitch_path = layout.slurm_dir.join("stitch.sbatch");
    let submit_path = layout.slurm_dir.join("submit.sh");
    let chunks = format!(
        "#!/bin/bash\n{head}\n# One chunk of an aviary batch per array task (aviary reads SLURM_ARRAY_TASK_ID).\n\
         # Written by `aviary batch slurm`; submit with submit.sh.\nset -euo pipefail\n\
         exec {aviary_w} batch run {dir_w}\n"
    );
    let stitch = format!(
        "#!/bin/bash\n{head}\n# Stitches the chunks of an aviary batch once every array task succeeded.\n\
         set -euo pipefail\nexec {aviary_w} batch stitch {dir_w}\n"
    );
    let job_name: String = batch
        .manifest
        .project_name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '-' { c } else { '_' })
        .take(40)
        .collect();
    let chunks_w = path_word(&chunks_path)?;
    let stitch_w = path_word(&stitch_path)?;
    let chunks_name = shell_quote(&format!("aviary-{job_name}-chunks"))?;
    let stitch_name = shell_quote(&format!("aviary-{job_name}-stitch"))?;
    let mut submit = String::from(
        "#!/bin/bash\n# Submits an aviary batch: the chunk array, then the stitch job that waits for it.\n\
         # Prints array_job=ID and stitch_job=ID. Written by `aviary batch slurm`.\nset -euo pipefail\n",
    );
    match &array {
        Some(a) => {
            submit.push_str(&format!(
                "array_job=$(sbatch --parsable --array={a} --job-name={chunks_name} --chdir={dir_w} \
                 --output=logs/chunk-%a.out {chunks_w})\narray_job=${{array_job%%;*}}\necho \"array_job=$array_job\"\n\
                 stitch_job=$(sbatch --parsable --dependency=\"afterok:$array_job\" --job-name={stitch_name} \
                 --chdir={dir_w} --output=logs/stitch.out {stitch_w})\n"
            ));
        }
        None => {
            submit.push_str(&format!(
                "stitch_job=$(sbatch --parsable --job-name={stitch_name} --chdir={dir_w} --output=logs/stitch.out \
                 {stitch_w})\n"
            ));
        }
    }
    submit.push_str("stitch_job=${stitch_job%%;*}\necho \"stitch_job=$stitch_job\"\n");
    write_atomic(&chunks_path, chunks.as_bytes())?;
    write_atomic(&stitch_path, stitch.as_bytes())?;
    write_atomic(&submit_path, submit.as_bytes())?;
    #[cfg(unix)]
    for p in [&chunks_path, &stitch_path, &submit_path] {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o755))?;
    }
    Ok(SlurmScripts { chunks: chunks_path, stitch: stitch_path, submit: submit_path, array })
}

/// Runs `submit.sh` (which calls `sbatch`) and returns the job ids it printed.
pub fn submit(scripts: &SlurmScripts) -> anyhow::Result<Submitted> {
    let out = std::process::Command::new("bash")
        .arg(&scripts.submit)
        .output()
        .map_err(|e| Error::Usage(format!("cannot run bash for {}: {e}", scripts.submit.display())))?;
    if !out.status.success() {
        return Err(Error::Usage(format!(
            "submitting failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ))
        .into());
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let value = |key: &str| {
        text.lines().find_map(|l| l.strip_prefix(key).map(|v| v.trim().to_string())).filter(|v| !v.is_empty())
    };
    let stitch_job = value("stitch_job=")
        .ok_or_else(|| Error::Usage(format!("sbatch printed no stitch job id: {}", text.trim())))?;
    Ok(Submitted { array_job: value("array_job="), stitch_job })
}
