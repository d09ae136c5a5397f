//! `ferret bench …`: throughput figures for docs/BENCHMARKS.md.

use std::time::Instant;

use anyhow::Result;
use glam::Vec3;
use rayon::prelude::*;

use ferret_components::sensors::CameraRig;
use ferret_scenes::SceneGeometry;
use ferret_scenes::generate::{HouseConfig, generate_house};
use ferret_scenes::solid::CompileOptions;

/// Renders one level depth frame of `rig` with the simulator's renderer; returns how many
/// pixels have a return (so the work cannot be optimised away).
pub fn cast_frame(rays: &ferret_scenes::RayCaster, rig: &CameraRig, eye: Vec3, yaw: f32) -> usize {
    let mut depth = vec![0.0f32; rig.pixels()];
    ferret_systems::sense::render_frame(rays, rig, eye, yaw, 0.0, Some(&mut depth), None, None);
    depth.iter().filter(|&&d| d > 0.0).count()
}

fn camera_poses(geometry: &SceneGeometry, n: usize) -> Vec<(Vec3, f32)> {
    let nav = &geometry.nav;
    let cells: Vec<usize> = (0..nav.component.len())
        .filter(|&k| nav.component[k] == 1)
        .collect();
    (0..n)
        .map(|k| {
            let cell = cells[(k * 7919) % cells.len()];
            let p = nav.cell_centre(cell % nav.width, cell / nav.width);
            (p + Vec3::Y * 0.88, k as f32 * 0.7)
        })
        .collect()
}

/// `ferret bench scenes`: house generation rate and primary-ray rate on this machine.
pub fn scenes(houses: u64, threads: Option<usize>) -> Result<()> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()?;
    let config = HouseConfig::default();
    pool.install(|| -> Result<()> {
        let t = Instant::now();
        let results: Vec<_> = (0..houses).into_par_iter().map(|i| generate_house(&config, 1, i)).collect();
        let secs = t.elapsed().as_secs_f64();
        let ok: Vec<_> = results.into_iter().filter_map(Result::ok).collect();
        let drawn: u32 = ok.iter().map(|h| h.attempts).sum();
        let threads = rayon::current_num_threads();
        println!(
            "houses: {} in {:.2} s on {threads} threads = {:.1} houses/s ({:.2} ms per house per thread, validation included); {:.1}% passed validation first time",
            ok.len(),
            secs,
            ok.len() as f64 / secs,
            1e3 * secs * threads as f64 / ok.len() as f64,
            100.0 * ok.len() as f64 / drawn as f64
        );
        // Primary rays at the `fast` (160 × 120) and `habitat` (640 × 480) cameras, HFOV 79°.
        let house = &ok[0].scene;
        let geometry = SceneGeometry::build(house, CompileOptions::default(), config.body);
        for (w, h) in [(160usize, 120usize), (640, 480)] {
            let poses = camera_poses(&geometry, if w == 160 { 2000 } else { 200 });
            let t = Instant::now();
            let rig = CameraRig {
                width: w as u32,
                height: h as u32,
                ..CameraRig::HABITAT
            };
            let hits: usize = poses
                .par_iter()
                .map(|&(eye, yaw)| cast_frame(&geometry.rays, &rig, eye, yaw))
                .sum();
            let secs = t.elapsed().as_secs_f64();
            let rays = (poses.len() * w * h) as f64;
            println!(
                "rays {w}x{h}: {:.2} M rays/s on {threads} threads ({:.1}% hit) against {} ({} boxes)",
                rays / secs / 1e6,
                100.0 * hits as f64 / rays,
                house.id,
                geometry.rays.len()
            );
        }
        Ok(())
    })
}

/// Resident set size of this process (bytes), from /proc/self/statm; 0 where unavailable.
pub fn resident_bytes() -> u64 {
    let pages = std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .nth(1)
                .and_then(|v| v.parse::<u64>().ok())
        })
        .unwrap_or(0);
    pages * 4096
}

static PEAK_LIVE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
static PEAK_RSS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

fn record_peak(live: usize) {
    use std::sync::atomic::Ordering::Relaxed;
    if live >= PEAK_LIVE.load(Relaxed) {
        PEAK_LIVE.store(live, Relaxed);
        PEAK_RSS.fetch_max(resident_bytes(), Relaxed);
    }
}

/// `ferret bench run`: throughput of the step loop and memory per live episode. Scenes and
/// episodes are prepared once; each configuration runs one episode per live slot (8 for a
/// single slot, run one after another), `steps` actions each (a tenth of that when every agent
/// renders full Habitat frames).
pub fn run(
    threads: Option<usize>,
    steps: u32,
    renderer: ferret_scenes::Renderer,
    only: Option<Vec<String>>,
) -> Result<()> {
    use crate::episodes::PreparedSuite;
    use crate::runner::{RunOptions, init_thread_pools, run_prepared};
    use crate::suite::{SceneSource, SensorSpec, StrategySpec, Suite};
    use std::sync::atomic::Ordering::Relaxed;
    init_thread_pools(threads);
    let out = std::env::temp_dir().join(format!("ferret-bench-{}", std::process::id()));
    let mut suite = Suite::load("smoke")?;
    suite.name = "bench".into();
    suite.scenes = SceneSource::Generated { count: 8, seed: 1 };
    suite.episodes_per_scene = 32;
    suite.renderer = renderer;
    let t = Instant::now();
    let prepared = crate::episodes::prepare(&suite);
    println!(
        "prepared {} scenes, {} episodes in {:.1} s on {} threads",
        prepared.library.scenes.len(),
        prepared.episodes.len(),
        t.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    println!(
        "strategy  camera   frames  live  steps/ep  agent-steps/s  MB/live  ms per agent-step: {}",
        ferret_systems::profile::PHASES.map(|p| p.1).join(" / ")
    );
    // Oracle and random with and without frames at both cameras and 1, 64, 256 live episodes;
    // then the map strategies (their own camera, RGB every step for vlfm) with 256 live.
    let mut rows = Vec::new();
    for preset in ["fast", "habitat"] {
        for frames in [false, true] {
            for live in [1usize, 64, 256] {
                for strategy in ["oracle", "random"] {
                    rows.push((strategy, preset, frames, live));
                }
            }
        }
    }
    for strategy in ["fbe", "stubborn", "vlfm"] {
        rows.push((strategy, "fast", true, 256));
    }
    let wanted = |s: &str| only.as_ref().is_none_or(|o| o.iter().any(|n| n == s));
    for (strategy, preset, frames, live) in rows.into_iter().filter(|r| wanted(r.0)) {
        let mut suite = suite.clone();
        suite.strategies = vec![StrategySpec {
            name: strategy.into(),
            label: None,
            params: ron::Value::Unit,
        }];
        suite.sensor = SensorSpec::Preset(preset.into());
        suite.task.step_limit = if frames && preset == "habitat" {
            (steps / 10).max(1)
        } else {
            steps
        };
        let jobs = live.max(8);
        let run_set = PreparedSuite {
            library: prepared.library.clone(),
            episodes: prepared.episodes.iter().take(jobs).cloned().collect(),
            problems: Vec::new(),
            timings: Default::default(),
            habitat: None,
        };
        let _ = std::fs::remove_dir_all(&out);
        PEAK_LIVE.store(0, Relaxed);
        PEAK_RSS.store(0, Relaxed);
        let base = resident_bytes();
        let options = RunOptions {
            parallel: Some(live),
            progress: false,
            render_frames: frames,
            on_step: Some(record_peak),
            profile: true,
            ..Default::default()
        };
        let report = run_prepared(&suite, run_set, &out, &options, |_| {})?;
        let peak_live = PEAK_LIVE.load(Relaxed).max(1);
        let per_live = PEAK_RSS.load(Relaxed).saturating_sub(base) as f64 / peak_live as f64 / 1e6;
        let phases = report
            .profile
            .map(|p| {
                let ms = p.ms_per_agent_step();
                ms.map(|m| format!("{m:.3}")).join(" / ")
            })
            .unwrap_or_default();
        println!(
            "{strategy:<9} {preset:<8} {:<7} {live:>4}  {:>8}  {:>13.0}  {:>7.2}  {phases}",
            if frames { "yes" } else { "no" },
            suite.task.step_limit,
            report.agent_steps as f64 / report.step_seconds,
            per_live
        );
    }
    let _ = std::fs::remove_dir_all(&out);
    Ok(())
}

/// The timed parts of a step, in schedule order: depth projection; frontier extraction;
/// object instances with Stubborn's evidence channels; collision/visited marks with the local
/// planner; the strategy's decision. The bench forces this order (one thread runs them in
/// sequence anyway) so that each system's time falls in its own bucket.
const BUCKETS: [&str; 5] = ["map", "frontiers", "objects", "plan", "decide"];
const MAP: usize = 0;
const FRONTIERS: usize = 1;
const OBJECTS: usize = 2;
const PLAN: usize = 3;
const DECIDE: usize = 4;

/// What `ferret bench maps` accumulates while the world steps.
#[derive(Default, Debug, Clone)]
struct MapStats {
    /// Wall time spent in each bucket of [`BUCKETS`].
    buckets: [f64; BUCKETS.len()],
    /// The last phase mark of this step (`None` outside the timed phases).
    last: Option<Instant>,
    /// Agent-steps that went through those phases.
    agent_steps: u64,
    /// Largest map memory of an agent at its episode's end (bytes), with its explored area (m²).
    peak_bytes: usize,
    peak_explored_m2: f64,
    /// Largest explored area (m²) and the memory at it.
    widest_m2: f64,
    widest_bytes: usize,
    /// Local-planner fields marched afresh, summed over ended episodes.
    marches: u64,
    /// Local-planner fields repaired, summed over ended episodes.
    repairs: u64,
    /// PEANUT's learned predictions and their wall time (s), summed over ended episodes.
    predictions: u64,
    prediction_secs: f64,
}

/// Shared handle to the stats, a resource of the benchmark's world.
#[derive(bevy_ecs::prelude::Resource, Clone, Default)]
struct MapClock(std::sync::Arc<std::sync::Mutex<MapStats>>);

fn map_phase_start(clock: bevy_ecs::prelude::Res<MapClock>) {
    if let Ok(mut s) = clock.0.lock() {
        s.last = Some(Instant::now());
    }
}

/// Adds the time since the last mark to bucket `B` of [`BUCKETS`].
fn map_phase_mark<const B: usize>(clock: bevy_ecs::prelude::Res<MapClock>) {
    if let Ok(mut s) = clock.0.lock()
        && let Some(t) = s.last
    {
        let now = Instant::now();
        s.buckets[B] += (now - t).as_secs_f64();
        s.last = Some(now);
    }
}

fn map_phase_end(
    clock: bevy_ecs::prelude::Res<MapClock>,
    live: bevy_ecs::prelude::Query<
        (),
        (
            bevy_ecs::prelude::With<ferret_components::maps::ObstacleMap>,
            bevy_ecs::prelude::Without<ferret_components::episode::EpisodeEnded>,
        ),
    >,
) {
    if let Ok(mut s) = clock.0.lock()
        && let Some(t) = s.last.take()
    {
        s.buckets[PLAN] += t.elapsed().as_secs_f64();
        s.agent_steps += live.iter().count() as u64;
    }
}

/// Map memory of each agent whose episode just ended: every layer's tiles plus the planner field.
#[allow(clippy::type_complexity)]
fn record_map_memory(
    clock: bevy_ecs::prelude::Res<MapClock>,
    ended: bevy_ecs::prelude::Query<
        (
            &ferret_components::maps::ObstacleMap,
            &ferret_components::maps::ExploredMap,
            Option<&ferret_components::maps::SemanticMaps>,
            Option<&ferret_components::planning::CollisionMap>,
            Option<&ferret_components::planning::PessimisticCollisionMap>,
            Option<&ferret_components::planning::VisitedMap>,
            Option<&ferret_components::planning::PlannerState>,
            Option<&ferret_components::stubborn::StubbornEvidence>,
        ),
        bevy_ecs::prelude::Added<ferret_components::episode::EpisodeEnded>,
    >,
) {
    let Ok(mut s) = clock.0.lock() else { return };
    for (obstacle, explored, semantic, collision, pessimistic, visited, planner, evidence) in &ended
    {
        let mut bytes = obstacle.0.memory_bytes() + explored.0.memory_bytes();
        bytes += semantic.map_or(0, |m| m.layers.iter().map(|l| l.memory_bytes()).sum());
        bytes += collision.map_or(0, |c| c.0.memory_bytes());
        bytes += pessimistic.map_or(0, |c| c.0.memory_bytes());
        bytes += visited.map_or(0, |v| v.area.memory_bytes() + v.line.memory_bytes());
        bytes += planner.map_or(0, |p| p.field.capacity() * 4 + p.trav.capacity());
        s.marches += planner.map_or(0, |p| p.replans as u64);
        s.repairs += planner.map_or(0, |p| p.repairs as u64);
        bytes += evidence.map_or(0, |e| e.goal.memory_bytes() + e.conflict.memory_bytes());
        let mut cells = 0usize;
        if let Some(b) = explored.bounds() {
            explored
                .0
                .for_each_in(b.r0, b.r1 + 1, b.c0, b.c1 + 1, |_, v| cells += v as usize);
        }
        let m2 = cells as f64 * 0.05 * 0.05;
        if bytes > s.peak_bytes {
            s.peak_bytes = bytes;
            s.peak_explored_m2 = m2;
        }
        if m2 > s.widest_m2 {
            s.widest_m2 = m2;
            s.widest_bytes = bytes;
        }
    }
}

/// PEANUT's learned predictions (count and time) of each agent whose episode just ended.
fn record_inference(
    clock: bevy_ecs::prelude::Res<MapClock>,
    ended: bevy_ecs::prelude::Query<
        &ferret_systems::strategies::PeanutState,
        bevy_ecs::prelude::Added<ferret_components::episode::EpisodeEnded>,
    >,
) {
    let Ok(mut s) = clock.0.lock() else { return };
    for state in &ended {
        s.predictions += state.inference.0 as u64;
        s.prediction_secs += state.inference.1.as_secs_f64();
    }
}

/// `ferret bench maps`: wall time per agent-step of depth projection, frontiers, object
/// instances (with Stubborn's evidence), planning (collision/visited marks and the local
/// planner) and the strategy's decision, for `fbe`, `stubborn` and `peanut` (whose decision
/// holds its prediction and goal choice) on the default suite's episodes; "budget" is map +
/// frontiers + plan (ISSUE 4 req. 11); and the map memory agents end with.
pub fn maps(threads: Option<usize>, episodes: usize) -> Result<()> {
    use crate::episodes::PreparedSuite;
    use crate::runner::{RunOptions, init_thread_pools, run_prepared};
    use crate::suite::{StrategySpec, Suite};
    use bevy_ecs::schedule::IntoScheduleConfigs;
    use ferret_systems::{Step, StepSet};
    init_thread_pools(threads);
    let out = std::env::temp_dir().join(format!("ferret-bench-maps-{}", std::process::id()));
    let suite = Suite::load("default")?;
    let prepared = crate::episodes::prepare(&suite);
    let threads = rayon::current_num_threads();
    println!("ms per agent-step, wall time on {threads} threads (core time = wall × threads)");
    println!(
        "strategy  episodes  agent-steps  map  frontiers  objects  plan  decide  budget  total  peak map MB (explored m²)  widest explored m² (MB)  marches/100 steps  repairs/100 steps"
    );
    let mut inference = Vec::new();
    for strategy in ["fbe", "stubborn", "peanut"] {
        let mut suite = suite.clone();
        suite.strategies = vec![StrategySpec {
            name: strategy.into(),
            label: None,
            params: ron::Value::Unit,
        }];
        let run_set = PreparedSuite {
            library: prepared.library.clone(),
            episodes: prepared.episodes.iter().take(episodes).cloned().collect(),
            problems: Vec::new(),
            timings: Default::default(),
            habitat: None,
        };
        let _ = std::fs::remove_dir_all(&out);
        let clock = MapClock::default();
        let handle = clock.clone();
        let options = RunOptions {
            progress: false,
            ..Default::default()
        };
        run_prepared(&suite, run_set, &out, &options, move |app| {
            app.insert_resource(handle);
            // Marks between the systems of the Map set, so each one's time is its own bucket.
            use ferret_systems::frontiers::extract_frontiers;
            use ferret_systems::mapping::project_depth;
            use ferret_systems::objects::track_object_instances;
            use ferret_systems::planning::mark_visited_and_collisions;
            use ferret_systems::strategies::accumulate_stubborn_evidence;
            app.add_systems(
                Step,
                (
                    map_phase_start
                        .after(StepSet::Perceive)
                        .before(StepSet::Map),
                    map_phase_mark::<MAP>
                        .after(project_depth)
                        .before(extract_frontiers),
                    map_phase_mark::<FRONTIERS>
                        .after(extract_frontiers)
                        .before(track_object_instances)
                        .before(accumulate_stubborn_evidence),
                    map_phase_mark::<OBJECTS>
                        .after(track_object_instances)
                        .after(accumulate_stubborn_evidence)
                        .before(mark_visited_and_collisions),
                    map_phase_mark::<PLAN>
                        .after(mark_visited_and_collisions)
                        .after(StepSet::Map)
                        .before(StepSet::Decide),
                    map_phase_mark::<DECIDE>
                        .after(StepSet::Decide)
                        .before(StepSet::Plan),
                    map_phase_end.after(StepSet::Plan).before(StepSet::Act),
                    (record_map_memory, record_inference)
                        .in_set(StepSet::Measure)
                        .after(ferret_systems::measure::end_episodes),
                ),
            );
        })?;
        let s = clock
            .0
            .lock()
            .map_err(|_| anyhow::anyhow!("stats"))?
            .clone();
        let ms = |secs: f64| 1e3 * secs / s.agent_steps.max(1) as f64;
        let per = ms(s.buckets.iter().sum());
        println!(
            "{strategy:<9} {:>8}  {:>11}  {:.3}  {:.3}  {:.3}  {:.3}  {:.3}  {:.3}  {:.3}  {:>6.2} ({:.0})  {:.0} ({:.2})  {:.1}  {:.1}",
            episodes.min(prepared.episodes.len()),
            s.agent_steps,
            ms(s.buckets[MAP]),
            ms(s.buckets[FRONTIERS]),
            ms(s.buckets[OBJECTS]),
            ms(s.buckets[PLAN]),
            ms(s.buckets[DECIDE]),
            ms(s.buckets[MAP] + s.buckets[FRONTIERS] + s.buckets[PLAN]),
            per,
            s.peak_bytes as f64 / 1e6,
            s.peak_explored_m2,
            s.widest_m2,
            s.widest_bytes as f64 / 1e6,
            100.0 * s.marches as f64 / s.agent_steps.max(1) as f64,
            100.0 * s.repairs as f64 / s.agent_steps.max(1) as f64
        );
        if s.predictions > 0 {
            inference.push(format!(
                "{strategy:<9} {:>11}  {:>17.1}  {:>13.3}  {:>11.3}",
                s.predictions,
                100.0 * s.predictions as f64 / s.agent_steps.max(1) as f64,
                1e3 * s.prediction_secs / s.predictions as f64,
                ms(s.prediction_secs)
            ));
        }
    }
    if !inference.is_empty() {
        println!(
            "learned prediction (input, model, spreading; part of decide), wall time on {threads} threads"
        );
        println!("strategy  predictions  per 100 agent-steps  ms/prediction  ms/agent-step");
        for line in inference {
            println!("{line}");
        }
    }
    let _ = std::fs::remove_dir_all(&out);
    Ok(())
}
