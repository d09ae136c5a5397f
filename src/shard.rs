//! Shards and merge: `ferret run --shard K/N` runs a deterministic 1/N of a suite's
//! (episode, strategy) jobs into its own folder (`shard.json` lists them); `ferret merge`
//! joins the folders of one suite into one, equal (sorted lines) to a single-process run.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::str::FromStr;

use anyhow::{Context, Result, anyhow, bail};
use serde::{Deserialize, Serialize};

use crate::results::EPISODES_FILE;
use crate::run_folder::HASH_FILE;
use ferret_components::episode::EpisodeResult;

/// File listing a shard's jobs.
pub const SHARD_FILE: &str = "shard.json";

/// Shard `index` of `count` (0 ≤ index < count), written `K/N`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard, from 0 (Slurm's array task id).
    pub index: u32,
    /// Number of shards.
    pub count: u32,
}

impl FromStr for Shard {
    type Err = String;
    fn from_str(text: &str) -> Result<Shard, String> {
        let bad = || format!("`{text}` is not a shard K/N with 0 ≤ K < N (e.g. 0/4)");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            k.trim().parse::<u32>().map_err(|_| bad())?,
            n.trim().parse::<u32>().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// Which of a suite's jobs (episode id, strategy label) this shard runs: the jobs ordered
    /// by a mixed stable hash of their key, then dealt out in turn, so every shard gets
    /// ⌊J/N⌋ or ⌈J/N⌉ jobs with strategies and scenes mixed, whatever the order, threads
    /// or machine.
    pub fn select(&self, jobs: &[(String, String)]) -> Vec<bool> {
        let mut order: Vec<(u64, usize)> = jobs
            .iter()
            .enumerate()
            .map(|(k, (id, label))| {
                let h = crate::runner::stable_hash(&[id.as_bytes(), label.as_bytes()]);
                (mix(h), k)
            })
            .collect();
        // Ties (equal hashes) fall back on the key, so the order is total.
        order.sort_by(|a, b| a.0.cmp(&b.0).then_with(|| jobs[a.1].cmp(&jobs[b.1])));
        let mut take = vec![false; jobs.len()];
        for (rank, (_, k)) in order.into_iter().enumerate() {
            take[k] = rank as u64 % self.count as u64 == self.index as u64;
        }
        take
    }
}

/// SplitMix64's finaliser: FNV-1a's low bits depend only on the inputs' low bits.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// What `shard.json` holds.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ShardFile {
    /// `K/N`.
    pub shard: String,
    /// The (episode id, strategy label) jobs of this shard.
    pub jobs: Vec<(String, String)>,
}

/// Records the shard a folder runs, or checks that a resumed folder ran the same one (a
/// folder of one shard, or of a whole run, never takes another's jobs).
pub fn claim_shard(dir: &Path, shard: Option<Shard>, jobs: &[(String, String)]) -> Result<()> {
    let path = dir.join(SHARD_FILE);
    let old = read_shard(dir)?;
    let has_results = dir.join(EPISODES_FILE).exists();
    match (shard, old) {
        (None, None) => Ok(()),
        (None, Some(old)) => bail!(
            "{}: holds shard {} of this suite; run with --shard {} or use another --out",
            dir.display(),
            old.shard,
            old.shard
        ),
        (Some(s), Some(old)) if old.shard != s.to_string() => bail!(
            "{}: holds shard {}, not {s}; use another --out",
            dir.display(),
            old.shard
        ),
        (Some(s), None) if has_results => bail!(
            "{}: holds results of an unsharded run; shard {s} needs its own --out",
            dir.display()
        ),
        (Some(s), _) => {
            let file = ShardFile {
                shard: s.to_string(),
                jobs: jobs.to_vec(),
            };
            std::fs::write(&path, serde_json::to_string(&file)?)
                .with_context(|| format!("{}: cannot write", path.display()))
        }
    }
}

/// Reads a folder's `shard.json`, if it has one.
pub fn read_shard(dir: &Path) -> Result<Option<ShardFile>> {
    let path = dir.join(SHARD_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => serde_json::from_str(&text)
            .map(Some)
            .with_context(|| format!("{}: not a shard record", path.display())),
        Err(_) => Ok(None),
    }
}

/// What a merge did.
#[derive(Debug, Clone, Default)]
pub struct MergeReport {
    /// Result lines written.
    pub episodes: usize,
    /// Repeated (episode, strategy) lines dropped.
    pub duplicates: usize,
    /// Jobs some shard was given and no folder finished.
    pub missing_jobs: Vec<(String, String)>,
    /// Shard indices of N no folder ran.
    pub missing_shards: Vec<u32>,
    /// Per-strategy table of the merged results.
    pub table: String,
}

/// Merges run folders of one suite (shards, or whole runs) into `out`: refuses folders of
/// different suites or shard counts, drops repeated jobs (first folder wins), reports missing
/// ones, writes sorted `episodes.jsonl`, `summary.json`, `suite.hash`, `suite.ron`, `run.json`.
pub fn merge(out: &Path, dirs: &[PathBuf]) -> Result<MergeReport> {
    let (started, invocation) = (
        std::time::Instant::now(),
        crate::run_meta::Invocation::begin(None),
    );
    if dirs.is_empty() {
        bail!("merge: no run folders given");
    }
    let mut hash: Option<(String, &Path)> = None;
    let mut counts: BTreeMap<u32, &Path> = BTreeMap::new();
    let mut ran: BTreeSet<u32> = BTreeSet::new();
    let mut expected: BTreeSet<(String, String)> = BTreeSet::new();
    for dir in dirs {
        if dir.canonicalize().ok() == out.canonicalize().ok() {
            bail!("merge: {} is both an input and the output", dir.display());
        }
        let path = dir.join(HASH_FILE);
        let h = std::fs::read_to_string(&path)
            .map(|t| t.trim().to_string())
            .map_err(|_| {
                anyhow!(
                    "{}: not a ferret run folder (no {HASH_FILE})",
                    dir.display()
                )
            })?;
        match &hash {
            None => hash = Some((h, dir)),
            Some((first, first_dir)) if *first != h => bail!(
                "merge: {} (suite hash {first}) and {} (suite hash {h}) are runs of different suites or strategy selections; merge shards of one suite only",
                first_dir.display(),
                dir.display()
            ),
            Some(_) => {}
        }
        if let Some(file) = read_shard(dir)? {
            let s: Shard = file
                .shard
                .parse()
                .map_err(|e| anyhow!("{}: {e}", dir.join(SHARD_FILE).display()))?;
            counts.insert(s.count, dir);
            ran.insert(s.index);
            expected.extend(file.jobs);
        }
    }
    if counts.len() > 1 {
        let list: Vec<String> = counts
            .iter()
            .map(|(n, d)| format!("{} is one of {n}", d.display()))
            .collect();
        bail!("merge: shards of different splits ({})", list.join(", "));
    }
    let (hash, first_dir) = hash.expect("at least one folder");
    let missing_shards: Vec<u32> = counts
        .keys()
        .next()
        .map(|&n| (0..n).filter(|k| !ran.contains(k)).collect())
        .unwrap_or_default();
    // Lines are kept byte for byte: floats re-serialised need not print the same.
    let mut lines: BTreeMap<(String, String), (String, EpisodeResult)> = BTreeMap::new();
    let mut duplicates = 0;
    for dir in dirs {
        for (r, line) in crate::results::read_finished_lines(&dir.join(EPISODES_FILE))? {
            match lines.entry((r.episode_id.clone(), r.strategy.clone())) {
                std::collections::btree_map::Entry::Occupied(_) => duplicates += 1,
                std::collections::btree_map::Entry::Vacant(v) => {
                    v.insert((line, r));
                }
            }
        }
    }
    let missing_jobs: Vec<(String, String)> = expected
        .iter()
        .filter(|k| !lines.contains_key(*k))
        .cloned()
        .collect();
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let out_hash = out.join(HASH_FILE);
    if let Ok(old) = std::fs::read_to_string(&out_hash)
        && old.trim() != hash
    {
        bail!(
            "{}: holds results of another suite (hash {}); use another output folder",
            out.display(),
            old.trim()
        );
    }
    // Sorted by line, as `sort episodes.jsonl` orders them.
    let mut sorted: Vec<(String, EpisodeResult)> = lines.into_values().collect();
    sorted.sort_by(|a, b| a.0.cmp(&b.0));
    let mut text = String::new();
    for (l, _) in &sorted {
        text.push_str(l);
        text.push('\n');
    }
    let episodes_path = out.join(EPISODES_FILE);
    let tmp = episodes_path.with_extension("jsonl.tmp");
    std::fs::write(&tmp, text)
        .and_then(|_| std::fs::rename(&tmp, &episodes_path))
        .with_context(|| format!("{}: cannot write", episodes_path.display()))?;
    let results: Vec<EpisodeResult> = sorted.into_iter().map(|(_, r)| r).collect();
    std::fs::write(&out_hash, format!("{hash}\n"))
        .with_context(|| format!("{}: cannot write", out_hash.display()))?;
    let suite_ron = first_dir.join(crate::run_meta::SUITE_FILE);
    if suite_ron.exists() {
        std::fs::copy(&suite_ron, out.join(crate::run_meta::SUITE_FILE))
            .with_context(|| format!("{}: cannot copy", suite_ron.display()))?;
    }
    let meta = crate::run_meta::read(first_dir)?
        .ok_or_else(|| anyhow!("{}: no {}", first_dir.display(), crate::run_meta::META_FILE))?;
    let summaries = crate::results::summarise(&results, meta.seed);
    let merged_from: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    crate::results::write_summary(
        out,
        &meta.suite,
        meta.seed,
        results.first().map_or("", |r| r.success_rule.as_str()),
        &results,
        &summaries,
        serde_json::json!({
            "merged_from": merged_from,
            "duplicates_dropped": duplicates,
            "missing_jobs": missing_jobs,
            "missing_shards": missing_shards,
        }),
    )?;
    write_merge_meta(out, &meta, dirs, (invocation, started), results.len())?;
    Ok(MergeReport {
        episodes: results.len(),
        duplicates,
        missing_jobs,
        missing_shards,
        table: crate::results::format_table(&summaries),
    })
}

/// `run.json` of a merged folder: every folder's invocations, then the merge's own.
fn write_merge_meta(
    out: &Path,
    first: &crate::run_meta::RunMeta,
    dirs: &[PathBuf],
    (mut merge, started): (crate::run_meta::Invocation, std::time::Instant),
    episodes: usize,
) -> Result<()> {
    let mut meta = crate::run_meta::RunMeta {
        invocations: Vec::new(),
        ..first.clone()
    };
    for d in dirs {
        if let Some(m) = crate::run_meta::read(d)? {
            meta.invocations.extend(m.invocations);
        }
    }
    merge.ended = Some(crate::run_meta::utc_now());
    merge.wall_s = Some(started.elapsed().as_secs_f64());
    merge.episodes_run = Some(episodes);
    meta.invocations.push(merge);
    crate::run_meta::write(&out.join(crate::run_meta::META_FILE), &meta)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_split_jobs_into_disjoint_covering_parts() {
        assert_eq!("1/3".parse::<Shard>(), Ok(Shard { index: 1, count: 3 }));
        for bad in ["3/3", "1", "a/2", "0/0", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let jobs: Vec<(String, String)> = (0..8)
            .map(|e| {
                (
                    format!("house-s7-0000{}:{}", e / 2, e % 2),
                    "oracle".to_string(),
                )
            })
            .chain((0..8).map(|e| (format!("house-s7-0000{}:{}", e / 2, e % 2), "random".into())))
            .collect();
        for n in [1u32, 3, 4, 7] {
            let picks: Vec<Vec<bool>> = (0..n)
                .map(|k| Shard { index: k, count: n }.select(&jobs))
                .collect();
            for j in 0..jobs.len() {
                assert_eq!(
                    picks.iter().filter(|p| p[j]).count(),
                    1,
                    "job {j} of {n} shards"
                );
            }
            let sizes: Vec<usize> = picks
                .iter()
                .map(|p| p.iter().filter(|t| **t).count())
                .collect();
            let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
            assert!(hi - lo <= 1, "{n} shards: {sizes:?}");
            // The split does not depend on the order the jobs are listed in.
            let mut reversed = jobs.clone();
            reversed.reverse();
            let back = Shard { index: 0, count: n }.select(&reversed);
            let fwd: Vec<&(String, String)> = jobs
                .iter()
                .zip(&picks[0])
                .filter(|x| *x.1)
                .map(|x| x.0)
                .collect();
            let rev: Vec<&(String, String)> = reversed
                .iter()
                .zip(&back)
                .filter(|x| *x.1)
                .map(|x| x.0)
                .collect();
            let (mut fwd, mut rev) = (fwd, rev);
            fwd.sort();
            rev.sort();
            assert_eq!(fwd, rev);
        }
    }
}
