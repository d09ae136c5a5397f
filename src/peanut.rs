//! PEANUT's model pipeline: `ferret collect peanut` (maps from explore-only runs as
//! safetensors samples), `ferret train peanut` (the U-Net on the CPU with candle) and `ferret
//! eval peanut-model` (average precision and ROC AUC per goal against the prior and a uniform
//! baseline, on held-out houses).

use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result, anyhow, bail};
use candle_core::{Device, Tensor, Var};
use ferret_components::grid::{Cell, GridWindow};
use ferret_components::priors::Priors;
use ferret_components::strategy::parse_params;
use ferret_scenes::Category;
use ferret_systems::kit::cells::components_of;
use ferret_systems::strategies::peanut_collect::{
    PeanutCollection, SNAPSHOT_EVERY, SNAPSHOTS, sample_file,
};
use ferret_systems::strategies::peanut_input::{
    EXPLORED_PIXEL, INPUT_CHANNELS, INPUT_SIDE, OUTPUT_CHANNELS,
};
use ferret_systems::strategies::peanut_model::input_tensor;
use ferret_systems::strategies::{
    PEANUT_CLASSES, PEANUT_PRIOR_SIGMA_M, Peanut, PeanutNet, centroid, prior_prediction,
};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::runner::{RunOptions, run_suite};
use crate::suite::Suite;

const PLANE: usize = INPUT_SIDE * INPUT_SIDE;

/// What a collection folder holds (`manifest.json`).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Manifest {
    /// Suite the maps come from.
    pub suite: String,
    /// Its seed.
    pub seed: u64,
    /// Episodes run.
    pub episodes: usize,
    /// Episodes kept (one sample file each).
    pub kept: usize,
    /// Episodes dropped by the keep rule (no semantics, or ≤ 4,000 cells explored).
    pub dropped: usize,
    /// Samples (snapshots) in the kept files.
    pub samples: usize,
    /// Houses of the kept episodes.
    pub houses: usize,
    /// Steps between snapshots.
    pub snapshot_every: u32,
    /// Snapshots per episode.
    pub snapshots: u32,
    /// The input layout, channel by channel.
    pub channels: Vec<String>,
}

/// The input channels' names, in order.
pub fn channel_names() -> Vec<String> {
    let mut names: Vec<String> = ["obstacle", "explored", "current_location", "past_locations"]
        .map(String::from)
        .to_vec();
    names.extend(PEANUT_CLASSES.iter().map(|k| k.name().to_string()));
    names
}

/// Runs the suite's `peanut` agents in collect mode into `dir` (resuming: finished episodes
/// are skipped) and writes `dir/manifest.json`.
pub fn collect(suite: &Suite, dir: &Path, parallel: Option<usize>) -> Result<Manifest> {
    for s in &suite.strategies {
        let collecting = matches!(s.name.as_str(), "peanut" | "peanut_llm")
            && parse_params::<Peanut>(&s.params).is_ok_and(|p| p.collect);
        if !collecting {
            bail!(
                "suite {}: strategy {} must be `peanut` with `collect: true` to collect maps",
                suite.name,
                s.name
            );
        }
    }
    let last = SNAPSHOT_EVERY * SNAPSHOTS;
    if suite.task.step_limit < last {
        bail!(
            "suite {}: task.step_limit {} is under the {last} steps the snapshots need",
            suite.name,
            suite.task.step_limit
        );
    }
    std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    let errors = Arc::new(Mutex::new(Vec::new()));
    let collection = PeanutCollection {
        dir: dir.to_path_buf(),
        errors: errors.clone(),
    };
    let options = RunOptions {
        parallel,
        progress: true,
        ..Default::default()
    };
    run_suite(suite, &dir.join("run"), &options, move |app| {
        app.insert_resource(collection);
    })?;
    let errors = errors.lock().map_err(|_| anyhow!("collection errors"))?;
    if let Some(e) = errors.first() {
        bail!(
            "{} sample files could not be written; first: {e}",
            errors.len()
        );
    }
    let manifest = manifest_of(suite, dir)?;
    let text = serde_json::to_string_pretty(&manifest)?;
    std::fs::write(dir.join("manifest.json"), text + "\n")?;
    Ok(manifest)
}

/// The manifest of a collection folder: episodes from the run's results, samples from the
/// files.
fn manifest_of(suite: &Suite, dir: &Path) -> Result<Manifest> {
    let lines = std::fs::read_to_string(dir.join("run/episodes.jsonl")).unwrap_or_default();
    let (mut episodes, mut kept, mut samples) = (0, 0, 0);
    let mut houses = BTreeSet::new();
    for line in lines.lines().filter(|l| !l.trim().is_empty()) {
        let v: serde_json::Value = serde_json::from_str(line)?;
        let id = v["episode_id"].as_str().unwrap_or_default();
        episodes += 1;
        let path = sample_file(dir, id);
        if path.exists() {
            let file = SampleFile::read(&path)?;
            kept += 1;
            samples += file.count;
            houses.insert(file.house);
        }
    }
    Ok(Manifest {
        suite: suite.name.clone(),
        seed: suite.seed,
        episodes,
        kept,
        dropped: episodes - kept,
        samples,
        houses: houses.len(),
        snapshot_every: SNAPSHOT_EVERY,
        snapshots: SNAPSHOTS,
        channels: channel_names(),
    })
}

/// One episode's samples as read back.
pub struct SampleFile {
    /// Scene (house) id.
    pub house: String,
    /// Snapshots.
    pub count: usize,
    /// Inputs, [count, 13, 60, 60].
    pub input: Vec<u8>,
    /// Targets, [count, 6, 60, 60].
    pub target: Vec<u8>,
}

impl SampleFile {
    /// Reads and checks a file written by collection.
    pub fn read(path: &Path) -> Result<SampleFile> {
        let bytes = std::fs::read(path).with_context(|| format!("{}", path.display()))?;
        let bad = |what: String| anyhow!("{}: {what}", path.display());
        let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes)
            .map_err(|e| bad(format!("not a safetensors file: {e}")))?;
        let house = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get("scene_id").cloned())
            .ok_or_else(|| bad("no scene_id in the metadata".into()))?;
        let st = safetensors::SafeTensors::deserialize(&bytes)
            .map_err(|e| bad(format!("not a safetensors file: {e}")))?;
        let get = |name: &str, channels: usize| -> Result<(usize, Vec<u8>)> {
            let t = st.tensor(name).map_err(|e| bad(format!("{name}: {e}")))?;
            let shape = t.shape();
            if t.dtype() != safetensors::Dtype::U8
                || shape.len() != 4
                || shape[1..] != [channels, INPUT_SIDE, INPUT_SIDE]
            {
                return Err(bad(format!(
                    "{name} is {:?} {shape:?}, expected U8 [n, {channels}, {INPUT_SIDE}, {INPUT_SIDE}]",
                    t.dtype()
                )));
            }
            Ok((shape[0], t.data().to_vec()))
        };
        let (count, input) = get("input", INPUT_CHANNELS)?;
        let (n, target) = get("target", OUTPUT_CHANNELS)?;
        if n != count {
            return Err(bad(format!("{count} inputs but {n} targets")));
        }
        Ok(SampleFile {
            house,
            count,
            input,
            target,
        })
    }
}

/// Every sample of a collection folder: (house, input, target) per snapshot, files in name
/// order.
fn read_samples(dir: &Path) -> Result<Vec<(String, Vec<u8>, Vec<u8>)>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("data folder {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "safetensors"))
        .collect();
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let file = SampleFile::read(&f)?;
        for k in 0..file.count {
            out.push((
                file.house.clone(),
                file.input[k * INPUT_CHANNELS * PLANE..(k + 1) * INPUT_CHANNELS * PLANE].to_vec(),
                file.target[k * OUTPUT_CHANNELS * PLANE..(k + 1) * OUTPUT_CHANNELS * PLANE]
                    .to_vec(),
            ));
        }
    }
    if out.is_empty() {
        bail!(
            "data folder {}: no samples (run `ferret collect peanut --out {}`)",
            dir.display(),
            dir.display()
        );
    }
    Ok(out)
}

/// Applies one of the 8 symmetries of the square (`t`: bit 0 flip columns, bit 1 flip rows,
/// bit 2 transpose) to every 60 × 60 plane of `planes`.
pub fn dihedral(planes: &[u8], t: u8) -> Vec<u8> {
    let n = INPUT_SIDE;
    let mut out = vec![0u8; planes.len()];
    for (src, dst) in planes.chunks(PLANE).zip(out.chunks_mut(PLANE)) {
        for r in 0..n {
            for c in 0..n {
                let (mut rr, mut cc) = (r, c);
                if t & 4 != 0 {
                    (rr, cc) = (cc, rr);
                }
                if t & 2 != 0 {
                    rr = n - 1 - rr;
                }
                if t & 1 != 0 {
                    cc = n - 1 - cc;
                }
                dst[rr * n + cc] = src[r * n + c];
            }
        }
    }
    out
}

/// Training settings (`ferret train peanut`).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct TrainOptions {
    /// Epochs over the training split.
    pub epochs: usize,
    /// Samples per step.
    pub batch: usize,
    /// Adam's learning rate (PEANUT: 5e-4).
    pub learning_rate: f64,
    /// Seed of the initial weights, the shuffles and the augmentations.
    pub seed: u64,
    /// Every n-th house (sorted by id) is held out for validation.
    pub validation_every: usize,
    /// Stop after this many steps (`None`: all epochs); for tests.
    pub max_steps: Option<usize>,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            epochs: 12,
            batch: 16,
            learning_rate: 5e-4,
            seed: 0,
            validation_every: 5,
            max_steps: None,
        }
    }
}

/// The card written beside the weights (`<model>.ron`).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct ModelCard {
    /// The architecture.
    pub model: String,
    /// The data folder's manifest suite and seed.
    pub data_suite: String,
    /// Training samples and houses.
    pub train_samples: usize,
    /// Houses trained on.
    pub train_houses: usize,
    /// Validation samples.
    pub validation_samples: usize,
    /// Houses held out for validation.
    pub validation_houses: usize,
    /// Settings.
    pub options: TrainOptions,
    /// Epochs done.
    pub epochs_done: usize,
    /// Mean masked BCE on the validation split after each epoch.
    pub validation_loss: Vec<f32>,
    /// Average precision per goal on the validation split (Category::GOALS order).
    pub validation_ap: Vec<(String, f64)>,
    /// Training wall time (s) of the last invocation.
    pub seconds: f64,
    /// `git rev-parse HEAD` of the tree that trained it.
    pub ferret_commit: String,
}

/// The checkpoint's state beside its tensors.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
struct CheckpointState {
    options: TrainOptions,
    samples: usize,
    epochs_done: usize,
    step: usize,
    validation_loss: Vec<f32>,
}

/// Adam (Kingma & Ba) over the net's variables, its moments kept for checkpoints.
struct Adam {
    vars: Vec<Var>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    step: usize,
    lr: f64,
}

impl Adam {
    const B1: f64 = 0.9;
    const B2: f64 = 0.999;
    const EPS: f64 = 1e-8;

    fn new(vars: Vec<Var>, lr: f64) -> candle_core::Result<Adam> {
        let zeros = |v: &Var| v.as_tensor().zeros_like();
        Ok(Adam {
            m: vars.iter().map(zeros).collect::<candle_core::Result<_>>()?,
            v: vars.iter().map(zeros).collect::<candle_core::Result<_>>()?,
            vars,
            step: 0,
            lr,
        })
    }

    fn step(&mut self, loss: &Tensor) -> candle_core::Result<()> {
        let grads = loss.backward()?;
        self.step += 1;
        let t = self.step as i32;
        let (c1, c2) = (1.0 - Self::B1.powi(t), 1.0 - Self::B2.powi(t));
        for (i, var) in self.vars.iter().enumerate() {
            let Some(g) = grads.get(var.as_tensor()) else {
                continue;
            };
            // Detached: the moments and weights must not carry the graph of every earlier step.
            let g = g.detach();
            self.m[i] = ((&self.m[i] * Self::B1)? + (&g * (1.0 - Self::B1))?)?.detach();
            self.v[i] = ((&self.v[i] * Self::B2)? + (g.sqr()? * (1.0 - Self::B2))?)?.detach();
            let update = ((&self.m[i] / c1)? / ((&self.v[i] / c2)?.sqrt()? + Self::EPS)?)?;
            var.set(&(var.as_tensor().detach() - (update * self.lr)?)?.detach())?;
        }
        Ok(())
    }
}

/// Mean masked BCE with logits of a batch: over the pixels unexplored in the input (the
/// prediction is zeroed where explored), every goal channel, unweighted as PEANUT's.
fn masked_bce(logits: &Tensor, target: &Tensor, mask: &Tensor) -> candle_core::Result<Tensor> {
    let bce =
        ((logits.relu()? - (logits * target)?)? + (logits.abs()?.neg()?.exp()? + 1.0)?.log()?)?;
    let masked = bce.broadcast_mul(mask)?;
    let n = (mask.sum_all()? * OUTPUT_CHANNELS as f64)?;
    masked.sum_all()? / (n + 1e-6)?
}

/// A batch as tensors: inputs, targets, unexplored mask [B, 1, 60, 60].
fn batch_tensors(samples: &[(&[u8], &[u8])]) -> candle_core::Result<(Tensor, Tensor, Tensor)> {
    let b = samples.len();
    let inputs: Vec<u8> = samples
        .iter()
        .flat_map(|(i, _)| i.iter().copied())
        .collect();
    let targets: Vec<f32> = samples
        .iter()
        .flat_map(|(_, t)| t.iter().map(|&v| v as f32))
        .collect();
    let mask: Vec<f32> = samples
        .iter()
        .flat_map(|(i, _)| {
            i[PLANE..2 * PLANE]
                .iter()
                .map(|&e| f32::from(u8::from(e < EXPLORED_PIXEL)))
        })
        .collect();
    Ok((
        input_tensor(&inputs, b)?,
        Tensor::from_vec(
            targets,
            (b, OUTPUT_CHANNELS, INPUT_SIDE, INPUT_SIDE),
            &Device::Cpu,
        )?,
        Tensor::from_vec(mask, (b, 1, INPUT_SIDE, INPUT_SIDE), &Device::Cpu)?,
    ))
}

/// Splits samples by house: every `every`-th house (sorted by id) is validation.
fn split_by_house(
    samples: &[(String, Vec<u8>, Vec<u8>)],
    every: usize,
) -> (Vec<usize>, Vec<usize>, usize, usize) {
    let houses: Vec<&String> = samples
        .iter()
        .map(|s| &s.0)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let held: BTreeSet<&String> = houses
        .iter()
        .enumerate()
        .filter(|(k, _)| every > 0 && k % every == every - 1)
        .map(|(_, h)| *h)
        .collect();
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for (k, s) in samples.iter().enumerate() {
        if held.contains(&s.0) {
            val.push(k)
        } else {
            train.push(k)
        }
    }
    (train, val, houses.len() - held.len(), held.len())
}

/// Trains the model on the samples of `data` and writes `out` with its card; a checkpoint
/// beside `out` (`<out>.ckpt.*`) is written every epoch and resumed from.
pub fn train(data: &Path, out: &Path, options: &TrainOptions) -> Result<ModelCard> {
    let started = std::time::Instant::now();
    let samples = read_samples(data)?;
    let manifest: Option<Manifest> = std::fs::read_to_string(data.join("manifest.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let (train_idx, val_idx, train_houses, val_houses) =
        split_by_house(&samples, options.validation_every);
    if train_idx.is_empty() {
        bail!("data folder {}: every house is held out", data.display());
    }
    let (net, vars) = PeanutNet::init(options.seed)?;
    let mut adam = Adam::new(vars, options.learning_rate)?;
    let ckpt = out.with_extension("ckpt.safetensors");
    let ckpt_state = out.with_extension("ckpt.json");
    let mut state = CheckpointState {
        options: options.clone(),
        samples: samples.len(),
        epochs_done: 0,
        step: 0,
        validation_loss: Vec::new(),
    };
    if let Ok(text) = std::fs::read_to_string(&ckpt_state) {
        let saved: CheckpointState =
            serde_json::from_str(&text).with_context(|| format!("{}", ckpt_state.display()))?;
        let same = saved.samples == state.samples
            && TrainOptions {
                epochs: options.epochs,
                ..saved.options.clone()
            } == *options;
        if same {
            let tensors = candle_core::safetensors::load(&ckpt, &Device::Cpu)
                .with_context(|| format!("{}", ckpt.display()))?;
            restore(&mut adam, &tensors)?;
            adam.step = saved.step;
            eprintln!(
                "resuming from {} after epoch {}",
                ckpt.display(),
                saved.epochs_done
            );
            state = saved;
            state.options.epochs = options.epochs;
        } else {
            eprintln!(
                "{}: another data set or settings; starting afresh",
                ckpt_state.display()
            );
        }
    }
    let steps_per_epoch = train_idx.len().div_ceil(options.batch);
    let total = options
        .max_steps
        .unwrap_or(steps_per_epoch * options.epochs)
        .min(steps_per_epoch * options.epochs);
    let bar = indicatif::ProgressBar::new(total as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} steps  {msg}  ETA {eta}",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    bar.set_position(state.step as u64);
    let mut losses = Vec::new();
    while state.epochs_done < options.epochs && state.step < total {
        let epoch = state.epochs_done;
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ (epoch as u64 + 1) * 0x9E37_79B9);
        let mut order = train_idx.clone();
        order.shuffle(&mut rng);
        // Checkpoints are taken at epoch ends, so an epoch always runs from its start.
        for chunk in order.chunks(options.batch) {
            let augmented: Vec<(Vec<u8>, Vec<u8>)> = chunk
                .iter()
                .map(|&k| {
                    let t: u8 = rng.random_range(0..8);
                    (dihedral(&samples[k].1, t), dihedral(&samples[k].2, t))
                })
                .collect();
            let refs: Vec<(&[u8], &[u8])> = augmented
                .iter()
                .map(|(i, t)| (i.as_slice(), t.as_slice()))
                .collect();
            let (x, y, m) = batch_tensors(&refs)?;
            let loss = masked_bce(&net.logits(&x)?, &y, &m)?;
            adam.step(&loss)?;
            let l = loss.to_scalar::<f32>()?;
            losses.push(l);
            state.step += 1;
            bar.set_position(state.step as u64);
            let recent = &losses[losses.len().saturating_sub(50)..];
            bar.set_message(format!(
                "epoch {}  loss {:.4}",
                epoch + 1,
                recent.iter().sum::<f32>() / recent.len() as f32
            ));
            if state.step >= total {
                break;
            }
        }
        if state.step >= (epoch + 1) * steps_per_epoch {
            state.epochs_done += 1;
            let vl = validation_loss(&net, &samples, &val_idx)?;
            let line = format!(
                "epoch {}: validation loss {vl:.4} ({:.0} s)",
                epoch + 1,
                started.elapsed().as_secs_f64()
            );
            // Without a terminal the bar is hidden: the epoch lines are the log.
            if bar.is_hidden() {
                eprintln!("{line}");
            } else {
                bar.println(line);
            }
            state.validation_loss.push(vl);
            save_checkpoint(&adam, &state, &ckpt, &ckpt_state)?;
        }
    }
    bar.finish_and_clear();
    let aps = if val_idx.is_empty() {
        Vec::new()
    } else {
        let scores = score_samples(&samples, &val_idx, &[Scorer::Learned(&net)])?;
        scores
            .into_iter()
            .map(|(k, s)| (k.name().to_string(), s[0].0))
            .collect()
    };
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    net.save(out).map_err(|e| anyhow!(e))?;
    let card = ModelCard {
        model: "U-Net (space-to-depth 2, 24/64 channels) over 13 × 60 × 60 maps at 40 cm".into(),
        data_suite: manifest.map_or_else(
            || data.display().to_string(),
            |m| format!("{} (seed {}), {}", m.suite, m.seed, data.display()),
        ),
        train_samples: train_idx.len(),
        train_houses,
        validation_samples: val_idx.len(),
        validation_houses: val_houses,
        options: state.options.clone(),
        epochs_done: state.epochs_done,
        validation_loss: state.validation_loss.clone(),
        validation_ap: aps,
        seconds: started.elapsed().as_secs_f64(),
        ferret_commit: git_commit(),
    };
    let text = ron::ser::to_string_pretty(&card, ron::ser::PrettyConfig::default())?;
    std::fs::write(out.with_extension("ron"), text + "\n")?;
    // The run finished: its checkpoint is not to be resumed from.
    let _ = std::fs::remove_file(&ckpt);
    let _ = std::fs::remove_file(&ckpt_state);
    Ok(card)
}

/// The training losses a short run gives (for the overfit test): mean masked BCE per step.
pub fn train_steps(
    samples: &[(Vec<u8>, Vec<u8>)],
    steps: usize,
    lr: f64,
    seed: u64,
) -> Result<(PeanutNet, Vec<f32>)> {
    let (net, vars) = PeanutNet::init(seed)?;
    let mut adam = Adam::new(vars, lr)?;
    let refs: Vec<(&[u8], &[u8])> = samples
        .iter()
        .map(|(i, t)| (i.as_slice(), t.as_slice()))
        .collect();
    let (x, y, m) = batch_tensors(&refs)?;
    let mut losses = Vec::new();
    for _ in 0..steps {
        let loss = masked_bce(&net.logits(&x)?, &y, &m)?;
        adam.step(&loss)?;
        losses.push(loss.to_scalar::<f32>()?);
    }
    Ok((net, losses))
}

fn restore(adam: &mut Adam, tensors: &std::collections::HashMap<String, Tensor>) -> Result<()> {
    let names = PeanutNet::variable_names();
    for (i, name) in names.iter().enumerate() {
        let get = |n: String| {
            tensors
                .get(&n)
                .cloned()
                .ok_or_else(|| anyhow!("checkpoint: tensor {n} is missing"))
        };
        adam.vars[i].set(&get(name.clone())?)?;
        adam.m[i] = get(format!("adam_m.{name}"))?;
        adam.v[i] = get(format!("adam_v.{name}"))?;
    }
    Ok(())
}

fn save_checkpoint(
    adam: &Adam,
    state: &CheckpointState,
    ckpt: &Path,
    ckpt_state: &Path,
) -> Result<()> {
    let mut tensors = std::collections::HashMap::new();
    for (i, name) in PeanutNet::variable_names().into_iter().enumerate() {
        tensors.insert(name.clone(), adam.vars[i].as_tensor().clone());
        tensors.insert(format!("adam_m.{name}"), adam.m[i].clone());
        tensors.insert(format!("adam_v.{name}"), adam.v[i].clone());
    }
    let part = ckpt.with_extension("part");
    candle_core::safetensors::save(&tensors, &part)?;
    std::fs::rename(&part, ckpt)?;
    let mut f = std::fs::File::create(ckpt_state)?;
    writeln!(f, "{}", serde_json::to_string_pretty(state)?)?;
    Ok(())
}

fn validation_loss(
    net: &PeanutNet,
    samples: &[(String, Vec<u8>, Vec<u8>)],
    idx: &[usize],
) -> Result<f32> {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for chunk in idx.chunks(32) {
        let refs: Vec<(&[u8], &[u8])> = chunk
            .iter()
            .map(|&k| (samples[k].1.as_slice(), samples[k].2.as_slice()))
            .collect();
        let (x, y, m) = batch_tensors(&refs)?;
        let l = masked_bce(&net.logits(&x)?, &y, &m)?.to_scalar::<f32>()?;
        sum += l as f64 * chunk.len() as f64;
        n += chunk.len();
    }
    Ok(if n == 0 {
        f32::NAN
    } else {
        (sum / n as f64) as f32
    })
}

fn git_commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// Who scores the pixels in the evaluation.
pub enum Scorer<'a> {
    /// The learned model.
    Learned(&'a PeanutNet),
    /// The `prior` backend on the input's semantic channels.
    Prior,
    /// The same score everywhere.
    Uniform,
}

/// Per goal category, (average precision, ROC AUC) of each scorer over the unexplored pixels
/// of the samples `idx`.
pub fn score_samples(
    samples: &[(String, Vec<u8>, Vec<u8>)],
    idx: &[usize],
    scorers: &[Scorer],
) -> Result<Vec<(Category, Vec<(f64, f64)>)>> {
    let priors = Priors::embedded();
    // (score, label) per unexplored pixel, per goal and scorer.
    let mut pooled: Vec<Vec<Vec<(f32, bool)>>> =
        vec![vec![Vec::new(); scorers.len()]; OUTPUT_CHANNELS];
    for chunk in idx.chunks(32) {
        let bytes: Vec<u8> = chunk
            .iter()
            .flat_map(|&k| samples[k].1.iter().copied())
            .collect();
        for (s, scorer) in scorers.iter().enumerate() {
            let learned = match scorer {
                Scorer::Learned(net) => Some(
                    net.predict_batch(&bytes, chunk.len())
                        .map_err(|e| anyhow!(e))?,
                ),
                _ => None,
            };
            for (j, &k) in chunk.iter().enumerate() {
                let (_, input, target) = &samples[k];
                for (g, &goal) in Category::GOALS.iter().enumerate() {
                    let prior = matches!(scorer, Scorer::Prior)
                        .then(|| prior_of_input(input, goal, &priors));
                    for p in (0..PLANE).filter(|&p| input[PLANE + p] < EXPLORED_PIXEL) {
                        let score = match (&learned, &prior) {
                            (Some(l), _) => l[(j * OUTPUT_CHANNELS + g) * PLANE + p],
                            (_, Some(prior)) => prior[p],
                            _ => 0.5,
                        };
                        pooled[g][s].push((score, target[g * PLANE + p] > 0));
                    }
                }
            }
        }
    }
    Ok(Category::GOALS
        .iter()
        .zip(pooled)
        .map(|(&goal, per_scorer)| {
            let per = per_scorer
                .into_iter()
                .map(|mut scored| (average_precision(&mut scored), roc_auc(&mut scored)))
                .collect();
            (goal, per)
        })
        .collect())
}

/// The `prior` backend's prediction of `goal` over the input's pixels: relevance-weighted
/// Gaussians (σ 1.5 m) around the objects of the semantic channels.
fn prior_of_input(input: &[u8], goal: Category, priors: &Priors) -> Vec<f32> {
    let window = GridWindow {
        r0: 0,
        c0: 0,
        rows: INPUT_SIDE as i32,
        cols: INPUT_SIDE as i32,
    };
    let mut objects = Vec::new();
    for (i, &k) in PEANUT_CLASSES.iter().enumerate() {
        if k == goal {
            continue;
        }
        let relevance = priors.relevance(goal, k);
        let channel = &input[(4 + i) * PLANE..(5 + i) * PLANE];
        let cells: Vec<Cell> = (0..PLANE)
            .filter(|&p| channel[p] > 0)
            .map(|p| Cell::new((p / INPUT_SIDE) as i32, (p % INPUT_SIDE) as i32))
            .collect();
        for object in components_of(cells) {
            objects.push((centroid(&object), relevance));
        }
    }
    let cell_m = 0.05 * ferret_systems::strategies::peanut_input::CELLS_PER_PIXEL as f32;
    prior_prediction(&window, &objects, PEANUT_PRIOR_SIGMA_M / cell_m)
}

/// Average precision (the area under the step precision–recall curve, as scikit-learn's
/// `average_precision_score`; equal scores form one threshold). Sorts `scored`.
pub fn average_precision(scored: &mut [(f32, bool)]) -> f64 {
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let positives = scored.iter().filter(|s| s.1).count();
    if positives == 0 {
        return f64::NAN;
    }
    let (mut tp, mut seen, mut ap) = (0usize, 0usize, 0.0f64);
    let mut i = 0;
    while i < scored.len() {
        let mut j = i;
        let mut group_tp = 0;
        while j < scored.len() && scored[j].0 == scored[i].0 {
            group_tp += usize::from(scored[j].1);
            j += 1;
        }
        tp += group_tp;
        seen += j - i;
        ap += group_tp as f64 / positives as f64 * (tp as f64 / seen as f64);
        i = j;
    }
    ap
}

/// ROC AUC by the rank-sum (Mann–Whitney) statistic, ties given their mean rank. Sorts
/// `scored`.
pub fn roc_auc(scored: &mut [(f32, bool)]) -> f64 {
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    let positives = scored.iter().filter(|s| s.1).count() as f64;
    let negatives = scored.len() as f64 - positives;
    if positives == 0.0 || negatives == 0.0 {
        return f64::NAN;
    }
    let (mut rank_sum, mut i) = (0.0f64, 0);
    while i < scored.len() {
        let mut j = i;
        while j < scored.len() && scored[j].0 == scored[i].0 {
            j += 1;
        }
        let mean_rank = (i + 1 + j) as f64 / 2.0;
        rank_sum += mean_rank * scored[i..j].iter().filter(|s| s.1).count() as f64;
        i = j;
    }
    (rank_sum - positives * (positives + 1.0) / 2.0) / (positives * negatives)
}

/// `ferret eval peanut-model`: AP and AUC per goal of the learned model, the prior and a
/// uniform score on every sample of `data`.
pub fn eval(data: &Path, net: &PeanutNet) -> Result<Vec<(Category, Vec<(f64, f64)>)>> {
    let samples = read_samples(data)?;
    let idx: Vec<usize> = (0..samples.len()).collect();
    score_samples(
        &samples,
        &idx,
        &[Scorer::Learned(net), Scorer::Prior, Scorer::Uniform],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn average_precision_and_auc_by_hand() {
        // Scores 0.9 (pos), 0.8 (neg), 0.7 (pos), 0.1 (neg): AP = 1·½ + ⅔·½ = 5/6; AUC = 3/4.
        let mut s = vec![(0.9, true), (0.8, false), (0.7, true), (0.1, false)];
        assert!((average_precision(&mut s) - 5.0 / 6.0).abs() < 1e-12);
        assert!((roc_auc(&mut s) - 0.75).abs() < 1e-12);
        // A constant score: AP = the positive rate, AUC = ½.
        let mut u = vec![(0.5, true), (0.5, false), (0.5, false), (0.5, false)];
        assert!((average_precision(&mut u) - 0.25).abs() < 1e-12);
        assert!((roc_auc(&mut u) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn dihedral_maps_are_the_square_symmetries() {
        let plane: Vec<u8> = (0..PLANE).map(|k| (k % 251) as u8).collect();
        let mut seen = BTreeSet::new();
        for t in 0..8 {
            let d = dihedral(&plane, t);
            let mut a = d.clone();
            a.sort();
            let mut b = plane.clone();
            b.sort();
            assert_eq!(a, b, "a permutation");
            seen.insert(d);
        }
        assert_eq!(seen.len(), 8, "eight different symmetries");
        // Flip columns: pixel (0, 0) goes to (0, 59).
        assert_eq!(dihedral(&plane, 1)[INPUT_SIDE - 1], plane[0]);
    }

    /// The training loop overfits a tiny fixed set: the loss falls by 10× in a few hundred
    /// steps.
    #[test]
    fn training_overfits_a_tiny_set() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let samples: Vec<(Vec<u8>, Vec<u8>)> = (0..2)
            .map(|_| {
                let mut input = vec![0u8; INPUT_CHANNELS * PLANE];
                let mut target = vec![0u8; OUTPUT_CHANNELS * PLANE];
                for _ in 0..300 {
                    // A goal object mapped in its category's channel is a goal cell; objects of
                    // the context categories (fireplace, bathtub, mirror) are not.
                    let p = rng.random_range(0..PLANE);
                    let k = rng.random_range(0..PEANUT_CLASSES.len());
                    input[(4 + k) * PLANE + p] = 255;
                    if let Some(g) = Category::GOALS.iter().position(|&c| c == PEANUT_CLASSES[k]) {
                        target[g * PLANE + p] = 1;
                    }
                }
                (input, target)
            })
            .collect();
        let (net, losses) = train_steps(&samples, 200, 5e-3, 1).unwrap();
        let (first, last) = (losses[0], *losses.last().unwrap());
        assert!(last < first / 10.0, "loss {first} → {last}");
        // And it learnt where the goals are, not only that most pixels hold none: its average
        // precision is many times the uniform score's (the positive rate, about 1 %).
        let named: Vec<(String, Vec<u8>, Vec<u8>)> = samples
            .into_iter()
            .map(|(i, t)| ("h".into(), i, t))
            .collect();
        let scores =
            score_samples(&named, &[0, 1], &[Scorer::Learned(&net), Scorer::Uniform]).unwrap();
        for (goal, s) in scores {
            assert!(
                s[0].0 > 5.0 * s[1].0,
                "{goal:?}: AP {} (uniform {})",
                s[0].0,
                s[1].0
            );
        }
    }
}
