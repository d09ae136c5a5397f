//! Command-line interface (clap): `ferret run`, `ferret episodes …`, `ferret scenes …`,
//! `ferret bench …`, `ferret train …`.

use ferret_scenes::mesh::UpAxis;
use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};

/// ferret: headless ObjectNav simulation and evaluation.
#[derive(Parser, Debug)]
#[command(name = "ferret", version, about)]
pub struct Cli {
    /// More log output (-v info, -vv debug).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Top-level commands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a suite of episodes (default: the embedded `default` suite).
    Run(RunArgs),
    /// Run a suite over a grid of detector, VLM or strategy parameters: one folder per point,
    /// a table and one SR chart per varied parameter.
    Sweep(SweepArgs),
    /// Charts and a self-contained HTML page (plus Markdown) of one or more run folders,
    /// compared on the same axes.
    Report {
        /// Run folders (holding `episodes.jsonl`).
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Output folder (default: `report/` inside the run folder; needed for several).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Join the folders of one suite's shards (or whole runs) into one: refuses different
    /// suites, drops repeated jobs, reports missing ones, writes results, summary and report.
    Merge {
        /// Output folder.
        out: PathBuf,
        /// Shard folders.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// Do not write the report.
        #[arg(long)]
        no_report: bool,
    },
    /// Write a Slurm array job (one task per shard) and a merge job that waits for it, and
    /// print the command that submits both.
    Slurm(SlurmArgs),
    /// A run's SR beside the papers' HM3D numbers: levels, Kendall's τ, pairwise order.
    Fidelity {
        /// Run folder (holding `episodes.jsonl`).
        run: PathBuf,
        /// Seed of the bootstrap intervals (the suite's seed gives the run's own table).
        #[arg(long, default_value_t = 2026)]
        seed: u64,
    },
    /// Generate episode datasets.
    #[command(subcommand)]
    Episodes(EpisodesCommand),
    /// Generate, check and draw scenes.
    #[command(subcommand)]
    Scenes(ScenesCommand),
    /// Throughput benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Fit the models strategies load.
    #[command(subcommand)]
    Train(TrainCommand),
    /// Collect training data for a model.
    #[command(subcommand)]
    Collect(CollectCommand),
    /// Evaluate a trained model.
    #[command(subcommand)]
    Eval(EvalCommand),
}

/// `ferret collect …`
#[derive(Subcommand, Debug)]
pub enum CollectCommand {
    /// PEANUT's maps: explore-only runs (corner goals, no stopping) snapshotting the map every
    /// 25 steps to step 500, one safetensors file per kept episode; rerunning resumes.
    Peanut {
        /// Suite of `peanut` agents with `collect: true` (houses disjoint from evaluation).
        #[arg(long, default_value = "config/suites/peanut_train.ron")]
        suite: String,
        /// Data folder.
        #[arg(long, default_value = "data/peanut_train")]
        out: PathBuf,
        /// Episodes alive at once.
        #[arg(long)]
        parallel: Option<usize>,
        /// Worker threads.
        #[arg(long)]
        threads: Option<usize>,
    },
}

/// `ferret eval …`
#[derive(Subcommand, Debug)]
pub enum EvalCommand {
    /// Average precision and ROC AUC per goal of PEANUT's learned model against the `prior`
    /// backend and a uniform score, over the unexplored pixels of held-out maps.
    PeanutModel {
        /// Held-out maps (collected first if the folder has none).
        #[arg(long, default_value = "data/peanut_eval")]
        data: PathBuf,
        /// Suite to collect them with.
        #[arg(long, default_value = "config/suites/peanut_eval.ron")]
        suite: String,
        /// Weights (default: the shipped model).
        #[arg(long)]
        model: Option<PathBuf>,
        /// Worker threads.
        #[arg(long)]
        threads: Option<usize>,
    },
}

/// `ferret train …`
#[derive(Subcommand, Debug)]
pub enum TrainCommand {
    /// Stubborn's per-category Naive Bayes: run the suite's `stubborn` agents with the
    /// classifier off, label each goal candidate against the ground truth, fit, write.
    Stubborn {
        /// Suite (its scenes must be disjoint from the ones you evaluate on).
        #[arg(long, default_value = "config/suites/stubborn_train.ron")]
        suite: String,
        /// Model file to write.
        #[arg(long, default_value = "config/models/stubborn_nb.ron")]
        out: PathBuf,
        /// Episodes alive at once.
        #[arg(long)]
        parallel: Option<usize>,
        /// Worker threads.
        #[arg(long)]
        threads: Option<usize>,
    },
    /// PEANUT's prediction model: the U-Net on the maps `ferret collect peanut` wrote, Adam,
    /// flips and rotations, a validation split by house; checkpoints every epoch, resumes.
    Peanut {
        /// Data folder.
        #[arg(long, default_value = "data/peanut_train")]
        data: PathBuf,
        /// Weights to write (safetensors); the card is written beside it as `.ron`.
        #[arg(long, default_value = "config/models/peanut.safetensors")]
        out: PathBuf,
        /// Epochs.
        #[arg(long, default_value_t = 12)]
        epochs: usize,
        /// Samples per step.
        #[arg(long, default_value_t = 16)]
        batch: usize,
        /// Seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Worker threads.
        #[arg(long)]
        threads: Option<usize>,
    },
}

/// `ferret scenes …`
#[derive(Subcommand, Debug)]
pub enum ScenesCommand {
    /// Generate procedural houses, one RON file each.
    Generate(GenerateArgs),
    /// Size statistics of a suite's houses and episodes (rooms, objects, navigable area,
    /// geodesic distance and its ratio to the Euclidean), as docs/FIDELITY.md compares with HM3D.
    Stats {
        /// Suite: `default`, `smoke` or a RON file.
        #[arg(default_value = "config/suites/paper.ron")]
        suite: String,
    },
    /// Draw a top-down picture of a scene.
    Render(RenderArgs),
    /// Load a scene file and report what validation finds.
    Validate {
        /// Scene RON file.
        scene: PathBuf,
        /// Objects inside each other or inside walls are errors, not warnings.
        #[arg(long)]
        deny_warnings: bool,
    },
    /// Write a scene as a binary glTF 2.0 file (docs/SCENES.md §4): one node per instance,
    /// materials by surface kind, metres, +Y up.
    Export {
        /// Scene RON file, or the name of a hand-made scene.
        scene: String,
        /// Output `.glb` file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Convert another simulator's scenes into ferret scene RON files.
    #[command(subcommand)]
    Import(ImportCommand),
    /// Write the navigability grid as PNG (one pixel per 5 cm cell) with a JSON sidecar.
    Navmap {
        /// Scene RON file, a hand-made scene's name, or a `.glb` mesh (docs/SCENES.md §5).
        scene: String,
        /// Output PNG; the sidecar is the same path with `.json`.
        #[arg(long)]
        out: PathBuf,
        /// A mesh's floor height (world Y, m); found from the mesh when absent.
        #[arg(long)]
        floor_y: Option<f32>,
        /// The mesh is written +Z up, +Y forward.
        #[arg(long)]
        z_up: bool,
    },
}

/// `ferret scenes import …`
#[derive(Subcommand, Debug)]
pub enum ImportCommand {
    /// ProcTHOR house JSONs (docs/SCENES.md §3): each checked as generated houses are; a
    /// house that cannot be used is one error line and the others go on.
    Procthor {
        /// House JSON files.
        #[arg(required = true)]
        houses: Vec<PathBuf>,
        /// Asset database JSON (default: the one shipped in scenes/assets/procthor/).
        #[arg(long)]
        assets: Option<PathBuf>,
        /// Output scene RON file for one house; a folder (one `<house>.ron` each) for several.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Arguments of `ferret sweep`.
#[derive(Args, Debug, Clone)]
pub struct SweepArgs {
    /// A sweep file (`config/sweeps/*.ron`); with `--vary`, a suite (`default`, `smoke`, a
    /// RON file) instead.
    pub sweep: String,
    /// A varied parameter, `PATH=V1,V2,…` (`detector.false_positives_per_frame=0,0.05`,
    /// `vlm.verify_fpr=0,0.1`, `domain_gap.recall_scale=0.8,1`, `LABEL.PARAM=…`); repeatable.
    #[arg(long)]
    pub vary: Vec<String>,
    /// Run only these strategies (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub strategies: Option<Vec<String>>,
    /// Output folder (default `runs/sweeps/<file or suite name>/`); rerunning resumes.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Episodes alive at once.
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=crate::suite::MAX_LIVE_EPISODES as u64))]
    pub parallel: Option<usize>,
    /// Worker threads, 1 to 256.
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=ferret_scenes::limits::MAX_WORKERS as u64))]
    pub threads: Option<usize>,
}

/// `ferret sweep`.
pub fn sweep_command(args: &SweepArgs) -> Result<()> {
    use crate::sweep::{Axis, SweepFile};
    crate::runner::init_thread_pools(args.threads);
    // With `--vary` the argument is the suite; without, a sweep file naming suite and axes.
    let (suite_name, mut axes, mut strategies, stem) = if args.vary.is_empty() {
        let path = std::path::Path::new(&args.sweep);
        let file = SweepFile::load(path)?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        (file.suite, file.vary, file.strategies, stem)
    } else {
        (args.sweep.clone(), Vec::new(), None, String::new())
    };
    for v in &args.vary {
        axes.push(Axis::parse(v)?);
    }
    if args.strategies.is_some() {
        strategies = args.strategies.clone();
    }
    let mut suite = crate::suite::Suite::load(&suite_name)?;
    let stem = if stem.is_empty() {
        suite.name.clone()
    } else {
        stem
    };
    apply_overrides(
        &mut suite,
        &RunArgs {
            strategies,
            ..Default::default()
        },
    )?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join("sweeps").join(stem));
    let options = crate::runner::RunOptions {
        parallel: args.parallel,
        progress: true,
        vlm: vlm_options(&RunArgs {
            vlm: "simulated".into(),
            ..Default::default()
        })?,
        ..Default::default()
    };
    let report = crate::sweep::run_sweep(&suite, &axes, &out, &options)?;
    println!("{}", report.table);
    println!(
        "{} episodes run now, {} resumed; table {}, charts {}",
        report.finished_now,
        report.resumed,
        out.join("sweep.md").display(),
        report
            .charts
            .iter()
            .map(|c| c.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// Arguments of `ferret run`.
#[derive(Args, Debug, Clone, Default)]
pub struct RunArgs {
    /// Suite: `default`, `smoke` or a RON file.
    #[arg(default_value = "default")]
    pub suite: String,
    /// Output folder (default `runs/<suite>/`); rerunning into it resumes.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run only these strategies (comma-separated), with their suite parameters if listed.
    #[arg(long, value_delimiter = ',')]
    pub strategies: Option<Vec<String>>,
    /// Number of scenes (generated houses, or the first N files), at most 100 000.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=crate::suite::MAX_SCENES))]
    pub scenes: Option<u64>,
    /// Episodes per scene, at most 10 000.
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=crate::suite::MAX_EPISODES_PER_SCENE as i64))]
    pub episodes_per_scene: Option<u32>,
    /// Episodes alive at once, 1 to 100 000.
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=crate::suite::MAX_LIVE_EPISODES as u64))]
    pub parallel: Option<usize>,
    /// Worker threads, 1 to 256.
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=ferret_scenes::limits::MAX_WORKERS as u64))]
    pub threads: Option<usize>,
    /// Suite seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// VLM backend: `simulated` (default), `openai`, or a profile RON file.
    #[arg(long, default_value = "simulated")]
    pub vlm: String,
    /// Base URL of an OpenAI-compatible server (up to `/v1`), overriding the profile's.
    #[arg(long)]
    pub vlm_base_url: Option<String>,
    /// Model name, overriding the profile's.
    #[arg(long)]
    pub vlm_model: Option<String>,
    /// Content-addressed answer cache folder: reruns answer from it without calling the model.
    #[arg(long)]
    pub vlm_cache: Option<PathBuf>,
    /// Write every picture sent to the VLM as PNG into this folder.
    #[arg(long)]
    pub save_vlm_images: Option<PathBuf>,
    /// How camera frames are cast: `columns` or `reference` (the BVH for every ray; the same
    /// results, slower — for checking).
    #[arg(long, value_parser = parse_renderer)]
    pub renderer: Option<ferret_scenes::Renderer>,
    /// Time every step set and print where a step's time goes.
    #[arg(long)]
    pub profile: bool,
    /// Run only shard K of N (0 ≤ K < N) of the (episode, strategy) jobs; `ferret merge`
    /// joins the shards' folders.
    #[arg(long)]
    pub shard: Option<crate::shard::Shard>,
    /// Do not write the report (charts, `report/report.html`) at the end.
    #[arg(long)]
    pub no_report: bool,
    /// Write replays (GIF) into `<out>/replays/`: `failures`, `all`, or the first N episodes.
    #[arg(long)]
    pub replays: Option<crate::replay::ReplaySelection>,
}

/// Arguments of `ferret slurm`.
#[derive(Args, Debug, Clone)]
pub struct SlurmArgs {
    /// Suite: `default`, `smoke` or a RON file.
    pub suite: String,
    /// Number of shards (array tasks).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub shards: u32,
    /// Folder of the scripts, logs, shard folders and the merged results.
    #[arg(long)]
    pub out: PathBuf,
    /// Slurm partition.
    #[arg(long)]
    pub partition: Option<String>,
    /// Time limit per task (Slurm's format, e.g. `02:00:00`).
    #[arg(long, default_value = "01:00:00")]
    pub time: String,
    /// CPUs per task (ferret's worker threads).
    #[arg(long, default_value_t = 2)]
    pub cpus: u32,
    /// The ferret binary the jobs run (default: this one).
    #[arg(long)]
    pub ferret: Option<PathBuf>,
}

/// The VLM settings of `ferret run`: a profile by name or file, with the command line's
/// overrides.
pub fn vlm_options(args: &RunArgs) -> Result<crate::runner::VlmOptions> {
    use ferret_components::vlm::VlmProfile;
    let mut profile = match VlmProfile::builtin(&args.vlm) {
        Some(p) => p,
        None => {
            let path = PathBuf::from(&args.vlm);
            if !path.exists() {
                anyhow::bail!(
                    "--vlm {}: not \"simulated\", \"openai\" or a profile file",
                    args.vlm
                );
            }
            let text = ferret_scenes::io::read_text(&path)?;
            ferret_scenes::io::parse_ron::<VlmProfile>(&text, &path)?
        }
    };
    if let Some(url) = &args.vlm_base_url {
        profile.base_url = url.clone();
    }
    if let Some(model) = &args.vlm_model {
        profile.model = model.clone();
    }
    Ok(crate::runner::VlmOptions {
        profile,
        cache: args.vlm_cache.clone(),
        save_images: args.save_vlm_images.clone(),
    })
}

/// `ferret episodes …`
#[derive(Subcommand, Debug)]
pub enum EpisodesCommand {
    /// Write a suite's episodes as a Habitat ObjectNav-v1 dataset.
    Generate {
        /// Suite: `default`, `smoke` or a RON file.
        suite: String,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Run one episode with one strategy and write an animated GIF: per step the agent's
    /// view beside its map as it grows, with step, action and VLM captions.
    Replay {
        /// Which episode.
        #[command(flatten)]
        pick: EpisodePick,
        /// Output GIF.
        #[arg(long)]
        out: PathBuf,
    },
    /// Run one episode with one strategy and draw what the agent ended with (the replay's
    /// last frame): its view, map, frontiers, value layer, trajectory, last goal, the true
    /// target, a title with the outcome, a legend and a scale bar.
    Render {
        /// Which episode.
        #[command(flatten)]
        pick: EpisodePick,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
    },
}

/// One episode of a suite with one strategy.
#[derive(Args, Debug)]
pub struct EpisodePick {
    /// Suite: `default`, `smoke` or a RON file.
    pub suite: String,
    /// Episode id (`scene_id:index`, as in `episodes.jsonl`).
    #[arg(long)]
    pub episode: String,
    /// Strategy label in the suite, or any built-in strategy name (default parameters).
    #[arg(long)]
    pub strategy: String,
}

/// Arguments of `ferret scenes generate`.
#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// Number of houses, at most 100 000.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=crate::suite::MAX_SCENES))]
    pub count: u64,
    /// Batch seed: the same seed writes byte-identical files.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// House generator settings (RON, `HouseConfig`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Also write a top-down PNG beside each house.
    #[arg(long)]
    pub render: bool,
}

/// Arguments of `ferret scenes render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Scene RON file, or the name of a hand-made scene.
    pub scene: String,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
    /// Pixels per metre, above 0 and at most 200 (the picture is capped at 16 384 px a side).
    #[arg(long, default_value_t = 40.0, value_parser = parse_scale)]
    pub scale: f32,
}

/// `ferret bench …`
#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Houses generated per second and ray casts per second.
    Scenes {
        /// Houses to generate.
        #[arg(long, default_value_t = 200)]
        houses: u64,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Agent-steps per second of oracle and random at the `fast` and `habitat` cameras with
    /// 1, 64 and 256 live episodes, and resident memory per live episode.
    Run {
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Step limit of the benchmark episodes.
        #[arg(long, default_value_t = 100)]
        steps: u32,
        /// How frames are cast (`columns`, `reference`).
        #[arg(long, value_parser = parse_renderer, default_value = "columns")]
        renderer: ferret_scenes::Renderer,
        /// Only these strategies' rows (comma-separated).
        #[arg(long, value_delimiter = ',')]
        only: Option<Vec<String>>,
    },
    /// The column caster against the reference BVH: every pixel of random frames in generated
    /// and hand-made scenes compared (worst pixel reported), then both casters' ray rates.
    Render {
        /// Generated houses to check (the hand-made scenes are always checked).
        #[arg(long, default_value_t = 20)]
        houses: u64,
        /// Frames per scene at the `fast` camera (a tenth of that at `habitat`).
        #[arg(long, default_value_t = 500)]
        frames: usize,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Milliseconds per agent-step of the mapping, frontier, decision and planning phases of
    /// `fbe`, `stubborn` and `peanut`, and the map memory their agents end with.
    Maps {
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Episodes of the default suite to run.
        #[arg(long, default_value_t = 60)]
        episodes: usize,
    },
}

/// Installs the log subscriber: warnings by default, `RUST_LOG` overrides.
pub fn init_logging(verbose: u8) {
    let level = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run(args) => crate::cli::run_command(&args),
        Command::Sweep(args) => crate::cli::sweep_command(&args),
        Command::Report { runs, out } => {
            let out = match (out, runs.as_slice()) {
                (Some(o), _) => o,
                (None, [one]) => one.join(crate::report::REPORT_DIR),
                (None, _) => anyhow::bail!("report: several run folders need --out"),
            };
            let files = crate::report::write_report(&runs, &out)?;
            println!(
                "wrote {} ({} charts) and {}",
                files.html.display(),
                files.charts.len(),
                files.markdown.display()
            );
            Ok(())
        }
        Command::Merge {
            out,
            shards,
            no_report,
        } => {
            let m = crate::shard::merge(&out, &shards)?;
            println!("{}", m.table);
            if m.duplicates > 0 {
                println!(
                    "{} repeated (episode, strategy) lines dropped",
                    m.duplicates
                );
            }
            if !m.missing_shards.is_empty() {
                eprintln!("warning: shards {:?} are missing", m.missing_shards);
            }
            if !m.missing_jobs.is_empty() {
                let list: Vec<String> = m
                    .missing_jobs
                    .iter()
                    .take(10)
                    .map(|(e, s)| format!("{e} {s}"))
                    .collect();
                eprintln!(
                    "warning: {} jobs missing ({}{})",
                    m.missing_jobs.len(),
                    list.join(", "),
                    if m.missing_jobs.len() > 10 {
                        ", …"
                    } else {
                        ""
                    }
                );
            }
            if !no_report {
                crate::report::write_folder_report(&out)?;
            }
            println!("merged {} episodes into {}", m.episodes, out.display());
            Ok(())
        }
        Command::Slurm(args) => crate::slurm::write_scripts(&args),
        Command::Fidelity { run, seed } => {
            print!("{}", crate::fidelity::compare(&run, seed)?.report());
            Ok(())
        }
        Command::Episodes(EpisodesCommand::Render { pick, out }) => {
            let suite = crate::suite::Suite::load(&pick.suite)?;
            crate::replay::render_episode(&suite, &pick.episode, &pick.strategy, &out)?;
            println!("wrote {}", out.display());
            Ok(())
        }
        Command::Episodes(EpisodesCommand::Replay { pick, out }) => {
            let suite = crate::suite::Suite::load(&pick.suite)?;
            let frames =
                crate::replay::replay_episode(&suite, &pick.episode, &pick.strategy, &out)?;
            println!("wrote {} ({frames} frames)", out.display());
            Ok(())
        }
        Command::Episodes(EpisodesCommand::Generate { suite, out }) => {
            let suite = crate::suite::Suite::load(&suite)?;
            let prepared = crate::episodes::prepare(&suite);
            for p in &prepared.problems {
                eprintln!("warning: {p}");
            }
            let n = crate::episodes::write_habitat_dataset(&suite, &prepared, &out)?;
            println!(
                "wrote {n} episodes of {} scenes to {}",
                prepared.library.scenes.len(),
                out.display()
            );
            Ok(())
        }
        Command::Scenes(ScenesCommand::Import(ImportCommand::Procthor {
            houses,
            assets,
            out,
        })) => crate::scenes_cmd::import_procthor(&houses, assets.as_deref(), &out),
        Command::Scenes(ScenesCommand::Export { scene, out }) => {
            crate::scenes_cmd::export_glb(&scene, &out)
        }
        Command::Scenes(ScenesCommand::Navmap {
            scene,
            out,
            floor_y,
            z_up,
        }) => {
            let up = if z_up { UpAxis::Z } else { UpAxis::Y };
            crate::scenes_cmd::navmap(&scene, &out, floor_y, up)
        }
        Command::Scenes(ScenesCommand::Generate(args)) => crate::scenes_cmd::generate(&args),
        Command::Scenes(ScenesCommand::Render(args)) => crate::scenes_cmd::render(&args),
        Command::Scenes(ScenesCommand::Stats { suite }) => {
            let suite = crate::suite::Suite::load(&suite)?;
            println!("{}", crate::scenes_cmd::suite_stats(&suite).table());
            Ok(())
        }
        Command::Scenes(ScenesCommand::Validate {
            scene,
            deny_warnings,
        }) => crate::scenes_cmd::validate(&scene, deny_warnings),
        Command::Bench(BenchCommand::Scenes { houses, threads }) => {
            crate::bench::scenes(houses, threads)
        }
        Command::Bench(BenchCommand::Run {
            threads,
            steps,
            renderer,
            only,
        }) => crate::bench::run(threads, steps, renderer, only),
        Command::Bench(BenchCommand::Render {
            houses,
            frames,
            threads,
        }) => crate::render_check::bench(houses, frames, threads),
        Command::Bench(BenchCommand::Maps { threads, episodes }) => {
            crate::bench::maps(threads, episodes)
        }
        Command::Train(TrainCommand::Stubborn {
            suite,
            out,
            parallel,
            threads,
        }) => {
            crate::runner::init_thread_pools(threads);
            let suite = crate::suite::Suite::load(&suite)?;
            let report = crate::train::train_stubborn(&suite, &out, parallel)?;
            println!("category      positive  negative  training accuracy");
            for (category, pos, neg, acc) in report {
                println!("{category:<13} {pos:>8}  {neg:>8}  {:>6.1} %", 100.0 * acc);
            }
            println!("wrote {}", out.display());
            Ok(())
        }
        Command::Train(TrainCommand::Peanut {
            data,
            out,
            epochs,
            batch,
            seed,
            threads,
        }) => {
            crate::runner::init_thread_pools(threads);
            let options = crate::peanut::TrainOptions {
                epochs,
                batch,
                seed,
                ..Default::default()
            };
            let card = crate::peanut::train(&data, &out, &options)?;
            println!(
                "trained on {} samples ({} houses), validated on {} ({} houses)",
                card.train_samples,
                card.train_houses,
                card.validation_samples,
                card.validation_houses
            );
            println!("validation loss by epoch: {:?}", card.validation_loss);
            for (goal, ap) in &card.validation_ap {
                println!("  {goal:<11} validation AP {ap:.3}");
            }
            println!(
                "{:.0} s; wrote {} and its card",
                card.seconds,
                out.display()
            );
            Ok(())
        }
        Command::Collect(CollectCommand::Peanut {
            suite,
            out,
            parallel,
            threads,
        }) => {
            crate::runner::init_thread_pools(threads);
            let suite = crate::suite::Suite::load(&suite)?;
            let m = crate::peanut::collect(&suite, &out, parallel)?;
            println!(
                "{} episodes: {} kept ({} samples, {} houses), {} dropped; wrote {}",
                m.episodes,
                m.kept,
                m.samples,
                m.houses,
                m.dropped,
                out.join("manifest.json").display()
            );
            Ok(())
        }
        Command::Eval(EvalCommand::PeanutModel {
            data,
            suite,
            model,
            threads,
        }) => {
            crate::runner::init_thread_pools(threads);
            if !data.join("manifest.json").exists() {
                let suite = crate::suite::Suite::load(&suite)?;
                crate::peanut::collect(&suite, &data, None)?;
            }
            let net = match &model {
                Some(p) => ferret_systems::strategies::PeanutNet::load(p),
                None => ferret_systems::strategies::load_model(None).map(|n| (*n).clone()),
            }
            .map_err(|e| anyhow::anyhow!(e))?;
            let table = crate::peanut::eval(&data, &net)?;
            println!("goal         AP learned  prior  uniform   AUC learned  prior  uniform");
            let mut wins = 0;
            for (goal, s) in &table {
                if s[0].0 > s[1].0 && s[0].0 > s[2].0 {
                    wins += 1;
                }
                println!(
                    "{:<12} {:>10.3} {:>6.3} {:>8.3}   {:>11.3} {:>6.3} {:>8.3}",
                    goal.name(),
                    s[0].0,
                    s[1].0,
                    s[2].0,
                    s[0].1,
                    s[1].1,
                    s[2].1
                );
            }
            println!(
                "the learned model beats both baselines on AP for {wins} of {} goals",
                table.len()
            );
            Ok(())
        }
    }
}

/// Applies the command-line overrides to a suite.
pub fn apply_overrides(suite: &mut crate::suite::Suite, args: &RunArgs) -> Result<()> {
    use crate::suite::{SceneSource, StrategySpec};
    if let Some(names) = &args.strategies {
        suite.strategies = names
            .iter()
            .map(|n| {
                suite
                    .strategies
                    .iter()
                    .find(|s| s.label() == n || s.name == *n)
                    .cloned()
                    .unwrap_or(StrategySpec {
                        name: n.clone(),
                        label: None,
                        params: ron::Value::Unit,
                    })
            })
            .collect();
    }
    if let Some(n) = args.scenes {
        match &mut suite.scenes {
            SceneSource::Generated { count, .. } => *count = n,
            SceneSource::Files(files) => files.truncate(n as usize),
            SceneSource::HandMade(names) => names.truncate(n as usize),
            SceneSource::Mesh(meshes) => meshes.truncate(n as usize),
            // The first n houses the patterns match, not the first n patterns.
            SceneSource::ProcThor(patterns) => {
                let files = crate::episodes::procthor_paths(&suite.base_dir, patterns);
                *patterns = files
                    .into_iter()
                    .filter_map(|f| f.ok())
                    .take(n as usize)
                    .map(|f| f.to_string_lossy().into_owned())
                    .collect();
            }
        }
    }
    if let Some(n) = args.episodes_per_scene {
        suite.episodes_per_scene = n;
    }
    if let Some(s) = args.seed {
        suite.seed = s;
    }
    if let Some(r) = args.renderer {
        suite.renderer = r;
    }
    // `--strategies random,random` would record every episode twice under one label.
    suite.check()
}

/// Reads `--scale` (px per m).
fn parse_scale(text: &str) -> Result<f32, String> {
    match text.parse::<f32>() {
        Ok(s) if s > 0.0 && s <= 200.0 => Ok(s),
        _ => Err(format!(
            "`{text}` is not a scale above 0 and at most 200 px per m"
        )),
    }
}

/// Reads a `--renderer` value by its serde name.
fn parse_renderer(name: &str) -> Result<ferret_scenes::Renderer, String> {
    use serde::de::IntoDeserializer;
    let de: serde::de::value::StrDeserializer<'_, serde::de::value::Error> =
        name.into_deserializer();
    serde::Deserialize::deserialize(de).map_err(|e| e.to_string())
}

/// `ferret run`.
pub fn run_command(args: &RunArgs) -> Result<()> {
    run_command_with(args, Default::default()).map(|_| ())
}

/// `ferret run` with outside policies by strategy label (the Python package's `ferret.run`): a
/// label the suite does not list joins it as an `external` strategy observing every sensor.
/// Returns the output folder.
pub fn run_command_with(
    args: &RunArgs,
    policies: std::collections::BTreeMap<
        String,
        Box<dyn ferret_components::external::ExternalPolicy>,
    >,
) -> Result<PathBuf> {
    crate::runner::init_thread_pools(args.threads);
    let mut suite = crate::suite::Suite::load(&args.suite)?;
    apply_overrides(&mut suite, args)?;
    for label in policies.keys() {
        if !suite.strategies.iter().any(|s| s.label() == label) {
            suite.strategies.push(crate::suite::StrategySpec {
                name: "external".into(),
                label: Some(label.clone()),
                params: ron::Value::Unit,
            });
        }
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&suite.name));
    let options = crate::runner::RunOptions {
        parallel: args.parallel,
        progress: true,
        profile: args.profile,
        vlm: vlm_options(args)?,
        shard: args.shard,
        ..Default::default()
    };
    let t = std::time::Instant::now();
    let report = crate::runner::run_suite(&suite, &out, &options, move |app| {
        app.world_mut()
            .resource_mut::<ferret_components::external::ExternalPolicies>()
            .0
            .extend(policies);
    })?;
    println!("{}", report.table);
    let s = &report.setup;
    println!(
        "{} episodes run now, {} resumed, {} agent-steps in {:.1} s: setup {:.1} s (scenes {:.1}, geometry {:.1}, goal fields {:.1}, episodes {:.1}), stepping {:.1} s; {} VLM calls, {} failed;{} results in {}",
        report.finished_now,
        report.resumed,
        report.agent_steps,
        t.elapsed().as_secs_f64(),
        s.total_s(),
        s.scenes_s,
        s.geometry_s,
        s.goal_fields_s,
        s.episodes_s,
        report.step_seconds,
        report.vlm_calls.0,
        report.vlm_calls.1,
        match report.problems.len() {
            0 => String::new(),
            n => format!(" {n} problems (warnings above, `problems` in summary.json);"),
        },
        out.display()
    );
    if let Some(p) = &report.profile {
        println!("{}", profile_table(p));
    }
    if let Some(selection) = args.replays {
        // Results are written by now: a replay that cannot be made is a warning, not a failure.
        match crate::replay::write_run_replays(&suite, &out, selection, &options.vlm) {
            Ok(written) => println!(
                "{} replays in {}",
                written.len(),
                out.join(crate::report::REPLAY_DIR).display()
            ),
            Err(e) => eprintln!("warning: replays: {e:#}"),
        }
    }
    if !args.no_report {
        let files = crate::report::write_folder_report(&out)?;
        println!("report {}", files.html.display());
    }
    Ok(out)
}

/// The per-phase profile as a table: ms per agent-step and share of the step.
pub fn profile_table(p: &ferret_systems::profile::StepProfile) -> String {
    use ferret_systems::profile::PHASES;
    let total: f64 = p.seconds.iter().sum();
    let ms = p.ms_per_agent_step();
    let mut out = format!(
        "phase     ms/agent-step  share   ({} steps, {} agent-steps)",
        p.steps, p.agent_steps
    );
    for (k, (_, name)) in PHASES.iter().enumerate() {
        out.push_str(&format!(
            "\n{name:<9} {:>13.4}  {:>4.1} %",
            ms[k],
            100.0 * p.seconds[k] / total.max(1e-12)
        ));
    }
    out
}
