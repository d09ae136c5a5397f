//! `ferret sweep`: a grid over numeric detector, domain-gap, VLM or strategy parameters
//! (`crate::overrides` paths). Every point runs the same episodes into its own folder (so a
//! half-done sweep resumes point by point), then one table and one chart per varied parameter:
//! SR with its 95 % interval against the value, one line per strategy.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow, bail};
use serde::{Deserialize, Serialize};

use crate::charts::{LineChart, Series};
use crate::overrides::{Override, parse_value};
use crate::results::{StrategySummary, read_finished, summarise};
use crate::runner::RunOptions;
use crate::suite::Suite;

/// One varied parameter: a dotted path and its values, in the order given.
#[derive(Deserialize, Serialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// Dotted path (`crate::overrides`).
    pub path: String,
    /// Values, at least one.
    pub values: Vec<f64>,
}

impl Axis {
    /// Reads `PATH=V1,V2,…` (`--vary`).
    pub fn parse(text: &str) -> Result<Axis> {
        let (path, values) = text
            .split_once('=')
            .ok_or_else(|| anyhow!("--vary `{text}`: expected PATH=V1,V2,…"))?;
        let values = values
            .split(',')
            .map(|v| parse_value(path, v))
            .collect::<Result<Vec<f64>>>()?;
        Ok(Axis {
            path: path.trim().to_string(),
            values,
        })
    }
}

/// A sweep file (`config/sweeps/*.ron`): the suite, the axes, optionally the strategies.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Suite: `default`, `smoke` or a RON file (relative to the working folder).
    pub suite: String,
    /// The varied parameters.
    pub vary: Vec<Axis>,
    /// Only these strategies (labels or names), as `--strategies`.
    #[serde(default)]
    pub strategies: Option<Vec<String>>,
}

impl SweepFile {
    /// Reads a sweep file, naming file, line and field on error.
    pub fn load(path: &Path) -> Result<SweepFile> {
        let text = ferret_scenes::io::read_text(path)?;
        crate::suite::parse_ron(&text, path)
    }
}

/// The grid's points, the first axis varying slowest.
pub fn points(axes: &[Axis]) -> Vec<Vec<Override>> {
    let mut out: Vec<Vec<Override>> = vec![Vec::new()];
    for axis in axes {
        out = out
            .into_iter()
            .flat_map(|p| {
                axis.values.iter().map(move |&value| {
                    let mut q = p.clone();
                    q.push(Override {
                        path: axis.path.clone(),
                        value,
                    });
                    q
                })
            })
            .collect();
    }
    out
}

/// A point's folder name: its `PATH=VALUE` edits joined by `,`.
pub fn point_name(point: &[Override]) -> String {
    point
        .iter()
        .map(Override::label)
        .collect::<Vec<_>>()
        .join(",")
}

/// One strategy at one point.
#[derive(Serialize, Clone, Debug)]
pub struct Row {
    /// The point's edits.
    pub point: Vec<Override>,
    /// Strategy label.
    pub strategy: String,
    /// Its aggregates there.
    pub summary: StrategySummary,
}

/// What a sweep wrote.
#[derive(Debug)]
pub struct SweepReport {
    /// One row per (point, strategy).
    pub rows: Vec<Row>,
    /// The printed table (also `sweep.md`).
    pub table: String,
    /// One PNG per axis.
    pub charts: Vec<PathBuf>,
    /// Episodes run now and resumed, over all points.
    pub finished_now: usize,
    /// Episodes found already finished.
    pub resumed: usize,
}

/// Runs every point of the grid of `axes` over `suite` into `out/<point>/`, then writes
/// `out/sweep.md`, `out/sweep.json` and `out/<path>.png` per axis. Every point's suite is
/// checked (paths, values, strategy parameters) before the first runs.
pub fn run_sweep(
    suite: &Suite,
    axes: &[Axis],
    out: &Path,
    options: &RunOptions,
) -> Result<SweepReport> {
    if axes.is_empty() {
        bail!("sweep: nothing to vary (give --vary PATH=V1,V2,…)");
    }
    for (i, a) in axes.iter().enumerate() {
        if a.values.is_empty() {
            bail!("sweep: {}: no values", a.path);
        }
        if axes[..i].iter().any(|b| b.path == a.path) {
            bail!("sweep: {}: varied twice", a.path);
        }
    }
    let grid = points(axes);
    let suites = grid
        .iter()
        .map(|p| suite.with_overrides(p))
        .collect::<Result<Vec<Suite>>>()?;
    let registry = crate::runner::builtin_registry();
    for s in &suites {
        s.check_strategies(&registry)?;
    }
    // The same episodes at every point: the edits change how agents perceive and decide,
    // never which episodes there are.
    let prepared = crate::episodes::prepare(suite);
    let names: Vec<String> = grid.iter().map(|p| point_name(p)).collect();
    let (mut finished_now, mut resumed) = (0, 0);
    for (k, (name, s)) in names.iter().zip(&suites).enumerate() {
        eprintln!("sweep point {}/{}: {name}", k + 1, grid.len());
        let report =
            crate::runner::run_prepared(s, prepared.clone(), &out.join(name), options, |_| {})?;
        finished_now += report.finished_now;
        resumed += report.resumed;
    }
    let mut rows = Vec::new();
    for (point, name) in grid.iter().zip(&names) {
        let path = out.join(name).join(crate::results::EPISODES_FILE);
        for (strategy, summary) in summarise(&read_finished(&path)?, suite.seed) {
            rows.push(Row {
                point: point.clone(),
                strategy,
                summary,
            });
        }
    }
    let table = format_table(&rows);
    std::fs::write(out.join("sweep.md"), &table)
        .map_err(|e| anyhow!("{}: cannot write ({e})", out.join("sweep.md").display()))?;
    let json = serde_json::to_string_pretty(&serde_json::json!({ "axes": axes, "rows": rows }))?;
    std::fs::write(out.join("sweep.json"), json)
        .map_err(|e| anyhow!("{}: cannot write ({e})", out.join("sweep.json").display()))?;
    let mut charts = Vec::new();
    for (i, axis) in axes.iter().enumerate() {
        let path = out.join(format!("{}.png", axis.path));
        write_axis_chart(&chart_axis(axes, i, &rows), &path, axes, i)?;
        charts.push(path);
    }
    Ok(SweepReport {
        rows,
        table,
        charts,
        finished_now,
        resumed,
    })
}

/// The series of axis `i`: SR (%) against its values, the other axes at their first value.
fn chart_axis(axes: &[Axis], i: usize, rows: &[Row]) -> Vec<Series> {
    let mut by: BTreeMap<&str, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
    for r in rows {
        let others_first = r
            .point
            .iter()
            .enumerate()
            .all(|(j, o)| j == i || o.value == axes[j].values[0]);
        if !others_first || r.summary.episodes == 0 {
            continue;
        }
        let sr = r.summary.sr;
        by.entry(&r.strategy).or_default().push((
            r.point[i].value,
            100.0 * sr.mean,
            100.0 * sr.lo,
            100.0 * sr.hi,
        ));
    }
    by.into_iter()
        .map(|(label, mut points)| {
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            Series {
                label: label.to_string(),
                strategy: label.to_string(),
                dashed: false,
                points,
            }
        })
        .collect()
}

/// Draws axis `i`'s series into `path`; the title names the values the other axes are held at.
fn write_axis_chart(series: &[Series], path: &Path, axes: &[Axis], i: usize) -> Result<()> {
    let axis = &axes[i];
    let held: Vec<String> = axes
        .iter()
        .filter(|a| a.path != axis.path)
        .map(|a| format!("{}={}", a.path, a.values[0]))
        .collect();
    let title = if held.is_empty() {
        format!("SR against {}", axis.path)
    } else {
        format!("SR against {} ({})", axis.path, held.join(", "))
    };
    LineChart {
        title: &title,
        x_label: &axis.path,
        y_label: "success rate (%), 95 % Wilson interval",
        y_range: (0.0, 100.0),
        series,
        markers: true,
    }
    .write_png(path)
}

/// The sweep's table: one line per (point, strategy).
pub fn format_table(rows: &[Row]) -> String {
    let w = rows
        .iter()
        .map(|r| point_name(&r.point).len())
        .max()
        .unwrap_or(5)
        .max(5);
    let sw = rows
        .iter()
        .map(|r| r.strategy.len())
        .max()
        .unwrap_or(8)
        .max(8);
    let mut out = format!(
        "{:<w$}  {:<sw$}  {:>8}  {:<20}  {:<20}\n",
        "point", "strategy", "episodes", "SR [95% CI]", "SPL [95% CI]"
    );
    let pct = |e: crate::results::Estimate| {
        format!(
            "{:.1} [{:.1}, {:.1}]",
            100.0 * e.mean,
            100.0 * e.lo,
            100.0 * e.hi
        )
    };
    for r in rows {
        out.push_str(&format!(
            "{:<w$}  {:<sw$}  {:>8}  {:<20}  {:<20}\n",
            point_name(&r.point),
            r.strategy,
            r.summary.episodes,
            pct(r.summary.sr),
            pct(r.summary.spl)
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_is_every_combination_first_axis_slowest() {
        let axes = vec![
            Axis::parse("detector.false_positives_per_frame=0,0.1").unwrap(),
            Axis::parse("vlm.verify_fpr=0.0,0.2,0.3").unwrap(),
        ];
        let grid = points(&axes);
        assert_eq!(grid.len(), 6);
        assert_eq!(
            point_name(&grid[1]),
            "detector.false_positives_per_frame=0,vlm.verify_fpr=0.2"
        );
        assert_eq!(
            point_name(&grid[5]),
            "detector.false_positives_per_frame=0.1,vlm.verify_fpr=0.3"
        );
        assert!(Axis::parse("vlm.verify_fpr").is_err());
        let e = Axis::parse("vlm.verify_fpr=0.1,x").unwrap_err().to_string();
        assert_eq!(e, "vlm.verify_fpr: `x` is not a number");
    }
}
