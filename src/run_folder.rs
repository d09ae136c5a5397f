//! A results folder belongs to one suite and one run at a time: `suite.hash` records what the
//! results are of (the resolved suite and its selected strategies), `run.lock` which process
//! is writing them.

use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow};

use crate::suite::Suite;

/// File holding the hash of the suite a folder's results are of.
pub const HASH_FILE: &str = "suite.hash";
/// File present while a run writes the folder, holding its process id.
pub const LOCK_FILE: &str = "run.lock";

/// The results' identity of a suite: what decides its episodes and their results (name, seed,
/// scenes, house generator, episodes, categories, strategies with their parameters, task,
/// camera, domain gap and overrides), not how it is run (live episodes, renderer, threads).
/// FNV-1a 64 of their text.
pub fn suite_hash(suite: &Suite) -> String {
    let mut text = format!(
        "{:?}|{}|{:?}|{:?}|{}|{:?}|{:?}|{:?}|{:?}",
        suite.name,
        suite.seed,
        suite.scenes,
        suite.house,
        suite.episodes_per_scene,
        suite.goal_categories(),
        suite.strategies,
        suite.task,
        suite.camera().ok(),
    );
    // Written only when set, so folders of suites without them keep their hash.
    if suite.domain_gap != Default::default() {
        text.push_str(&format!("|{:?}", suite.domain_gap));
    }
    if suite.episodes != Default::default() {
        text.push_str(&format!("|{:?}", suite.episodes));
    }
    if !suite.overrides.is_empty() {
        text.push_str(&format!("|{:?}", suite.overrides));
    }
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// The claim of a run on a folder: released (the lock file removed) when dropped.
#[derive(Debug)]
pub struct RunClaim {
    lock: PathBuf,
}

impl Drop for RunClaim {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.lock);
    }
}

/// Whether a process with this id is alive (Linux `/proc`; elsewhere every lock counts as live).
fn alive(pid: u32) -> bool {
    if !Path::new("/proc/self").exists() {
        return true;
    }
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Claims `dir` for a run of `suite`: refuses a folder another live run is writing, and one
/// holding results of another suite or strategy selection; takes over a stale lock.
///
/// The lock appears with its process id already in it (a written file hard-linked into
/// place), so a second run starting at the same moment never reads an empty lock and takes
/// it for a dead run's.
pub fn claim(dir: &Path, suite: &Suite) -> Result<RunClaim> {
    std::fs::create_dir_all(dir).map_err(|e| anyhow!("{}: cannot create ({e})", dir.display()))?;
    let lock = dir.join(LOCK_FILE);
    let pid = std::process::id();
    let mine = dir.join(format!("{LOCK_FILE}.{pid}"));
    std::fs::write(&mine, pid.to_string())
        .map_err(|e| anyhow!("{}: cannot write ({e})", mine.display()))?;
    let linked = take_lock(dir, &mine, &lock);
    let _ = std::fs::remove_file(&mine);
    linked?;
    let claim = RunClaim { lock };
    check_hash(dir, suite)?;
    Ok(claim)
}

/// Links `mine` (a file holding this process's id) to `lock`, taking over a dead run's lock.
fn take_lock(dir: &Path, mine: &Path, lock: &Path) -> Result<()> {
    for _ in 0..2 {
        match std::fs::hard_link(mine, lock) {
            Ok(()) => return Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let holder = std::fs::read_to_string(lock).ok();
                match holder.as_deref().and_then(|t| t.trim().parse::<u32>().ok()) {
                    Some(pid) if alive(pid) => {
                        return Err(anyhow!(
                            "{}: another run (process {pid}) is writing this folder; wait for it or use another --out",
                            dir.display()
                        ));
                    }
                    // A killed run's lock (or one from before locks held their id at once).
                    _ => {
                        tracing::warn!(
                            "{}: removing the stale lock of a run that is gone",
                            lock.display()
                        );
                        // Only the lock read as stale: another run may have taken over since.
                        if std::fs::read_to_string(lock).ok() == holder {
                            let _ = std::fs::remove_file(lock);
                        }
                    }
                }
            }
            Err(e) => return Err(anyhow!("{}: cannot create ({e})", lock.display())),
        }
    }
    Err(anyhow!("{}: cannot take the lock", lock.display()))
}

/// Records the suite's hash in a new folder; refuses a folder whose results are of another.
fn check_hash(dir: &Path, suite: &Suite) -> Result<()> {
    let path = dir.join(HASH_FILE);
    let hash = suite_hash(suite);
    let has_results = dir.join(crate::results::EPISODES_FILE).exists();
    match std::fs::read_to_string(&path) {
        Ok(old) if old.trim() == hash => Ok(()),
        Ok(old) => Err(anyhow!(
            "{}: holds results of another suite or strategy selection (hash {} here, {hash} for suite `{}`); use another --out, or delete the folder to start over",
            dir.display(),
            old.trim(),
            suite.name
        )),
        Err(_) if has_results => Err(anyhow!(
            "{}: holds results of an unknown suite (no {HASH_FILE}); use another --out, or delete the folder to start over",
            dir.display()
        )),
        Err(_) => std::fs::write(&path, format!("{hash}\n"))
            .map_err(|e| anyhow!("{}: cannot write ({e})", path.display())),
    }
}
