//! A study as a Slurm array job: `slurm/study.sbatch` runs shard
//! `$SLURM_ARRAY_TASK_ID` of N on each array task (`poolside study run
//! --shard i/N DIR`, all on the same study folder on the cluster's shared
//! filesystem), `slurm/merge.sbatch` gathers them (`poolside study merge
//! DIR`) once every shard succeeded (`--dependency=afterok:<array job>`).
//! See docs/studies-cluster.md.

use super::StudyError;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq)]
pub struct SlurmSettings {
    /// Array tasks (shards).
    pub shards: usize,
    /// Cores per array task (the shard's thread count).
    pub cpus_per_task: usize,
    /// Wall-time limit per task, `HH:MM:SS` (or any form sbatch takes).
    pub time: Option<String>,
    pub partition: Option<String>,
    /// The poolside the tasks run (absolute: the compute nodes do not
    /// share the login shell's PATH or working folder).
    pub binary: PathBuf,
    pub job_name: String,
}

/// The scripts written and the commands that submit them.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmScripts {
    pub study: PathBuf,
    pub merge: PathBuf,
    pub submit: PathBuf,
    /// The commands to type (also in `slurm/submit.sh`).
    pub commands: String,
}

/// A word for a shell script: single-quoted unless plainly safe.
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"/._-+:=@%,".contains(&b))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// An `#SBATCH` option's value: sbatch reads these lines itself (no
/// shell), taking double quotes around a value with spaces.
fn sbatch_value(s: &str) -> String {
    if s.contains([' ', '\t']) {
        format!("\"{s}\"")
    } else {
        s.to_string()
    }
}

fn check(s: &SlurmSettings) -> Result<(), StudyError> {
    if s.shards == 0 {
        return Err(StudyError::Settings("--shards must be at least 1".into()));
    }
    if s.cpus_per_task == 0 {
        return Err(StudyError::Settings(
            "--cpus-per-task must be at least 1".into(),
        ));
    }
    if let Some(t) = &s.time
        && !(t
            .bytes()
            .all(|b| b.is_ascii_digit() || b == b':' || b == b'-')
            && t.bytes().any(|b| b.is_ascii_digit()))
    {
        return Err(StudyError::Settings(format!(
            "--time '{t}': give a wall time such as 02:00:00 (HH:MM:SS) or 1-00:00:00"
        )));
    }
    for (what, v) in [
        ("--partition", s.partition.as_deref()),
        ("job name", Some(s.job_name.as_str())),
    ] {
        if let Some(v) = v
            && (v.is_empty() || v.contains(['\n', '\r', '"', ' ']))
        {
            return Err(StudyError::Settings(format!(
                "{what} '{v}' is not a Slurm name"
            )));
        }
    }
    Ok(())
}

/// Writes `dir/slurm/{study,merge}.sbatch` and `submit.sh` (`dir` should
/// be absolute: the scripts name it as the nodes see it).
pub fn write_scripts(dir: &Path, s: &SlurmSettings) -> Result<SlurmScripts, StudyError> {
    check(s)?;
    let sd = dir.join("slurm");
    std::fs::create_dir_all(&sd).map_err(|source| StudyError::Io {
        path: sd.clone(),
        source,
    })?;
    let d = dir.display().to_string();
    let logs = sd.display().to_string();
    let bin = shell_quote(&s.binary.display().to_string());
    let head = |name: &str, out: &str, array: bool| {
        let mut h = format!(
            "#!/bin/bash\n# Written by `poolside study … --slurm`; see docs/studies-cluster.md.\n#SBATCH --job-name={}\n",
            sbatch_value(name)
        );
        if array {
            h.push_str(&format!("#SBATCH --array=0-{}\n", s.shards - 1));
        }
        h.push_str("#SBATCH --ntasks=1\n");
        h.push_str(&format!("#SBATCH --cpus-per-task={}\n", s.cpus_per_task));
        if let Some(t) = &s.time {
            h.push_str(&format!("#SBATCH --time={t}\n"));
        }
        if let Some(p) = &s.partition {
            h.push_str(&format!("#SBATCH --partition={p}\n"));
        }
        h.push_str(&format!(
            "#SBATCH --output={}\n",
            sbatch_value(&format!("{logs}/{out}"))
        ));
        // A time limit sends SIGTERM first: poolside stops between
        // evaluations, keeps the finished ones, and a resubmission resumes.
        h.push_str("#SBATCH --signal=B:TERM@60\n");
        h.push_str("set -euo pipefail\n");
        h
    };
    let study = format!(
        "{}# Shard $SLURM_ARRAY_TASK_ID of {n}: the plan's evaluations whose index % {n} is it.\nexec {bin} study run --shard \"${{SLURM_ARRAY_TASK_ID}}/{n}\" --threads \"${{SLURM_CPUS_PER_TASK:-{c}}}\" {dq}\n",
        head(&s.job_name, "shard-%a.out", true),
        n = s.shards,
        c = s.cpus_per_task,
        dq = shell_quote(&d),
    );
    let merge = format!(
        "{}# Submit with --dependency=afterok:<the array job's id> (see submit.sh):\n# it checks every shard's evaluations, runs any later (adaptive) stages here,\n# and writes evaluations.csv, evaluations.jsonl and the summary.\nexec {bin} study merge --threads \"${{SLURM_CPUS_PER_TASK:-{c}}}\" {dq}\n",
        head(&format!("{}-merge", s.job_name), "merge.out", false),
        c = s.cpus_per_task,
        dq = shell_quote(&d),
    );
    let (sp, mp) = (sd.join("study.sbatch"), sd.join("merge.sbatch"));
    let commands = format!(
        "jobid=$(sbatch --parsable {})\nsbatch --dependency=afterok:\"${{jobid%%;*}}\" {}\n",
        shell_quote(&sp.display().to_string()),
        shell_quote(&mp.display().to_string())
    );
    let submit = sd.join("submit.sh");
    let store = |e: crate::files::StoreError| StudyError::Store(e.to_string());
    crate::files::write_atomic(&sp, study.as_bytes()).map_err(store)?;
    crate::files::write_atomic(&mp, merge.as_bytes()).map_err(store)?;
    crate::files::write_atomic(
        &submit,
        format!("#!/bin/bash\n# The array job, then the merge once every shard succeeded.\nset -euo pipefail\n{commands}").as_bytes(),
    )
    .map_err(store)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        for p in [&sp, &mp, &submit] {
            let _ = std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o755));
        }
    }
    Ok(SlurmScripts {
        study: sp,
        merge: mp,
        submit,
        commands,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripts_name_the_shard_the_folder_and_the_limits() {
        let dir = std::env::temp_dir().join(format!("poolside-slurm-unit-{}", std::process::id()));
        let s = SlurmSettings {
            shards: 4,
            cpus_per_task: 2,
            time: Some("01:30:00".into()),
            partition: Some("short".into()),
            binary: "/opt/poolside bin/poolside".into(),
            job_name: "poolside-sweep".into(),
        };
        let w = write_scripts(&dir, &s).unwrap();
        let study = std::fs::read_to_string(&w.study).unwrap();
        assert!(study.contains("#SBATCH --array=0-3\n"), "{study}");
        assert!(study.contains("#SBATCH --time=01:30:00\n"));
        assert!(study.contains("#SBATCH --partition=short\n"));
        assert!(study.contains("#SBATCH --cpus-per-task=2\n"));
        assert!(study.contains(
            "exec '/opt/poolside bin/poolside' study run --shard \"${SLURM_ARRAY_TASK_ID}/4\""
        ));
        assert!(study.contains(&shell_quote(&dir.display().to_string())));
        let merge = std::fs::read_to_string(&w.merge).unwrap();
        assert!(merge.contains("study merge") && !merge.contains("--array"));
        assert!(w.commands.contains("--dependency=afterok:"));
        let bad = SlurmSettings {
            time: Some("two hours".into()),
            ..s.clone()
        };
        assert!(write_scripts(&dir, &bad).is_err());
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
