//! `ferret train stubborn`: collect labelled goal candidates by running a suite's Stubborn
//! agents with the classifier off, fit the per-category Naive Bayes, write the model file.

use std::path::Path;

use anyhow::{Result, anyhow, bail};
use ferret_components::stubborn::StubbornModelFile;
use ferret_systems::strategies::StubbornClassifier;
use ferret_systems::strategies::StubbornSamples;

use crate::runner::{RunOptions, run_suite};
use crate::suite::Suite;

/// What training did, per category: (positive, negative, training accuracy).
pub type TrainReport = Vec<(String, usize, usize, f64)>;

/// Runs the suite's `stubborn` entries in collect mode, fits and writes `out`.
pub fn train_stubborn(suite: &Suite, out: &Path, parallel: Option<usize>) -> Result<TrainReport> {
    let mut suite = suite.clone();
    suite.strategies.retain(|s| s.name == "stubborn");
    if suite.strategies.is_empty() {
        bail!(
            "suite {}: no `stubborn` strategy to collect candidates with",
            suite.name
        );
    }
    for s in &mut suite.strategies {
        let mut params = match &s.params {
            ron::Value::Map(m) => m.clone(),
            ron::Value::Unit => ron::Map::new(),
            other => bail!(
                "suite {}: stubborn params must be a struct, not {other:?}",
                suite.name
            ),
        };
        params.insert(
            ron::Value::String("identification".into()),
            ron::Value::String("collect".into()),
        );
        s.params = ron::Value::Map(params);
    }
    // Episodes resumed from an old folder would yield no candidates: always start afresh.
    let work = std::env::temp_dir().join(format!(
        "ferret-train-{}-{}",
        suite.name,
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&work);
    let samples = StubbornSamples::default();
    let log = samples.clone();
    let options = RunOptions {
        parallel,
        progress: true,
        ..Default::default()
    };
    let report = run_suite(&suite, &work, &options, move |app| {
        app.insert_resource(log);
    });
    let _ = std::fs::remove_dir_all(&work);
    report?;
    let mut samples = std::mem::take(&mut *samples.0.lock().map_err(|_| anyhow!("sample log"))?);
    // Parallel agents push in step order; sort by episode (stable: chronological within one).
    samples.sort_by(|a, b| a.episode.cmp(&b.episode));
    if samples.is_empty() {
        bail!(
            "suite {}: the episodes produced no goal candidates",
            suite.name
        );
    }
    let file = StubbornModelFile {
        trained_on: format!(
            "suite {} (seed {}), {} candidates",
            suite.name,
            suite.seed,
            samples.len()
        ),
        alpha: 1.0,
        samples,
    };
    let classifier = StubbornClassifier::fit(&file).map_err(|e| anyhow!(e))?;
    let mut report = TrainReport::new();
    for category in classifier.categories() {
        let own: Vec<_> = file
            .samples
            .iter()
            .filter(|s| s.category == category)
            .collect();
        let positive = own.iter().filter(|s| s.label).count();
        let correct = own
            .iter()
            .filter(|s| classifier.accepts(category, &s.features) == Some(s.label))
            .count();
        report.push((
            category.name().to_string(),
            positive,
            own.len() - positive,
            correct as f64 / own.len() as f64,
        ));
    }
    let text = ron::ser::to_string_pretty(&file, ron::ser::PrettyConfig::default())?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| anyhow!("{}: {e}", dir.display()))?;
    }
    std::fs::write(out, text + "\n").map_err(|e| anyhow!("{}: {e}", out.display()))?;
    Ok(report)
}
