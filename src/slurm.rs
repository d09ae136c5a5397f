//! `ferret slurm`: a Slurm array job running one shard per task (`--shard $SLURM_ARRAY_TASK_ID/N`)
//! and a merge job that waits for all of them (`--dependency=afterok`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::cli::SlurmArgs;

/// The scripts written and the command that submits them.
#[derive(Debug, Clone)]
pub struct SlurmScripts {
    /// The array job (one task per shard).
    pub array: PathBuf,
    /// The merge job.
    pub merge: PathBuf,
    /// One shell command submitting the array job, then the merge job after it.
    pub submit: String,
}

/// A word for `sh`: single-quoted unless plainly safe.
fn quote(word: &str) -> String {
    if !word.is_empty()
        && word
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,".contains(c))
    {
        word.to_string()
    } else {
        format!("'{}'", word.replace('\'', r"'\''"))
    }
}

/// An absolute path (relative ones against the working folder), so jobs may start anywhere.
fn absolute(path: &Path) -> Result<PathBuf> {
    Ok(if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir()?.join(path)
    })
}

/// Writes `array.sbatch`, `merge.sbatch` and `submit.sh` into `args.out`.
pub fn scripts(args: &SlurmArgs) -> Result<SlurmScripts> {
    // A suite that does not load is an error here, not in N jobs on the cluster.
    let suite = crate::suite::Suite::load(&args.suite)?;
    let out = absolute(&args.out)?;
    std::fs::create_dir_all(out.join("logs"))
        .with_context(|| format!("{}: cannot create", out.display()))?;
    let suite_arg = if Path::new(&args.suite).exists() {
        absolute(Path::new(&args.suite))?.display().to_string()
    } else {
        args.suite.clone()
    };
    let ferret = match &args.ferret {
        Some(p) => absolute(p)?,
        None => std::env::current_exe().context("cannot tell this binary's path")?,
    };
    let (n, ferret, out_s) = (
        args.shards,
        quote(&ferret.display().to_string()),
        out.display().to_string(),
    );
    let partition = args.partition.as_ref().map_or(String::new(), |p| {
        format!("#SBATCH --partition={}\n", quote(p))
    });
    let array = format!(
        "#!/bin/bash\n\
         # ferret: suite `{name}` in {n} shards, one array task each (written by `ferret slurm`).\n\
         #SBATCH --job-name=ferret-{name}\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task={cpus}\n\
         #SBATCH --time={time}\n\
         {partition}\
         #SBATCH --output={logs}/shard-%a.log\n\
         set -euo pipefail\n\
         exec {ferret} run {suite} --shard \"$SLURM_ARRAY_TASK_ID/{n}\" --out {shards}/\"$SLURM_ARRAY_TASK_ID\" --threads \"${{SLURM_CPUS_PER_TASK:-{cpus}}}\" --no-report\n",
        name = suite.name,
        last = n - 1,
        cpus = args.cpus,
        time = quote(&args.time),
        logs = quote(&format!("{out_s}/logs")),
        suite = quote(&suite_arg),
        shards = quote(&format!("{out_s}/shards")),
    );
    let shard_dirs: Vec<String> = (0..n)
        .map(|k| quote(&format!("{out_s}/shards/{k}")))
        .collect();
    let merge = format!(
        "#!/bin/bash\n\
         # ferret: merge the {n} shards of suite `{name}` once every array task has succeeded.\n\
         #SBATCH --job-name=ferret-{name}-merge\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --time={time}\n\
         {partition}\
         #SBATCH --output={log}\n\
         set -euo pipefail\n\
         exec {ferret} merge {merged} {dirs}\n",
        name = suite.name,
        time = quote(&args.time),
        log = quote(&format!("{out_s}/logs/merge.log")),
        merged = quote(&format!("{out_s}/merged")),
        dirs = shard_dirs.join(" "),
    );
    let array_path = out.join("array.sbatch");
    let merge_path = out.join("merge.sbatch");
    let submit = format!(
        "jid=$(sbatch --parsable {}) && sbatch --dependency=afterok:\"${{jid%%;*}}\" {}",
        quote(&array_path.display().to_string()),
        quote(&merge_path.display().to_string())
    );
    for (path, text) in [
        (&array_path, array),
        (&merge_path, merge),
        (
            &out.join("submit.sh"),
            format!("#!/bin/sh\nset -e\n{submit}\n"),
        ),
    ] {
        std::fs::write(path, text).with_context(|| format!("{}: cannot write", path.display()))?;
    }
    Ok(SlurmScripts {
        array: array_path,
        merge: merge_path,
        submit,
    })
}

/// `ferret slurm`: writes the scripts and prints the submit command.
pub fn write_scripts(args: &SlurmArgs) -> Result<()> {
    let s = scripts(args)?;
    println!(
        "wrote {} and {}; submit both with:\n{}",
        s.array.display(),
        s.merge.display(),
        s.submit
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_array_runs_one_shard_per_task_and_the_merge_waits_for_all() {
        let dir = tempfile::tempdir().unwrap();
        let args = SlurmArgs {
            suite: "smoke".into(),
            shards: 4,
            out: dir.path().join("job"),
            partition: Some("cpu".into()),
            time: "00:30:00".into(),
            cpus: 2,
            ferret: Some(PathBuf::from("/opt/ferret")),
        };
        let s = scripts(&args).unwrap();
        let array = std::fs::read_to_string(&s.array).unwrap();
        for line in [
            "#SBATCH --array=0-3",
            "#SBATCH --cpus-per-task=2",
            "#SBATCH --time=00:30:00",
            "#SBATCH --partition=cpu",
            "--shard \"$SLURM_ARRAY_TASK_ID/4\"",
            "exec /opt/ferret run smoke",
        ] {
            assert!(array.contains(line), "{line} not in\n{array}");
        }
        let merge = std::fs::read_to_string(&s.merge).unwrap();
        let out = dir.path().join("job").display().to_string();
        assert!(
            merge.contains(&format!(
                "merge {out}/merged {out}/shards/0 {out}/shards/1 {out}/shards/2 {out}/shards/3\n"
            )),
            "{merge}"
        );
        assert!(
            s.submit.contains("sbatch --dependency=afterok:"),
            "{}",
            s.submit
        );
        assert!(quote("a b'c") == r"'a b'\''c'");
    }
}
