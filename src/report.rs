//! `ferret report RUN_DIR…`: the charts a results folder is looked at through, drawn with
//! plotters as PNG and SVG, and `report.html` (self-contained, charts embedded) plus
//! `report.md`. Several folders (a sweep, two commits) share every chart's axes; a strategy
//! keeps its colour in every chart, later runs are lighter bars and dashed lines.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use base64::Engine;
use ferret_components::episode::EpisodeResult;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::charts::{DrawResult, Drawing, LineChart, Series, run_shade, write_png, write_svg};
use crate::results::{Estimate, StrategySummary, bootstrap, summarise};

/// Folder of a run's replays (GIFs named `<episode>__<strategy>.gif`), linked by the report.
pub const REPLAY_DIR: &str = "replays";

/// One results folder as the report reads it.
pub struct RunData {
    /// Short name in legends (the folder's name, made unique).
    pub name: String,
    /// The folder.
    pub dir: PathBuf,
    /// Bootstrap seed (the suite's).
    pub seed: u64,
    /// Finished episodes with status `ok`.
    pub results: Vec<EpisodeResult>,
    /// Per-strategy summaries.
    pub summaries: BTreeMap<String, StrategySummary>,
    /// How it was made (`run.json`), when recorded.
    pub meta: Option<crate::run_meta::RunMeta>,
    /// Replay files found in the folder.
    pub replays: Vec<PathBuf>,
}

impl RunData {
    /// Reads a folder's `episodes.jsonl` and `run.json`.
    pub fn load(dir: &Path) -> Result<RunData> {
        let path = dir.join(crate::results::EPISODES_FILE);
        if !path.exists() {
            bail!("{}: no results to report", path.display());
        }
        let all = crate::results::read_finished(&path)?;
        if all.is_empty() {
            bail!("{}: no finished episodes to report", path.display());
        }
        // Without a readable record the report still draws; it only lacks the provenance.
        let meta = crate::run_meta::read(dir).unwrap_or_else(|e| {
            eprintln!("warning: {e:#}");
            None
        });
        let seed = meta.as_ref().map_or(0, |m| m.seed);
        let summaries = summarise(&all, seed);
        let results = all.into_iter().filter(|r| r.status == "ok").collect();
        let mut replays: Vec<PathBuf> = std::fs::read_dir(dir.join(REPLAY_DIR))
            .map(|d| {
                d.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "gif"))
                    .collect()
            })
            .unwrap_or_default();
        replays.sort();
        Ok(RunData {
            name: dir
                .file_name()
                .map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into()),
            dir: dir.to_path_buf(),
            seed,
            results,
            summaries,
            meta,
            replays,
        })
    }
}

/// The runs of a report and the strategies they share, in display order.
pub struct ReportData {
    /// Runs, first is the reference.
    pub runs: Vec<RunData>,
    /// Strategy labels: by the first run's SR (best first), then the others by name.
    pub strategies: Vec<String>,
}

impl ReportData {
    /// Loads the folders; names that repeat get their parent folder prefixed.
    pub fn load(dirs: &[PathBuf]) -> Result<ReportData> {
        let mut runs: Vec<RunData> = dirs
            .iter()
            .map(|d| RunData::load(d))
            .collect::<Result<_>>()?;
        let names: Vec<String> = runs.iter().map(|r| r.name.clone()).collect();
        for (k, run) in runs.iter_mut().enumerate() {
            if names.iter().filter(|n| **n == names[k]).count() > 1 {
                let parent = run
                    .dir
                    .parent()
                    .and_then(|p| p.file_name())
                    .map_or(String::new(), |p| p.to_string_lossy().into_owned());
                run.name = format!("{parent}/{}#{k}", names[k]);
            }
        }
        let mut strategies: Vec<String> = runs[0].summaries.keys().cloned().collect();
        strategies.sort_by(|a, b| {
            let sr = |l: &String| runs[0].summaries[l].sr.mean;
            sr(b).total_cmp(&sr(a)).then(a.cmp(b))
        });
        let rest: BTreeSet<String> = runs[1..]
            .iter()
            .flat_map(|r| r.summaries.keys().cloned())
            .filter(|l| !strategies.contains(l))
            .collect();
        strategies.extend(rest);
        Ok(ReportData { runs, strategies })
    }

    /// (strategy, run) rows that have episodes, in display order.
    fn rows(&self) -> Vec<(usize, usize)> {
        let mut rows = Vec::new();
        for (s, label) in self.strategies.iter().enumerate() {
            for (r, run) in self.runs.iter().enumerate() {
                if run.summaries.get(label).is_some_and(|m| m.episodes > 0) {
                    rows.push((s, r));
                }
            }
        }
        rows
    }

    /// Every row's label and the label area's width (px) that holds the longest.
    fn row_labels(&self) -> (Vec<String>, u32) {
        let labels: Vec<String> = self.rows().into_iter().map(|r| self.row_label(r)).collect();
        let px = labels.iter().map(|l| l.len()).max().unwrap_or(8) as u32 * 8 + 16;
        (labels, px)
    }

    /// Row label: the strategy, and the run when several are compared.
    fn row_label(&self, (s, r): (usize, usize)) -> String {
        if self.runs.len() > 1 {
            format!("{} · {}", self.strategies[s], self.runs[r].name)
        } else {
            self.strategies[s].clone()
        }
    }

    fn summary(&self, (s, r): (usize, usize)) -> &StrategySummary {
        &self.runs[r].summaries[&self.strategies[s]]
    }

    fn episodes(&self, (s, r): (usize, usize)) -> impl Iterator<Item = &EpisodeResult> {
        let label = &self.strategies[s];
        self.runs[r]
            .results
            .iter()
            .filter(move |e| e.strategy == *label)
    }

    /// The goal categories of all runs, by name.
    fn categories(&self) -> Vec<String> {
        let set: BTreeSet<String> = self
            .runs
            .iter()
            .flat_map(|r| r.results.iter().map(|e| e.object_category.clone()))
            .collect();
        set.into_iter().collect()
    }
}

/// The charts of a report.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Chart {
    /// SR and SPL per strategy with their intervals.
    SrSpl,
    /// SR per goal category, a heat map.
    SrByCategory,
    /// Success and the failure labels, stacked.
    FailureModes,
    /// Share of episodes succeeded by step t.
    SuccessByStep,
    /// SPL per quintile of start geodesic distance.
    SplByDistance,
    /// VLM calls and simulated latency per episode.
    Vlm,
}

impl Chart {
    /// Every chart, in the report's order.
    pub const ALL: [Chart; 6] = [
        Chart::SrSpl,
        Chart::SrByCategory,
        Chart::FailureModes,
        Chart::SuccessByStep,
        Chart::SplByDistance,
        Chart::Vlm,
    ];

    /// File stem of its PNG and SVG.
    pub fn stem(self) -> &'static str {
        match self {
            Chart::SrSpl => "sr_spl",
            Chart::SrByCategory => "sr_by_category",
            Chart::FailureModes => "failure_modes",
            Chart::SuccessByStep => "success_by_step",
            Chart::SplByDistance => "spl_by_distance",
            Chart::Vlm => "vlm",
        }
    }

    /// Heading in the report pages.
    pub fn heading(self) -> &'static str {
        match self {
            Chart::SrSpl => "SR and SPL per strategy",
            Chart::SrByCategory => "SR per goal category",
            Chart::FailureModes => "How episodes ended",
            Chart::SuccessByStep => "Success against step budget",
            Chart::SplByDistance => "SPL against start geodesic distance",
            Chart::Vlm => "VLM calls and simulated latency per episode",
        }
    }
}

/// Pixel height of one bar row in the horizontal bar charts.
const ROW_PX: u32 = 26;

/// The label font.
fn font(size: u32) -> (&'static str, u32) {
    ("sans-serif", size)
}

/// A numeric axis whose ticks sit at given values (the rows or columns of a bar chart or a
/// heat map), labelled by the chart's formatter.
#[derive(Clone)]
struct Ticks {
    range: std::ops::Range<f64>,
    at: Vec<f64>,
}

impl Ranged for Ticks {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;
    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        RangedCoordf64::from(self.range.clone()).map(value, limit)
    }
    fn key_points<H: KeyPointHint>(&self, _hint: H) -> Vec<f64> {
        self.at.clone()
    }
    fn range(&self) -> std::ops::Range<f64> {
        self.range.clone()
    }
}

impl ValueFormatter<f64> for Ticks {
    fn format(value: &f64) -> String {
        format!("{value}")
    }
}

/// Ticks at 0 … n-1 on a range with room for bars of half-width 0.4 around them.
fn ticks(n: usize) -> Ticks {
    Ticks {
        range: -0.6..(n as f64 - 0.4),
        at: (0..n).map(|k| k as f64).collect(),
    }
}

/// A horizontal-bar axis: rows top to bottom at y = n-1 … 0.
fn row_axis(n: usize) -> Ticks {
    ticks(n)
}

/// The label of the row at axis value `y` (rows top to bottom at y = n-1 … 0).
fn row_name(names: &[String], y: f64) -> String {
    let k = names.len() as i64 - 1 - y.round() as i64;
    names.get(k.max(0) as usize).cloned().unwrap_or_default()
}

/// y of row `k` of `n` (the first at the top).
fn row_y(k: usize, n: usize) -> f64 {
    (n - 1 - k) as f64
}

/// A bar panel: axis label, x range, and the value of a row (mean, interval) in its unit.
type Panel<'a> = (
    String,
    (f64, f64),
    Box<dyn Fn((usize, usize)) -> Estimate + 'a>,
);

/// Horizontal bars with 95 % intervals: one panel per measure, rows shared.
struct Bars<'a> {
    data: &'a ReportData,
    title: &'a str,
    panels: Vec<Panel<'a>>,
}

impl Drawing for Bars<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let rows = self.data.rows();
        let n = rows.len().max(1);
        let (labels, label_px) = self.data.row_labels();
        let area = root.titled(self.title, font(24))?;
        let panels = area.split_evenly((1, self.panels.len()));
        for (p, (panel, (x_label, range, value))) in panels.iter().zip(&self.panels).enumerate() {
            let mut chart = ChartBuilder::on(panel)
                .margin(12)
                .x_label_area_size(44)
                .y_label_area_size(if p == 0 { label_px } else { 8 })
                .build_cartesian_2d(range.0..range.1, row_axis(n))?;
            let names = labels.clone();
            chart
                .configure_mesh()
                .disable_y_mesh()
                .x_desc(x_label.as_str())
                .x_label_formatter(&|x: &f64| crate::charts::trim_number(*x))
                .max_light_lines(1)
                .y_label_formatter(&move |y: &f64| {
                    if p == 0 {
                        row_name(&names, *y)
                    } else {
                        String::new()
                    }
                })
                .label_style(font(14))
                .axis_desc_style(font(16))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()?;
            for (k, &row) in rows.iter().enumerate() {
                let e = value(row);
                if !e.mean.is_finite() {
                    continue;
                }
                let y = row_y(k, n);
                let colour = run_shade(&self.data.strategies[row.0], row.1);
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(range.0, y - 0.36), (e.mean, y + 0.36)],
                    colour.filled(),
                )))?;
                if e.hi > e.lo {
                    chart.draw_series(std::iter::once(ErrorBar::new_horizontal(
                        y,
                        e.lo,
                        e.mean,
                        e.hi,
                        BLACK.stroke_width(1),
                        8,
                    )))?;
                }
                let text_x = e.hi.max(e.mean) + 0.01 * (range.1 - range.0);
                chart.draw_series(std::iter::once(Text::new(
                    format_value(e.mean),
                    (text_x, y + 0.3),
                    font(12),
                )))?;
            }
        }
        Ok(())
    }
}

/// A value as printed beside its bar.
fn format_value(v: f64) -> String {
    if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.1}")
    }
}

/// SR per goal category, one cell per (row, category), the number of episodes beneath.
struct Heat<'a> {
    data: &'a ReportData,
}

impl Drawing for Heat<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let rows = self.data.rows();
        let cats = self.data.categories();
        let (n, m) = (rows.len().max(1), cats.len().max(1));
        let (labels, label_px) = self.data.row_labels();
        let area = root.titled(
            "SR per goal category (%; episodes below; darker is higher)",
            font(24),
        )?;
        let mut chart = ChartBuilder::on(&area)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(label_px)
            .build_cartesian_2d(ticks(m), row_axis(n))?;
        let names = labels.clone();
        let cat_names = cats.clone();
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("goal category")
            .x_label_formatter(&move |x: &f64| {
                cat_names
                    .get(x.round().max(0.0) as usize)
                    .cloned()
                    .unwrap_or_default()
            })
            .y_label_formatter(&move |y: &f64| row_name(&names, *y))
            .label_style(font(14))
            .axis_desc_style(font(16))
            .draw()?;
        for (k, &row) in rows.iter().enumerate() {
            let y = row_y(k, n);
            for (c, cat) in cats.iter().enumerate() {
                let eps: Vec<&EpisodeResult> = self
                    .data
                    .episodes(row)
                    .filter(|e| e.object_category == *cat)
                    .collect();
                let x = c as f64;
                if eps.is_empty() {
                    chart.draw_series(std::iter::once(Text::new(
                        "–",
                        (x - 0.05, y + 0.1),
                        font(14),
                    )))?;
                    continue;
                }
                let sr = eps.iter().map(|e| e.success).sum::<f64>() / eps.len() as f64;
                // White to the strategy's colour: the heat is the strategy's own hue.
                let base = crate::charts::strategy_colour(&self.data.strategies[row.0]);
                let mix = |v: u8| (255.0 - (255.0 - v as f64) * sr).round() as u8;
                let fill = RGBColor(mix(base.0), mix(base.1), mix(base.2));
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.48, y - 0.45), (x + 0.48, y + 0.45)],
                    fill.filled(),
                )))?;
                let ink = if sr > 0.6 { WHITE } else { BLACK };
                chart.draw_series(std::iter::once(Text::new(
                    format!("{:.0}", 100.0 * sr),
                    (x - 0.1, y + 0.4),
                    font(15).into_font().color(&ink),
                )))?;
                chart.draw_series(std::iter::once(Text::new(
                    format!("n={}", eps.len()),
                    (x - 0.1, y - 0.08),
                    font(11).into_font().color(&ink),
                )))?;
            }
        }
        Ok(())
    }
}

/// The outcomes in stacking order: success, then the failure labels (docs/TASK.md §3.1).
const OUTCOMES: [(&str, RGBColor); 8] = [
    ("success", RGBColor(46, 160, 67)),
    ("detection", RGBColor(255, 187, 120)),
    ("misidentify", RGBColor(214, 39, 40)),
    ("explore", RGBColor(158, 218, 229)),
    ("plateau", RGBColor(127, 127, 127)),
    ("loop", RGBColor(196, 156, 148)),
    ("stairs", RGBColor(148, 103, 189)),
    ("localization", RGBColor(23, 190, 207)),
];

/// How episodes ended, as shares of each row's episodes.
struct Outcomes<'a> {
    data: &'a ReportData,
}

impl Drawing for Outcomes<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let rows = self.data.rows();
        let n = rows.len().max(1);
        let (labels, label_px) = self.data.row_labels();
        let area = root.titled("How episodes ended (share of episodes)", font(24))?;
        let (w, _) = area.dim_in_pixel();
        let (plot, key) = area.split_horizontally(w.saturating_sub(170));
        let mut chart = ChartBuilder::on(&plot)
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(label_px)
            .build_cartesian_2d(0.0..100.0, row_axis(n))?;
        let names = labels.clone();
        chart
            .configure_mesh()
            .disable_y_mesh()
            .x_desc("episodes (%)")
            .x_label_formatter(&|x: &f64| crate::charts::trim_number(*x))
            .max_light_lines(1)
            .y_label_formatter(&move |y: &f64| row_name(&names, *y))
            .label_style(font(14))
            .axis_desc_style(font(16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        let shares: Vec<Vec<f64>> = rows
            .iter()
            .map(|&row| {
                let eps: Vec<&EpisodeResult> = self.data.episodes(row).collect();
                let total = eps.len().max(1) as f64;
                OUTCOMES
                    .iter()
                    .map(|(name, _)| {
                        100.0 * eps.iter().filter(|e| outcome(e) == *name).count() as f64 / total
                    })
                    .collect()
            })
            .collect();
        for (o, (_, colour)) in OUTCOMES.iter().enumerate() {
            let bars = shares.iter().enumerate().filter_map(|(k, sh)| {
                let start: f64 = sh[..o].iter().sum();
                let y = row_y(k, n);
                (sh[o] > 0.0).then(|| {
                    Rectangle::new(
                        [(start, y - 0.36), (start + sh[o], y + 0.36)],
                        colour.filled(),
                    )
                })
            });
            chart.draw_series(bars)?;
        }
        // The key, outside the bars: the outcomes that occur, in stacking order.
        let mut y = 40;
        for (o, (name, colour)) in OUTCOMES.iter().enumerate() {
            if shares.iter().all(|sh| sh[o] == 0.0) {
                continue;
            }
            key.draw(&Rectangle::new([(10, y), (26, y + 14)], colour.filled()))?;
            key.draw_text(name, &font(14).into_text_style(&key), (32, y))?;
            y += 22;
        }
        Ok(())
    }
}

/// `success` or the failure label of an episode.
fn outcome(e: &EpisodeResult) -> &'static str {
    if e.success > 0.5 {
        return "success";
    }
    e.failure_mode.map_or("explore", |m| m.name())
}

/// The line series of every row: `points(row)` gives its points; later runs are dashed.
fn row_series(
    data: &ReportData,
    points: impl Fn((usize, usize)) -> Vec<(f64, f64, f64, f64)>,
) -> Vec<Series> {
    data.rows()
        .into_iter()
        .map(|row| Series {
            label: data.row_label(row),
            strategy: data.strategies[row.0].clone(),
            dashed: row.1 > 0,
            points: points(row),
        })
        .collect()
}

/// Share of episodes (%) succeeded by step t, a step curve per row.
fn success_by_step(data: &ReportData) -> Vec<Series> {
    row_series(data, |row| {
        let eps: Vec<&EpisodeResult> = data.episodes(row).collect();
        let n = eps.len().max(1) as f64;
        let mut steps: Vec<u32> = eps
            .iter()
            .filter(|e| e.success > 0.5)
            .map(|e| e.num_steps)
            .collect();
        steps.sort_unstable();
        let last = data
            .runs
            .iter()
            .flat_map(|r| r.results.iter().map(|e| e.num_steps))
            .max()
            .unwrap_or(0) as f64;
        let mut pts = vec![(0.0, 0.0, 0.0, 0.0)];
        for (k, &t) in steps.iter().enumerate() {
            let before = 100.0 * k as f64 / n;
            let after = 100.0 * (k + 1) as f64 / n;
            pts.push((t as f64, before, before, before));
            pts.push((t as f64, after, after, after));
        }
        let end = 100.0 * steps.len() as f64 / n;
        pts.push((last, end, end, end));
        pts
    })
}

/// Start-distance bins of the SPL chart: quintiles of all the report's episodes.
const DISTANCE_BINS: usize = 5;

/// Mean SPL (%) per quintile of start geodesic distance (pooled over every run, so all rows
/// share the bins) with bootstrap 95 % intervals, at the bin's median distance.
fn spl_by_distance(data: &ReportData) -> Vec<Series> {
    let mut all: Vec<f64> = data
        .runs
        .iter()
        .flat_map(|r| r.results.iter().map(|e| e.start_geodesic_distance))
        .collect();
    all.sort_by(f64::total_cmp);
    let at = |q: f64| all[((q * all.len() as f64) as usize).min(all.len().saturating_sub(1))];
    let edges: Vec<f64> = (1..DISTANCE_BINS)
        .map(|k| at(k as f64 / DISTANCE_BINS as f64))
        .collect();
    let centres: Vec<f64> = (0..DISTANCE_BINS)
        .map(|k| at((k as f64 + 0.5) / DISTANCE_BINS as f64))
        .collect();
    let bin = |d: f64| edges.iter().filter(|e| d >= **e).count();
    row_series(data, |row| {
        let mut bins: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
        for e in data.episodes(row) {
            bins.entry(bin(e.start_geodesic_distance))
                .or_default()
                .push(e.spl);
        }
        let seed = data.runs[row.1].seed;
        bins.into_iter()
            .map(|(b, v)| {
                let e = bootstrap(&v, 1000, seed ^ b as u64);
                (centres[b], 100.0 * e.mean, 100.0 * e.lo, 100.0 * e.hi)
            })
            .collect()
    })
}

/// Mean and bootstrap 95 % interval of a per-episode number of a row.
fn per_episode(
    data: &ReportData,
    row: (usize, usize),
    f: impl Fn(&EpisodeResult) -> f64,
) -> Estimate {
    let v: Vec<f64> = data.episodes(row).map(f).collect();
    bootstrap(&v, 1000, data.runs[row.1].seed ^ 7)
}

/// Upper end of an axis: a little above the largest value, at least `floor`.
fn axis_max(values: impl Iterator<Item = f64>, floor: f64) -> f64 {
    values.filter(|v| v.is_finite()).fold(floor, f64::max) * 1.15
}

/// Draws every chart of `data` into `dir` as PNG and SVG; returns the PNG paths in
/// [`Chart::ALL`] order.
pub fn write_charts(data: &ReportData, dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let rows = data.rows();
    let bar_height = (160 + ROW_PX * rows.len() as u32).max(320);
    let pct = |e: Estimate| Estimate {
        mean: 100.0 * e.mean,
        lo: 100.0 * e.lo,
        hi: 100.0 * e.hi,
    };
    let sr_spl = Bars {
        data,
        title: "SR and SPL per strategy (95 % intervals: Wilson for SR, bootstrap for SPL)",
        panels: vec![
            (
                "success rate (%)".into(),
                (0.0, 110.0),
                Box::new(|row| pct(data.summary(row).sr)),
            ),
            (
                "SPL (%)".into(),
                (0.0, 110.0),
                Box::new(|row| pct(data.summary(row).spl)),
            ),
        ],
    };
    let calls_max = axis_max(
        rows.iter()
            .map(|&r| per_episode(data, r, |e| e.vlm_calls as f64).hi),
        1.0,
    );
    let latency_max = axis_max(
        rows.iter()
            .map(|&r| per_episode(data, r, |e| e.vlm_latency_s).hi),
        1.0,
    );
    let vlm = Bars {
        data,
        title: "VLM use per episode (means, bootstrap 95 % intervals; latency simulated for the simulated backend)",
        panels: vec![
            (
                "VLM calls per episode".into(),
                (0.0, calls_max),
                Box::new(|row| per_episode(data, row, |e| e.vlm_calls as f64)),
            ),
            (
                "VLM latency per episode (s)".into(),
                (0.0, latency_max),
                Box::new(|row| per_episode(data, row, |e| e.vlm_latency_s)),
            ),
        ],
    };
    let budget = success_by_step(data);
    let distance = spl_by_distance(data);
    let mut paths = Vec::new();
    for chart in Chart::ALL {
        let png = dir.join(format!("{}.png", chart.stem()));
        let svg = dir.join(format!("{}.svg", chart.stem()));
        match chart {
            Chart::SrSpl => both(&sr_spl, (1200, bar_height), &png, &svg)?,
            Chart::SrByCategory => {
                let width = 300 + 110 * data.categories().len() as u32;
                both(&Heat { data }, (width.max(900), bar_height), &png, &svg)?
            }
            Chart::FailureModes => both(&Outcomes { data }, (1100, bar_height + 60), &png, &svg)?,
            Chart::SuccessByStep => both(
                &LineChart {
                    title: "Episodes succeeded by step t (a step budget of t)",
                    x_label: "step budget t (actions)",
                    y_label: "episodes succeeded (%)",
                    y_range: (0.0, 100.0),
                    series: &budget,
                    markers: false,
                },
                crate::charts::LINE_CHART_SIZE,
                &png,
                &svg,
            )?,
            Chart::SplByDistance => both(
                &LineChart {
                    title: "SPL against start geodesic distance (quintile bins, bootstrap 95 % intervals)",
                    x_label: "start geodesic distance (m, median of the bin)",
                    y_label: "SPL (%)",
                    y_range: (0.0, 100.0),
                    series: &distance,
                    markers: true,
                },
                crate::charts::LINE_CHART_SIZE,
                &png,
                &svg,
            )?,
            Chart::Vlm => both(&vlm, (1200, bar_height), &png, &svg)?,
        }
        paths.push(png);
    }
    Ok(paths)
}

fn both(d: &impl Drawing, size: (u32, u32), png: &Path, svg: &Path) -> Result<()> {
    write_png(d, size, png)?;
    write_svg(d, size, svg)
}

/// What `ferret report` wrote.
#[derive(Debug, Clone)]
pub struct ReportFiles {
    /// The HTML page (charts embedded).
    pub html: PathBuf,
    /// The Markdown page (charts linked).
    pub markdown: PathBuf,
    /// The chart PNGs (SVGs beside them).
    pub charts: Vec<PathBuf>,
}

/// Folder of a run's own report.
pub const REPORT_DIR: &str = "report";

/// Writes a run folder's own report into `RUN_DIR/report/`.
pub fn write_folder_report(dir: &Path) -> Result<ReportFiles> {
    write_report(&[dir.to_path_buf()], &dir.join(REPORT_DIR))
}

/// Writes the report of `dirs` into `out`.
pub fn write_report(dirs: &[PathBuf], out: &Path) -> Result<ReportFiles> {
    let data = ReportData::load(dirs)?;
    let charts = write_charts(&data, out)?;
    let html = out.join("report.html");
    std::fs::write(&html, html_page(&data, &charts, out)?)
        .with_context(|| format!("{}: cannot write", html.display()))?;
    let markdown = out.join("report.md");
    std::fs::write(&markdown, markdown_page(&data, &charts, out))
        .with_context(|| format!("{}: cannot write", markdown.display()))?;
    Ok(ReportFiles {
        html,
        markdown,
        charts,
    })
}

/// The table of every (strategy, run): episodes, SR, SPL, SoftSPL with intervals.
fn table_rows(data: &ReportData) -> Vec<[String; 6]> {
    data.rows()
        .into_iter()
        .map(|row| {
            let m = data.summary(row);
            let cell = |e: Estimate| {
                format!(
                    "{:.1} [{:.1}, {:.1}]",
                    100.0 * e.mean,
                    100.0 * e.lo,
                    100.0 * e.hi
                )
            };
            [
                data.strategies[row.0].clone(),
                data.runs[row.1].name.clone(),
                m.episodes.to_string(),
                cell(m.sr),
                cell(m.spl),
                cell(m.soft_spl),
            ]
        })
        .collect()
}

/// One line per run: folder, suite, commit, machine, wall time.
fn provenance(run: &RunData) -> String {
    match &run.meta {
        None => format!("{}: no run.json", run.dir.display()),
        Some(m) => {
            let wall: f64 = m.invocations.iter().filter_map(|i| i.wall_s).sum();
            let last = m.invocations.last();
            format!(
                "{}: suite `{}` (hash {}), {} episodes, ferret {} commit {}, {} ({} cores), {} invocation(s), {:.0} s wall, last started {}",
                run.dir.display(),
                m.suite,
                m.suite_hash,
                run.results.len(),
                last.map_or("?", |i| i.ferret_version.as_str()),
                last.map_or("?".to_string(), |i| i.commit.chars().take(10).collect()),
                last.map_or("?".to_string(), |i| i.machine.os.clone()),
                last.map_or(0, |i| i.machine.cores),
                m.invocations.len(),
                wall,
                last.map_or("?", |i| i.started.as_str()),
            )
        }
    }
}

/// `path` relative to `base` when it is under it or under its parent folders.
fn relative(path: &Path, base: &Path) -> String {
    let (p, b) = (
        path.canonicalize().unwrap_or_else(|_| path.to_path_buf()),
        base.canonicalize().unwrap_or_else(|_| base.to_path_buf()),
    );
    let mut up = String::new();
    let mut b = b.as_path();
    loop {
        if let Ok(rest) = p.strip_prefix(b) {
            return format!("{up}{}", rest.display());
        }
        match b.parent() {
            Some(parent) => {
                b = parent;
                up.push_str("../");
            }
            None => return p.display().to_string(),
        }
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The HTML page: provenance, table, charts as embedded PNGs, replay links.
fn html_page(data: &ReportData, charts: &[PathBuf], out: &Path) -> Result<String> {
    let mut h = String::from(
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>ferret report</title>\n<style>body{font-family:sans-serif;max-width:1240px;margin:2em auto;color:#222}table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}td:first-child,td:nth-child(2){text-align:left}img{max-width:100%;border:1px solid #eee;margin:8px 0}code{background:#f4f4f4}</style></head><body>\n<h1>ferret report</h1>\n",
    );
    h.push_str("<h2>Runs</h2>\n<ul>\n");
    for run in &data.runs {
        h.push_str(&format!(
            "<li><code>{}</code></li>\n",
            escape(&provenance(run))
        ));
    }
    h.push_str("</ul>\n<h2>Results (95 % intervals)</h2>\n<table><tr><th>strategy</th><th>run</th><th>episodes</th><th>SR %</th><th>SPL %</th><th>SoftSPL %</th></tr>\n");
    for r in table_rows(data) {
        h.push_str("<tr>");
        for c in r {
            h.push_str(&format!("<td>{}</td>", escape(&c)));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
    for (chart, png) in Chart::ALL.iter().zip(charts) {
        let title = chart.heading();
        let bytes =
            std::fs::read(png).map_err(|e| anyhow!("{}: cannot read ({e})", png.display()))?;
        let b64 = base64::engine::general_purpose::STANDARD.encode(bytes);
        let svg = png.with_extension("svg");
        h.push_str(&format!(
            "<h2>{}</h2>\n<img alt=\"{}\" src=\"data:image/png;base64,{b64}\">\n<p><a href=\"{}\">SVG</a></p>\n",
            escape(title),
            escape(title),
            escape(&relative(&svg, out))
        ));
    }
    let replays: Vec<(&RunData, &PathBuf)> = data
        .runs
        .iter()
        .flat_map(|r| r.replays.iter().map(move |p| (r, p)))
        .collect();
    if !replays.is_empty() {
        h.push_str("<h2>Replays</h2>\n<ul>\n");
        for (run, p) in replays {
            let name = p
                .file_stem()
                .map_or(String::new(), |s| s.to_string_lossy().into());
            h.push_str(&format!(
                "<li><a href=\"{}\">{}</a> ({})</li>\n",
                escape(&relative(p, out)),
                escape(&name.replace("__", " · ")),
                escape(&run.name)
            ));
        }
        h.push_str("</ul>\n");
    }
    h.push_str("</body></html>\n");
    Ok(h)
}

/// The Markdown page: the same, charts and replays linked.
fn markdown_page(data: &ReportData, charts: &[PathBuf], out: &Path) -> String {
    let mut m = String::from("# ferret report\n\n## Runs\n\n");
    for run in &data.runs {
        m.push_str(&format!("- `{}`\n", provenance(run)));
    }
    m.push_str("\n## Results (95 % intervals)\n\n| strategy | run | episodes | SR % | SPL % | SoftSPL % |\n|---|---|---:|---:|---:|---:|\n");
    for r in table_rows(data) {
        m.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    for (chart, png) in Chart::ALL.iter().zip(charts) {
        let title = chart.heading();
        m.push_str(&format!(
            "\n## {title}\n\n![{title}]({})\n",
            relative(png, out)
        ));
    }
    let replays: Vec<&PathBuf> = data.runs.iter().flat_map(|r| &r.replays).collect();
    if !replays.is_empty() {
        m.push_str("\n## Replays\n\n");
        for p in replays {
            let name = p
                .file_stem()
                .map_or(String::new(), |s| s.to_string_lossy().into());
            m.push_str(&format!(
                "- [{}]({})\n",
                name.replace("__", " · "),
                relative(p, out)
            ));
        }
    }
    m
}
