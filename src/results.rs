//! Results: `episodes.jsonl` (append-only, flushed per finished episode, resumable),
//! `summary.json`, and the printed table with 95 % intervals (docs/TASK.md §5).

use std::collections::{BTreeMap, HashSet};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ferret_components::episode::EpisodeResult;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// File name of the per-episode results.
pub const EPISODES_FILE: &str = "episodes.jsonl";

/// Reads finished episodes from a results file, dropping a torn last line (a run killed
/// mid-write) by truncating the file back to the last complete line.
pub fn read_finished(path: &Path) -> Result<Vec<EpisodeResult>> {
    Ok(read_finished_lines(path)?
        .into_iter()
        .map(|(r, _)| r)
        .collect())
}

/// [`read_finished`] with each result's line as written (without its newline), for copies
/// that must keep the bytes (re-serialised floats need not print the same).
pub fn read_finished_lines(path: &Path) -> Result<Vec<(EpisodeResult, String)>> {
    let Ok(file) = File::open(path) else {
        return Ok(Vec::new());
    };
    let mut reader = BufReader::new(file);
    let mut results = Vec::new();
    let mut good_bytes = 0u64;
    let mut line = String::new();
    loop {
        line.clear();
        let n = reader
            .read_line(&mut line)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        if n == 0 || !line.ends_with('\n') {
            break;
        }
        let text = line.trim_end_matches('\n');
        match serde_json::from_str::<EpisodeResult>(text) {
            Ok(r) => {
                results.push((r, text.to_string()));
                good_bytes += n as u64;
            }
            Err(e) => {
                tracing::warn!(
                    "{}: line {} unreadable ({e}); it and what follows are dropped",
                    path.display(),
                    results.len() + 1
                );
                break;
            }
        }
    }
    let len = std::fs::metadata(path)?.len();
    if len != good_bytes {
        OpenOptions::new()
            .write(true)
            .open(path)?
            .set_len(good_bytes)?;
    }
    Ok(results)
}

/// Appends result lines, flushing each batch so nothing finished is lost.
pub struct ResultsWriter {
    file: File,
    path: PathBuf,
}

impl ResultsWriter {
    /// Opens (creating) the results file of a run folder for appending.
    pub fn open(dir: &Path) -> Result<ResultsWriter> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        let path = dir.join(EPISODES_FILE);
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .with_context(|| format!("{}: cannot open", path.display()))?;
        Ok(ResultsWriter { file, path })
    }

    /// Writes and flushes results, one JSON line each.
    pub fn write(&mut self, results: &[EpisodeResult]) -> Result<()> {
        let mut buf = Vec::new();
        for r in results {
            serde_json::to_writer(&mut buf, r)?;
            buf.push(b'\n');
        }
        self.file
            .write_all(&buf)
            .and_then(|_| self.file.flush())
            .with_context(|| format!("{}: cannot write", self.path.display()))
    }
}

/// Drops repeated (episode, strategy) lines from a results file (as [`read_finished`] read
/// it), keeping the first of each line as written, with a warning (two runs that once wrote
/// one folder at the same time leave them).
pub fn drop_duplicates(path: &Path, results: Vec<EpisodeResult>) -> Result<Vec<EpisodeResult>> {
    let mut seen = HashSet::new();
    let keep: Vec<bool> = results
        .iter()
        .map(|r| seen.insert((r.episode_id.clone(), r.strategy.clone())))
        .collect();
    let dropped = keep.iter().filter(|k| !**k).count();
    if dropped == 0 {
        return Ok(results);
    }
    eprintln!(
        "warning: {}: {dropped} repeated (episode, strategy) lines dropped",
        path.display()
    );
    // The lines are kept byte for byte: floats re-serialised need not print the same.
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let mut out = String::with_capacity(text.len());
    for (line, k) in text.lines().zip(&keep) {
        if *k {
            out.push_str(line);
            out.push('\n');
        }
    }
    let tmp = path.with_extension("jsonl.tmp");
    std::fs::write(&tmp, out)
        .and_then(|_| std::fs::rename(&tmp, path))
        .with_context(|| format!("{}: cannot rewrite", path.display()))?;
    Ok(results
        .into_iter()
        .zip(keep)
        .filter_map(|(r, k)| k.then_some(r))
        .collect())
}

/// Keys of finished (episode, strategy) pairs.
pub fn finished_keys(results: &[EpisodeResult]) -> HashSet<(String, String)> {
    results
        .iter()
        .map(|r| (r.episode_id.clone(), r.strategy.clone()))
        .collect()
}

/// A mean with its 95 % interval.
#[derive(Serialize, Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Point estimate.
    pub mean: f64,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

/// Wilson 95 % interval of a 0/1 rate (z = 1.959964).
pub fn wilson(successes: f64, n: usize) -> Estimate {
    if n == 0 {
        return Estimate {
            mean: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    let z = 1.959964f64;
    let nf = n as f64;
    let p = successes / nf;
    let denom = 1.0 + z * z / nf;
    let centre = (p + z * z / (2.0 * nf)) / denom;
    let half = z / denom * (p * (1.0 - p) / nf + z * z / (4.0 * nf * nf)).sqrt();
    Estimate {
        mean: p,
        lo: (centre - half).max(0.0),
        hi: (centre + half).min(1.0),
    }
}

/// Percentile bootstrap 95 % interval of a mean, B resamples from a seeded RNG.
pub fn bootstrap(values: &[f64], resamples: usize, seed: u64) -> Estimate {
    let n = values.len();
    if n == 0 {
        return Estimate {
            mean: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| (0..n).map(|_| values[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((q * resamples as f64) as usize).min(resamples - 1)];
    Estimate {
        mean,
        lo: at(0.025),
        hi: at(0.975),
    }
}

/// Aggregates of one strategy.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct StrategySummary {
    /// Episodes counted in the means.
    pub episodes: usize,
    /// Episodes that failed to run (excluded).
    pub failed_run: usize,
    /// Success rate (Wilson).
    pub sr: Estimate,
    /// SPL (bootstrap).
    pub spl: Estimate,
    /// SoftSPL (bootstrap).
    pub soft_spl: Estimate,
    /// Distance to goal at the end, m (bootstrap, finite values).
    pub dtg: Estimate,
    /// Mean steps.
    pub steps: f64,
    /// GT-exploration rate.
    pub gt_explored: f64,
    /// Plateau rate.
    pub plateau: f64,
    /// Wrong-stop rate (Chain-of-Search's NE).
    pub wrong_stop: f64,
    /// Failure labels with counts.
    pub failure_modes: BTreeMap<String, usize>,
    /// VLM calls, summed.
    pub vlm_calls: u64,
    /// Failed VLM calls, summed.
    pub vlm_failures: u64,
    /// VLM latency, summed (s).
    pub vlm_latency_s: f64,
    /// Tokens in and out, summed.
    pub vlm_tokens: (u64, u64),
}

/// Bootstrap resamples (docs/TASK.md §5).
pub const BOOTSTRAP_RESAMPLES: usize = 10_000;

/// Summarises results per strategy label, in label order.
pub fn summarise(results: &[EpisodeResult], seed: u64) -> BTreeMap<String, StrategySummary> {
    let mut by: BTreeMap<String, Vec<&EpisodeResult>> = BTreeMap::new();
    for r in results {
        by.entry(r.strategy.clone()).or_default().push(r);
    }
    by.into_iter()
        .map(|(label, mut rs)| {
            // Same order whatever order they finished in, so intervals are reproducible.
            rs.sort_by(|a, b| a.episode_id.cmp(&b.episode_id));
            let failed = rs.iter().filter(|r| r.status != "ok").count();
            let ok: Vec<&EpisodeResult> = rs.into_iter().filter(|r| r.status == "ok").collect();
            let n = ok.len();
            let mean = |f: &dyn Fn(&EpisodeResult) -> f64| {
                if n == 0 {
                    f64::NAN
                } else {
                    ok.iter().map(|r| f(r)).sum::<f64>() / n as f64
                }
            };
            let col =
                |f: &dyn Fn(&EpisodeResult) -> f64| ok.iter().map(|r| f(r)).collect::<Vec<f64>>();
            let dtg: Vec<f64> = ok.iter().filter_map(|r| r.distance_to_goal).collect();
            let mut modes = BTreeMap::new();
            for r in &ok {
                if let Some(m) = r.failure_mode {
                    *modes.entry(m.name().to_string()).or_insert(0) += 1;
                }
            }
            let summary = StrategySummary {
                episodes: n,
                failed_run: failed,
                sr: wilson(ok.iter().map(|r| r.success).sum(), n),
                spl: bootstrap(&col(&|r| r.spl), BOOTSTRAP_RESAMPLES, seed ^ 1),
                soft_spl: bootstrap(&col(&|r| r.soft_spl), BOOTSTRAP_RESAMPLES, seed ^ 2),
                dtg: bootstrap(&dtg, BOOTSTRAP_RESAMPLES, seed ^ 3),
                steps: mean(&|r| r.num_steps as f64),
                gt_explored: mean(&|r| r.gt_explored as u8 as f64),
                plateau: mean(&|r| r.plateau as u8 as f64),
                wrong_stop: mean(&|r| r.wrong_stop as u8 as f64),
                failure_modes: modes,
                vlm_calls: ok.iter().map(|r| r.vlm_calls as u64).sum(),
                vlm_failures: ok.iter().map(|r| r.vlm_failures as u64).sum(),
                vlm_latency_s: ok.iter().map(|r| r.vlm_latency_s).sum(),
                vlm_tokens: (
                    ok.iter().map(|r| r.vlm_tokens_in).sum(),
                    ok.iter().map(|r| r.vlm_tokens_out).sum(),
                ),
            };
            (label, summary)
        })
        .collect()
}

/// Writes `summary.json` of a results folder: the suite, the per-strategy summaries and VLM
/// totals of `results`, plus the fields of `extra` (an object) that say how they were made.
pub fn write_summary(
    dir: &Path,
    suite: &str,
    seed: u64,
    success_rule: &str,
    results: &[EpisodeResult],
    summaries: &BTreeMap<String, StrategySummary>,
    extra: serde_json::Value,
) -> Result<()> {
    let mut summary = serde_json::json!({
        "suite": suite,
        "seed": seed,
        "success_rule": success_rule,
        "episodes": results.len(),
        "strategies": summaries,
        "vlm_calls": summaries.values().map(|s| s.vlm_calls).sum::<u64>(),
        "vlm_failures": summaries.values().map(|s| s.vlm_failures).sum::<u64>(),
        // An empty float sum is −0.0; + 0.0 makes it 0.
        "vlm_latency_s": summaries.values().map(|s| s.vlm_latency_s).sum::<f64>() + 0.0,
        "vlm_tokens_in": summaries.values().map(|s| s.vlm_tokens.0).sum::<u64>(),
        "vlm_tokens_out": summaries.values().map(|s| s.vlm_tokens.1).sum::<u64>(),
    });
    if let (Some(all), serde_json::Value::Object(more)) = (summary.as_object_mut(), extra) {
        all.extend(more);
    }
    let path = dir.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary)?)
        .with_context(|| format!("{}: cannot write", path.display()))
}

/// The table printed at the end of a run.
pub fn format_table(summaries: &BTreeMap<String, StrategySummary>) -> String {
    let w = summaries
        .keys()
        .map(|l| l.len() + 1)
        .max()
        .unwrap_or(0)
        .max(18);
    let mut s = format!(
        "{:<w$} {:>8}  {:<22} {:<22} {:<22} {:<20} {:>8} {:>8}\n",
        "strategy",
        "episodes",
        "SR [95% CI]",
        "SPL [95% CI]",
        "SoftSPL [95% CI]",
        "DTG m [95% CI]",
        "GT-expl",
        "plateau"
    );
    let cell = |e: &Estimate, scale: f64| {
        format!(
            "{:.1} [{:.1}, {:.1}]",
            e.mean * scale,
            e.lo * scale,
            e.hi * scale
        )
    };
    for (label, m) in summaries {
        s.push_str(&format!(
            "{:<w$} {:>8}  {:<22} {:<22} {:<22} {:<20} {:>8.1} {:>8.1}\n",
            label,
            m.episodes,
            cell(&m.sr, 100.0),
            cell(&m.spl, 100.0),
            cell(&m.soft_spl, 100.0),
            format!("{:.2} [{:.2}, {:.2}]", m.dtg.mean, m.dtg.lo, m.dtg.hi),
            100.0 * m.gt_explored,
            100.0 * m.plateau,
        ));
        if m.failed_run > 0 {
            s.push_str(&format!(
                "{:<w$} {} episodes failed to run (not in the means)\n",
                "", m.failed_run
            ));
        }
    }
    // Why episodes failed, per strategy (docs/TASK.md §3.1 labels).
    s.push_str("\nfailures");
    for (label, m) in summaries {
        let modes: Vec<String> = m
            .failure_modes
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        let list = if modes.is_empty() {
            "none".to_string()
        } else {
            modes.join(", ")
        };
        s.push_str(&format!("\n  {label:<0$} {list}", w - 2));
    }
    s.push('\n');
    // Model use, for the strategies that asked (latency is simulated time for `simulated`).
    let asked: Vec<_> = summaries.iter().filter(|(_, m)| m.vlm_calls > 0).collect();
    if !asked.is_empty() {
        s.push_str(
            "\nvlm                calls/ep  failed  latency s/ep  tokens in/ep  tokens out/ep",
        );
        for (label, m) in asked {
            let n = m.episodes.max(1) as f64;
            s.push_str(&format!(
                "\n  {label:<lw$} {:>8.2}  {:>6}  {:>12.2}  {:>12.0}  {:>13.0}",
                m.vlm_calls as f64 / n,
                m.vlm_failures,
                m.vlm_latency_s / n,
                m.vlm_tokens.0 as f64 / n,
                m.vlm_tokens.1 as f64 / n,
                lw = w - 2,
            ));
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_the_spec_half_widths() {
        // docs/TASK.md §5: n = 200, p = 0.5 → half-width 6.9 points; n = 2000, p = 0.2 → 1.8.
        let e = wilson(100.0, 200);
        assert!(((e.hi - e.lo) / 2.0 * 100.0 - 6.9).abs() < 0.05, "{e:?}");
        let e = wilson(400.0, 2000);
        assert!(((e.hi - e.lo) / 2.0 * 100.0 - 1.8).abs() < 0.05, "{e:?}");
    }

    #[test]
    fn the_table_breaks_failures_down_per_strategy() {
        let mut m = summarise(&[], 0);
        let mut modes = BTreeMap::new();
        modes.insert("plateau".to_string(), 3);
        modes.insert("explore".to_string(), 2);
        m.insert(
            "fbe".into(),
            StrategySummary {
                episodes: 5,
                failed_run: 0,
                sr: wilson(0.0, 5),
                spl: bootstrap(&[0.0; 5], 100, 1),
                soft_spl: bootstrap(&[0.0; 5], 100, 1),
                dtg: bootstrap(&[1.0; 5], 100, 1),
                steps: 500.0,
                gt_explored: 0.0,
                plateau: 0.6,
                wrong_stop: 0.0,
                failure_modes: modes,
                vlm_calls: 0,
                vlm_failures: 0,
                vlm_latency_s: 0.0,
                vlm_tokens: (0, 0),
            },
        );
        let table = format_table(&m);
        assert!(
            table.contains("fbe              explore 2, plateau 3"),
            "{table}"
        );
    }

    #[test]
    fn failure_labels_are_named_as_the_results_file_writes_them() {
        use ferret_components::episode::FailureMode;
        for m in FailureMode::ALL {
            assert_eq!(serde_json::to_value(m).unwrap(), m.name());
        }
    }

    #[test]
    fn bootstrap_is_seeded_and_brackets_the_mean() {
        let v: Vec<f64> = (0..100).map(|k| (k % 7) as f64 / 7.0).collect();
        let a = bootstrap(&v, 2000, 5);
        assert_eq!(a, bootstrap(&v, 2000, 5));
        assert!(a.lo < a.mean && a.mean < a.hi);
    }
}
