//! How a results folder was made (`run.json`): the ferret version and commit, the suite as
//! resolved (`suite.ron`) with its hash, and per invocation the command line, the machine,
//! the shard, start and end times and wall time. Written when a run starts and again when it
//! ends, so a killed run still says how it began.

use std::path::Path;
use std::time::{Instant, SystemTime};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use crate::suite::Suite;

/// File of the run metadata.
pub const META_FILE: &str = "run.json";
/// File of the suite as resolved (command-line overrides applied).
pub const SUITE_FILE: &str = "suite.ron";

/// The machine a run ran on.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Machine {
    /// Host name (`/etc/hostname`, or `HOSTNAME`).
    pub host: String,
    /// Cores the process may use.
    pub cores: usize,
    /// Operating system and architecture (`linux x86_64`).
    pub os: String,
    /// Kernel release, where `/proc` tells it.
    pub kernel: Option<String>,
    /// CPU model, where `/proc/cpuinfo` tells it.
    pub cpu: Option<String>,
}

impl Machine {
    /// This machine.
    pub fn this() -> Machine {
        let read = |p: &str| {
            std::fs::read_to_string(p)
                .ok()
                .map(|t| t.trim().to_string())
        };
        Machine {
            host: read("/etc/hostname")
                .or_else(|| std::env::var("HOSTNAME").ok())
                .unwrap_or_default(),
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            os: format!("{} {}", std::env::consts::OS, std::env::consts::ARCH),
            kernel: read("/proc/sys/kernel/osrelease"),
            cpu: read("/proc/cpuinfo").and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|m| m.trim().to_string())
            }),
        }
    }
}

/// One invocation that wrote into the folder (a resumed run adds one).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Invocation {
    /// `ferret` crate version.
    pub ferret_version: String,
    /// Git commit the binary was built from (empty when built outside a clone).
    pub commit: String,
    /// The process's command line.
    pub command_line: Vec<String>,
    /// Where it ran.
    pub machine: Machine,
    /// Slurm job and array task, when run by Slurm (`SLURM_JOB_ID`, `SLURM_ARRAY_TASK_ID`).
    pub slurm: Option<String>,
    /// The shard (`K/N`) it ran, if any.
    pub shard: Option<String>,
    /// Start, UTC (RFC 3339).
    pub started: String,
    /// End, UTC (RFC 3339); null while running or when killed.
    pub ended: Option<String>,
    /// Wall time, s; null while running.
    pub wall_s: Option<f64>,
    /// Episodes finished by this invocation.
    pub episodes_run: Option<usize>,
}

impl Invocation {
    /// This process, starting now.
    pub fn begin(shard: Option<String>) -> Invocation {
        Invocation {
            ferret_version: env!("CARGO_PKG_VERSION").to_string(),
            commit: env!("FERRET_COMMIT").to_string(),
            command_line: std::env::args().collect(),
            machine: Machine::this(),
            slurm: std::env::var("SLURM_JOB_ID").ok().map(|job| {
                match std::env::var("SLURM_ARRAY_TASK_ID") {
                    Ok(task) => format!("job {job} task {task}"),
                    Err(_) => format!("job {job}"),
                }
            }),
            shard,
            started: utc_now(),
            ended: None,
            wall_s: None,
            episodes_run: None,
        }
    }
}

/// The contents of `run.json`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct RunMeta {
    /// Suite name.
    pub suite: String,
    /// Suite seed (the intervals' bootstrap seed).
    pub seed: u64,
    /// The suite's results hash (`suite.hash`).
    pub suite_hash: String,
    /// Every invocation, oldest first.
    pub invocations: Vec<Invocation>,
}

/// UTC time as RFC 3339 with seconds.
pub fn utc_now() -> String {
    humantime::format_rfc3339_seconds(SystemTime::now()).to_string()
}

/// An invocation being recorded: [`RunRecord::finish`] writes its end.
pub struct RunRecord {
    path: std::path::PathBuf,
    meta: RunMeta,
    started: Instant,
}

impl RunRecord {
    /// Writes `suite.ron` and adds a started invocation to `run.json` in `dir` (keeping the
    /// earlier ones).
    pub fn start(dir: &Path, suite: &Suite, shard: Option<String>) -> Result<RunRecord> {
        let suite_path = dir.join(SUITE_FILE);
        let text = ron::ser::to_string_pretty(suite, ron::ser::PrettyConfig::default())
            .context("cannot write the suite as RON")?;
        std::fs::write(&suite_path, text)
            .with_context(|| format!("{}: cannot write", suite_path.display()))?;
        let path = dir.join(META_FILE);
        let hash = crate::run_folder::suite_hash(suite);
        // A damaged record must not stop a resume: it is kept aside and a new one begun.
        let old = read(dir).unwrap_or_else(|e| {
            let aside = path.with_extension("json.damaged");
            eprintln!(
                "warning: {e:#}; kept as {} and a new record begun",
                aside.display()
            );
            let _ = std::fs::rename(&path, &aside);
            None
        });
        let mut meta = old.unwrap_or(RunMeta {
            suite: suite.name.clone(),
            seed: suite.seed,
            suite_hash: hash.clone(),
            invocations: Vec::new(),
        });
        meta.suite_hash = hash;
        meta.invocations.push(Invocation::begin(shard));
        let record = RunRecord {
            path,
            meta,
            started: Instant::now(),
        };
        record.write()?;
        Ok(record)
    }

    /// Records the end of the invocation and the episodes it finished.
    pub fn finish(mut self, episodes_run: usize) -> Result<()> {
        let wall = self.started.elapsed().as_secs_f64();
        if let Some(last) = self.meta.invocations.last_mut() {
            last.ended = Some(utc_now());
            last.wall_s = Some((wall * 1000.0).round() / 1000.0);
            last.episodes_run = Some(episodes_run);
        }
        self.write()
    }

    fn write(&self) -> Result<()> {
        write(&self.path, &self.meta)
    }
}

/// Writes `run.json` (through a temporary file, so a reader never sees half of it).
pub fn write(path: &Path, meta: &RunMeta) -> Result<()> {
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(meta)?)
        .and_then(|_| std::fs::rename(&tmp, path))
        .with_context(|| format!("{}: cannot write", path.display()))
}

/// Reads `run.json` of a folder; `None` when there is none.
pub fn read(dir: &Path) -> Result<Option<RunMeta>> {
    let path = dir.join(META_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => serde_json::from_str(&text)
            .map(Some)
            .with_context(|| format!("{}: not a run record", path.display())),
        Err(_) => Ok(None),
    }
}
