//! `ferret episodes render`: runs one episode of a suite with one strategy and draws what the
//! agent ended with — the map it built, its frontiers, its value layer as a heat map (when it
//! keeps one), its trajectory, its last goal and the true target.

use std::path::Path;
use std::sync::{Arc, Mutex};

use anyhow::{Result, anyhow};
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::IntoScheduleConfigs;
use ferret_components::agent::Trajectory;
use ferret_components::episode::{Episode, EpisodeEnded};
use ferret_components::grid::{Cell, GridFrame, GridWindow, TiledGrid};
use ferret_components::maps::{ExploredMap, Frontiers, MapFrame, ObstacleMap, ValueLayers};
use ferret_components::planning::NavGoal;
use ferret_components::scene_library::SceneLibrary;
use ferret_systems::strategies::PeanutState;
use ferret_systems::strategies::peanut_input::pixel_of;
use ferret_systems::vlm::topview::{TopViewSpec, draw_top_view};
use glam::Vec3;

use crate::episodes::PreparedSuite;
use crate::runner::{RunOptions, run_prepared};
use crate::suite::Suite;

/// What the agent ended with.
#[derive(Clone, Default)]
struct Snapshot {
    frame: Option<GridFrame>,
    category: Option<ferret_scenes::Category>,
    explored: TiledGrid<bool>,
    explored_bounds: Option<ferret_components::grid::CellBounds>,
    obstacle: TiledGrid<bool>,
    frontiers: Vec<Vec<Cell>>,
    value: Option<TiledGrid<f32>>,
    trajectory: Vec<Vec3>,
    goal: Vec<Cell>,
    target: Vec<Vec<Cell>>,
}

#[derive(Resource, Clone, Default)]
struct Captured(Arc<Mutex<Snapshot>>);

#[allow(clippy::type_complexity)]
fn capture(
    captured: Res<Captured>,
    library: Res<SceneLibrary>,
    ended: Query<
        (
            &Episode,
            &Trajectory,
            Option<(&MapFrame, &ExploredMap, &ObstacleMap)>,
            Option<&Frontiers>,
            Option<&ValueLayers>,
            Option<&NavGoal>,
            Option<&PeanutState>,
        ),
        Added<EpisodeEnded>,
    >,
) {
    let Ok(mut snap) = captured.0.lock() else {
        return;
    };
    for (episode, trajectory, maps, frontiers, values, goal, peanut) in &ended {
        let scene = &library.get(episode.spec.scene).scene;
        snap.trajectory = trajectory.0.clone();
        snap.category = Some(episode.spec.category);
        if let Some((frame, explored, obstacle)) = maps {
            snap.frame = Some(frame.0);
            snap.explored = explored.0.clone();
            snap.explored_bounds = explored.bounds();
            snap.obstacle = obstacle.0.clone();
            // The target's footprint corners, as map cells (for its labelled box).
            snap.target = scene
                .objects
                .iter()
                .filter(|o| o.category == episode.spec.category)
                .map(|o| {
                    o.bounds
                        .footprint()
                        .iter()
                        .map(|p| frame.0.cell_of(Vec3::new(p.x, 0.0, p.y)))
                        .collect()
                })
                .collect();
        }
        snap.frontiers = frontiers.map_or(Vec::new(), |f| {
            f.clusters.iter().map(|c| c.members.clone()).collect()
        });
        snap.value = values.map(|v| v.value.clone());
        if let Some((window, pixels)) = peanut.and_then(|p| p.prediction.as_ref()) {
            snap.value = Some(prediction_layer(window, pixels));
        }
        snap.goal = goal.map_or(Vec::new(), |g| g.cells.clone());
    }
}

/// PEANUT's last prediction of the target as a value layer on its map cells, scaled to its
/// maximum (the probabilities are small where goals are rare).
fn prediction_layer(window: &GridWindow, pixels: &[f32]) -> TiledGrid<f32> {
    let mut layer = TiledGrid::new();
    let max = pixels.iter().copied().fold(0.0f32, f32::max).max(1e-6);
    for k in 0..window.area() {
        let cell = window.cell(k);
        if let Some(p) = pixel_of(window, cell) {
            layer.set(cell, pixels[p] / max);
        }
    }
    layer
}

/// Heat-map colour of a value in [0, 1] (blue → red).
fn heat(v: f32) -> [u8; 3] {
    let t = v.clamp(0.0, 1.0);
    [
        (255.0 * t) as u8,
        (80.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8,
        (255.0 * (1.0 - t)) as u8,
    ]
}

/// Runs episode `episode_id` of `suite` with the strategy labelled `strategy` (or, if the suite
/// has no such label, the registered strategy of that name) and writes the picture to `out`.
pub fn render_episode(suite: &Suite, episode_id: &str, strategy: &str, out: &Path) -> Result<()> {
    let mut suite = suite.clone();
    // A label of the suite, or any registered strategy with its default parameters (an
    // unknown name is reported by the runner).
    suite.strategies.retain(|s| s.label() == strategy);
    if suite.strategies.is_empty() {
        suite.strategies.push(crate::suite::StrategySpec {
            name: strategy.to_string(),
            label: None,
            params: ron::Value::Unit,
        });
    }
    let prepared = crate::episodes::prepare(&suite);
    let episodes: Vec<_> = prepared
        .episodes
        .iter()
        .filter(|e| e.key.id() == episode_id)
        .cloned()
        .collect();
    if episodes.is_empty() {
        return Err(anyhow!("suite {}: no episode `{episode_id}`", suite.name));
    }
    let run = PreparedSuite {
        library: prepared.library.clone(),
        episodes,
        problems: Vec::new(),
        timings: Default::default(),
        habitat: None,
    };
    let dir = std::env::temp_dir().join(format!("ferret-render-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let captured = Captured::default();
    let handle = captured.clone();
    run_prepared(&suite, run, &dir, &RunOptions::default(), move |app| {
        app.insert_resource(handle);
        app.add_systems(
            ferret_systems::Step,
            capture
                .in_set(ferret_systems::StepSet::Measure)
                .after(ferret_systems::measure::end_episodes),
        );
    })?;
    let _ = std::fs::remove_dir_all(&dir);
    let snap = captured.0.lock().map_err(|_| anyhow!("capture"))?.clone();
    let frame = snap
        .frame
        .ok_or_else(|| anyhow!("strategy `{strategy}` keeps no map to draw"))?;
    // The picture covers what was explored, the path and the target, with a 1 m margin.
    let mut cells: Vec<Cell> = snap
        .trajectory
        .iter()
        .map(|p| frame.cell_of(*p))
        .chain(snap.target.iter().flatten().copied())
        .collect();
    if let Some(b) = snap.explored_bounds {
        cells.extend([Cell::new(b.r0, b.c0), Cell::new(b.r1, b.c1)]);
    }
    let (r0, r1) = (
        cells.iter().map(|c| c.r).min().unwrap_or(0),
        cells.iter().map(|c| c.r).max().unwrap_or(0),
    );
    let (c0, c1) = (
        cells.iter().map(|c| c.c).min().unwrap_or(0),
        cells.iter().map(|c| c.c).max().unwrap_or(0),
    );
    let margin = frame.cells(1.0);
    let window = GridWindow {
        r0: r0 - margin,
        c0: c0 - margin,
        rows: r1 - r0 + 1 + 2 * margin,
        cols: c1 - c0 + 1 + 2 * margin,
    };
    let mut areas: Vec<(Vec<Cell>, [u8; 3])> = Vec::new();
    if let Some(value) = &snap.value {
        value.for_each_in_window(&window, |c, v| {
            if v > 0.0 {
                areas.push((vec![c], heat(v)));
            }
        });
    }
    for f in &snap.frontiers {
        areas.push((f.clone(), [255, 170, 0]));
    }
    let path: Vec<Cell> = snap.trajectory.iter().map(|p| frame.cell_of(*p)).collect();
    areas.push((path, [0, 160, 80]));
    areas.push((snap.goal.clone(), [230, 0, 200]));
    let objects: Vec<_> = snap
        .category
        .map(|c| snap.target.iter().map(|cells| (c, cells.clone())).collect())
        .unwrap_or_default();
    let agent = snap
        .trajectory
        .last()
        .map_or(Cell::new(0, 0), |p| frame.cell_of(*p));
    let map = draw_top_view(&TopViewSpec {
        explored: &snap.explored,
        obstacle: &snap.obstacle,
        frame: &frame,
        window,
        px_per_cell: 2,
        agent,
        areas: &areas,
        objects: &objects,
        markers: &[],
    });
    image::save_buffer(
        out,
        &map.rgb,
        map.width,
        map.height,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| anyhow!("{}: {e}", out.display()))
}
