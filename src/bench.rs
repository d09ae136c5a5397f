//! `ferret bench …`: throughput figures for docs/BENCHMARKS.md.

use std::time::Instant;

use anyhow::Result;
use glam::Vec3;
use rayon::prelude::*;

use ferret_scenes::SceneGeometry;
use ferret_scenes::generate::{HouseConfig, generate_house};
use ferret_scenes::solid::CompileOptions;

/// Renders one depth frame (W × H, HFOV in degrees) with the simulator's renderer; returns
/// how many pixels have a return (so the work cannot be optimised away).
pub fn cast_frame(
    geometry: &SceneGeometry,
    eye: Vec3,
    yaw: f32,
    width: usize,
    height: usize,
    hfov_deg: f32,
) -> usize {
    let rig = ferret_components::sensors::CameraRig {
        width: width as u32,
        height: height as u32,
        hfov_deg,
        ..ferret_components::sensors::CameraRig::HABITAT
    };
    let mut depth = vec![0.0f32; width * height];
    ferret_systems::sense::render_frame(
        &geometry.rays,
        &rig,
        eye,
        yaw,
        0.0,
        Some(&mut depth),
        None,
        None,
    );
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
            let hits: usize = poses.par_iter().map(|&(eye, yaw)| cast_frame(&geometry, eye, yaw, w, h, 79.0)).sum();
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
pub fn run(threads: Option<usize>, steps: u32) -> Result<()> {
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
    let t = Instant::now();
    let prepared = crate::episodes::prepare(&suite);
    println!(
        "prepared {} scenes, {} episodes in {:.1} s on {} threads",
        prepared.library.scenes.len(),
        prepared.episodes.len(),
        t.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    println!("strategy  camera   frames  live  steps/ep  agent-steps/s  MB/live");
    for preset in ["fast", "habitat"] {
        for frames in [false, true] {
            for live in [1usize, 64, 256] {
                for strategy in ["oracle", "random"] {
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
                    };
                    let report = run_prepared(&suite, run_set, &out, &options, |_| {})?;
                    let peak_live = PEAK_LIVE.load(Relaxed).max(1);
                    let per_live =
                        PEAK_RSS.load(Relaxed).saturating_sub(base) as f64 / peak_live as f64 / 1e6;
                    println!(
                        "{strategy:<9} {preset:<8} {:<7} {live:>4}  {:>8}  {:>13.0}  {:>7.2}",
                        if frames { "yes" } else { "no" },
                        suite.task.step_limit,
                        report.agent_steps as f64 / report.step_seconds,
                        per_live
                    );
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&out);
    Ok(())
}
