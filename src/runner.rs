//! The batch runner: one headless App, one world, episodes streamed through it with at most
//! `max_live_episodes` alive; results written as each episode finishes.

use std::collections::VecDeque;
use std::path::Path;

use anyhow::{Result, anyhow};
use bevy_app::App;
use bevy_ecs::prelude::*;
use ferret_components::agent::{AgentPose, Body, CameraPitch, NextAction, Odometry, Trajectory};
use ferret_components::episode::{
    Episode, EpisodeEnded, EpisodeResult, EpisodeRng, EpisodeSpec, Measures,
};
use ferret_components::scene_library::SceneLibrary;
use ferret_components::sensors::{DepthFrame, GpsCompass, SemanticFrame, SuiteCamera};
use ferret_components::strategy::{StrategyError, StrategyRegistry};
use ferret_systems::measure::Outcome;
use ferret_systems::{BuiltinStrategies, SimPlugins, Step};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use crate::episodes::{PreparedSuite, prepare};
use crate::results::{
    ResultsWriter, drop_duplicates, finished_keys, format_table, read_finished, summarise,
};
use crate::suite::{StrategySpec, Suite};

/// Sizes rayon's global pool and bevy's compute pool (the one `par_iter_mut` uses) once per
/// process; later calls keep the first sizes.
pub fn init_thread_pools(threads: Option<usize>) {
    let n = threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global();
    bevy_tasks::ComputeTaskPool::get_or_init(|| {
        bevy_tasks::TaskPoolBuilder::new().num_threads(n).build()
    });
}

/// A stable 64-bit hash (FNV-1a) for seeds: the same on every platform and toolchain.
pub fn stable_hash(parts: &[&[u8]]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for part in parts {
        for &b in *part {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        h ^= 0xff;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Builds the headless app: simulation plugins, built-in strategies, the suite's resources,
/// then whatever `extra` adds (outside strategy plugins).
pub fn build_app(
    suite: &Suite,
    library: SceneLibrary,
    extra: impl FnOnce(&mut App),
) -> Result<App> {
    let mut app = strategy_app(suite, extra)?;
    app.insert_resource(library);
    Ok(app)
}

/// [`build_app`] without the scenes: enough to check the suite's strategies before its
/// episodes are prepared.
fn strategy_app(suite: &Suite, extra: impl FnOnce(&mut App)) -> Result<App> {
    let mut app = App::empty();
    app.add_plugins((SimPlugins, BuiltinStrategies));
    extra(&mut app);
    app.insert_resource(suite.task.clone());
    app.insert_resource(SuiteCamera(suite.camera()?));
    app.insert_resource(suite.detector_library()?);
    Ok(app)
}

/// The registry of the built-in strategies (what a suite's strategies are checked against
/// when no plugin adds more).
pub fn builtin_registry() -> StrategyRegistry {
    let mut app = App::empty();
    app.add_plugins((SimPlugins, BuiltinStrategies));
    app.world().resource::<StrategyRegistry>().clone()
}

/// One (episode, strategy) pair to run.
#[derive(Clone, Debug)]
struct Job {
    episode: EpisodeSpec,
    strategy: StrategySpec,
}

/// Spawns the agent of a job; `Err` names the episode when it cannot start. With
/// `render_frames` every agent also gets the suite camera's depth and semantic frames, as a
/// mapping strategy would (benchmarks use it to price the sensors).
fn spawn_job(
    world: &mut World,
    suite: &Suite,
    job: &Job,
    render_frames: bool,
) -> Result<(), String> {
    let spawn = world
        .resource::<StrategyRegistry>()
        .get(&job.strategy.name)
        .map_err(|e| e.to_string())?;
    let library = world.resource::<SceneLibrary>().clone();
    let scene = library.get(job.episode.scene);
    let d0 = scene
        .goals(job.episode.category)
        .distance_m(&scene.geometry, job.episode.start_position);
    if !d0.is_finite() || d0 < 1e-6 {
        return Err(format!(
            "episode {}: start geodesic distance {d0} (unreachable or already there); rejected",
            job.episode.key.id()
        ));
    }
    let label = job.strategy.label().to_string();
    let seed = stable_hash(&[
        &suite.seed.to_le_bytes(),
        job.episode.key.id().as_bytes(),
        label.as_bytes(),
    ]);
    let start = job.episode.start_position;
    let mut agent = world.spawn((
        Episode {
            spec: job.episode.clone(),
            strategy: job.strategy.name.clone(),
            strategy_label: label,
            seed,
            d0_m: d0,
        },
        EpisodeRng(ChaCha8Rng::seed_from_u64(seed)),
        Body::default(),
        AgentPose {
            position: start,
            yaw: job.episode.start_yaw,
        },
        CameraPitch(0.0),
        NextAction(None),
        Odometry::default(),
        Trajectory(vec![start]),
        Measures::default(),
        GpsCompass::default(),
    ));
    if let Err(message) = spawn(&mut agent, &job.strategy.params) {
        agent.despawn();
        let error = StrategyError::Params {
            name: job.strategy.name.clone(),
            message,
        };
        return Err(format!(
            "episode {} ({}): {error}; not run",
            job.episode.key.id(),
            job.strategy.label()
        ));
    }
    if render_frames {
        let rig = agent.world().resource::<SuiteCamera>().0;
        agent.insert((rig, DepthFrame::default(), SemanticFrame::default()));
    }
    Ok(())
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// Episodes finished in this run (not counting resumed ones).
    pub finished_now: usize,
    /// Episodes found already finished in the output folder.
    pub resumed: usize,
    /// Simulation steps run (schedule runs).
    pub ticks: u64,
    /// Agent-steps taken (actions applied).
    pub agent_steps: u64,
    /// Seconds spent stepping the world (preparation excluded).
    pub step_seconds: f64,
    /// Wall time of the preparation (scenes, geometry, goal fields, episodes).
    pub setup: crate::episodes::SetupTimings,
    /// VLM calls of all episodes in the folder, and how many failed.
    pub vlm_calls: (u64, u64),
    /// Wall time per step set, when the run was profiled.
    pub profile: Option<ferret_systems::profile::StepProfile>,
    /// Problems reported and skipped.
    pub problems: Vec<String>,
    /// The printed table.
    pub table: String,
}

/// Options of a run beyond the suite.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Overrides the suite's `max_live_episodes`.
    pub parallel: Option<usize>,
    /// Print a progress bar on a terminal / log lines otherwise.
    pub progress: bool,
    /// Give every agent depth and semantic frames from the suite camera.
    pub render_frames: bool,
    /// Time every step set (`StepProfile` in the report).
    pub profile: bool,
    /// Called after every step with the number of live episodes (for benchmarks).
    pub on_step: Option<fn(usize)>,
    /// Which VLM answers the strategies' requests.
    pub vlm: VlmOptions,
    /// Run only this shard's jobs (`--shard K/N`).
    pub shard: Option<crate::shard::Shard>,
    /// Run only these (episode id, strategy label) jobs (replays re-run a few of a suite's).
    pub jobs: Option<std::sync::Arc<std::collections::HashSet<(String, String)>>>,
    /// Set from outside to stop: the run ends after the current step without writing the
    /// episodes still live (a closed batched environment).
    pub cancel: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// The VLM of a run: its profile, an optional answer cache and picture folder.
#[derive(Debug, Clone, Default)]
pub struct VlmOptions {
    /// Backend settings (`config/vlm/*.ron`).
    pub profile: ferret_components::vlm::VlmProfile,
    /// Content-addressed answer cache folder.
    pub cache: Option<std::path::PathBuf>,
    /// Folder the request pictures are written to as PNG.
    pub save_images: Option<std::path::PathBuf>,
}

/// Runs a suite into `out`, resuming what is already there.
pub fn run_suite(
    suite: &Suite,
    out: &Path,
    options: &RunOptions,
    extra: impl FnOnce(&mut App),
) -> Result<RunReport> {
    // Unknown strategies and bad parameters are an error before any scene is prepared.
    let mut app = strategy_app(suite, extra)?;
    suite.check_strategies(app.world().resource::<StrategyRegistry>())?;
    let prepared = prepare(suite);
    app.insert_resource(prepared.library.clone());
    run_in(app, suite, prepared, out, options)
}

/// Runs already-prepared episodes of a suite.
pub fn run_prepared(
    suite: &Suite,
    prepared: PreparedSuite,
    out: &Path,
    options: &RunOptions,
    extra: impl FnOnce(&mut App),
) -> Result<RunReport> {
    let app = build_app(suite, prepared.library.clone(), extra)?;
    // Unknown strategies and bad parameters are an error before anything runs.
    suite.check_strategies(app.world().resource::<StrategyRegistry>())?;
    run_in(app, suite, prepared, out, options)
}

/// Runs prepared episodes in an app that holds their scenes.
fn run_in(
    mut app: App,
    suite: &Suite,
    prepared: PreparedSuite,
    out: &Path,
    options: &RunOptions,
) -> Result<RunReport> {
    let PreparedSuite {
        episodes,
        mut problems,
        timings: setup,
        habitat,
        ..
    } = prepared;
    if let Some(check) = &habitat {
        eprintln!("{}", check.summary());
    }
    if options.profile {
        app.add_plugins(ferret_systems::profile::StepProfilePlugin);
    }
    if episodes.is_empty() && !problems.is_empty() {
        anyhow::bail!(
            "{}: nothing to run: {} ({} problems)",
            suite.origin(),
            problems[0],
            problems.len()
        );
    }
    for p in &problems {
        eprintln!("warning: {p}");
    }
    let vlm_profile = crate::overrides::vlm_profile(&options.vlm.profile, &suite.overrides)?;
    let service = ferret_systems::vlm::VlmService::new(
        &vlm_profile,
        options.vlm.cache.clone(),
        options.vlm.save_images.clone(),
    )
    .map_err(|e| anyhow!("{e}"))?;
    app.insert_resource(service);
    let _claim = crate::run_folder::claim(out, suite)?;
    let jobs: Vec<Job> = episodes
        .iter()
        .flat_map(|e| {
            suite.strategies.iter().map(move |s| Job {
                episode: e.clone(),
                strategy: s.clone(),
            })
        })
        .collect();
    let keys: Vec<(String, String)> = jobs
        .iter()
        .map(|j| (j.episode.key.id(), j.strategy.label().to_string()))
        .collect();
    let in_shard: Vec<bool> = match options.shard {
        Some(s) => s.select(&keys),
        None => vec![true; keys.len()],
    };
    let (jobs, keys): (Vec<Job>, Vec<(String, String)>) = jobs
        .into_iter()
        .zip(keys)
        .zip(in_shard)
        .filter(|((_, k), taken)| {
            *taken && options.jobs.as_ref().is_none_or(|only| only.contains(k))
        })
        .map(|(job_key, _)| job_key)
        .unzip();
    crate::shard::claim_shard(out, options.shard, &keys)?;
    let record =
        crate::run_meta::RunRecord::start(out, suite, options.shard.map(|s| s.to_string()))?;
    let results_path = out.join(crate::results::EPISODES_FILE);
    let previous = drop_duplicates(&results_path, read_finished(&results_path)?)?;
    let done = finished_keys(&previous);
    let mut queue: VecDeque<Job> = jobs
        .into_iter()
        .zip(keys)
        .filter(|(_, k)| !done.contains(k))
        .map(|(j, _)| j)
        .collect();
    let total = queue.len();
    let mut writer = ResultsWriter::open(out)?;
    let max_live = options.parallel.unwrap_or(suite.max_live_episodes).max(1);
    let mut progress = crate::progress::Progress::for_stderr(total, options.progress);
    let (mut live, mut finished_now, mut ticks, mut agent_steps) = (0usize, 0usize, 0u64, 0u64);
    let mut ended = app
        .world_mut()
        .query_filtered::<(Entity, &Outcome), With<EpisodeEnded>>();
    let stepping = std::time::Instant::now();
    loop {
        while live < max_live {
            let Some(job) = queue.pop_front() else { break };
            match spawn_job(app.world_mut(), suite, &job, options.render_frames) {
                Ok(()) => live += 1,
                Err(e) => {
                    eprintln!("warning: {e}");
                    problems.push(e);
                }
            }
        }
        if live == 0 {
            break;
        }
        app.world_mut().run_schedule(Step);
        if options
            .cancel
            .as_ref()
            .is_some_and(|c| c.load(std::sync::atomic::Ordering::SeqCst))
        {
            break;
        }
        ticks += 1;
        progress.step(live, std::time::Instant::now());
        if let Some(f) = options.on_step {
            f(live);
        }
        let world = app.world_mut();
        let mut batch: Vec<(Entity, EpisodeResult)> =
            ended.iter(world).map(|(e, o)| (e, o.0.clone())).collect();
        if batch.is_empty() {
            continue;
        }
        batch.sort_by(|a, b| {
            (&a.1.episode_id, &a.1.strategy).cmp(&(&b.1.episode_id, &b.1.strategy))
        });
        let results: Vec<EpisodeResult> = batch.iter().map(|(_, r)| r.clone()).collect();
        writer.write(&results)?;
        for (e, r) in &batch {
            agent_steps += r.num_steps as u64;
            world.despawn(*e);
        }
        live -= batch.len();
        finished_now += batch.len();
        let now = std::time::Instant::now();
        for r in &results {
            progress.finished(r, now);
        }
    }
    let step_seconds = stepping.elapsed().as_secs_f64();
    progress.finish();
    let (service_name, cache_hits, backend_calls) = {
        let s = app.world().resource::<ferret_systems::vlm::VlmService>();
        (s.backend_name().to_string(), s.cache_hits, s.backend_calls)
    };
    let all = read_finished(&out.join(crate::results::EPISODES_FILE))?;
    let summaries = summarise(&all, suite.seed);
    let table = format_table(&summaries);
    crate::results::write_summary(
        out,
        &suite.name,
        suite.seed,
        &suite.task.success.name(),
        &all,
        &summaries,
        json!({
            "vlm_backend": service_name,
            "vlm_model": options.vlm.profile.model,
            "vlm_cache_hits_this_run": cache_hits,
            "vlm_backend_calls_this_run": backend_calls,
            "problems": problems,
            "setup_s": setup,
            "stepping_s": step_seconds,
        }),
    )?;
    record.finish(finished_now)?;
    Ok(RunReport {
        finished_now,
        resumed: previous.len(),
        ticks,
        agent_steps,
        step_seconds,
        setup,
        vlm_calls: (
            summaries.values().map(|s| s.vlm_calls).sum(),
            summaries.values().map(|s| s.vlm_failures).sum(),
        ),
        profile: app
            .world()
            .get_resource::<ferret_systems::profile::StepProfile>()
            .cloned(),
        problems,
        table,
    })
}
