//! `fbe`: frontier-based exploration (METHODS.md §2.2). SemExp mapping, default frontiers, goal
//! = the frontier waypoint nearest by FMM on the agent's own map, re-chosen every 25 steps, on
//! arrival or when it disappears; once the detector has put the target on the map, go there
//! and STOP.

use std::sync::Arc;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::agent::{AgentPose, AwaitingVlm, Odometry};
use ferret_components::episode::{Episode, EpisodeEnded};
use ferret_components::grid::{Cell, GridWindow};
use ferret_components::maps::{Frontiers, MapFrame, MappingConfig, ObstacleMap, SemanticMaps};
use ferret_components::objects::KnownObjects;
use ferret_components::perception::{Detections, Detector, DetectorProfile};
use ferret_components::planning::{CollisionMap, NavGoal, PlannerConfig, PlannerState, VisitedMap};
use ferret_components::sensors::{DepthFrame, SemanticFrame, SuiteCamera};
use ferret_components::strategy::{StrategyRegistry, parse_params};
use serde::Deserialize;

use crate::mapping::map_components;
use crate::planning::{PlanMaps, goal_field, planner_components, traversable};
use crate::schedule::{Step, StepSet};
use ferret_scenes::geodesic::Until;

/// FBE parameters and state.
#[derive(Component, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Fbe {
    /// Detector profile (`noisy` or `ground_truth`).
    pub detector: String,
    /// Steps between frontier choices (SemExp's global step).
    pub reselect_every: u32,
    /// Frontiers closer than this (cells) are skipped (METHODS.md §1.4: 0.5 m).
    pub min_distance_cells: f32,
    /// Step of the last choice.
    #[serde(skip)]
    pub chosen_at: u32,
}

impl Default for Fbe {
    fn default() -> Self {
        Fbe {
            detector: "noisy".into(),
            reselect_every: 25,
            min_distance_cells: 10.0,
            chosen_at: 0,
        }
    }
}

/// Registers `fbe` and its decision system.
pub struct FbePlugin;

impl Plugin for FbePlugin {
    fn build(&self, app: &mut App) {
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register("fbe", |agent, params| {
                let fbe = parse_params::<Fbe>(params)?;
                let profile = DetectorProfile::builtin(&fbe.detector).ok_or_else(|| {
                    format!(
                        "detector: unknown profile `{}` (known: ground_truth, noisy)",
                        fbe.detector
                    )
                })?;
                let rig = agent.world().resource::<SuiteCamera>().0;
                let start = agent
                    .get::<AgentPose>()
                    .ok_or("agent has no pose")?
                    .position;
                let target = agent
                    .get::<Episode>()
                    .ok_or("agent has no episode")?
                    .spec
                    .category;
                agent.insert((
                    fbe,
                    rig,
                    DepthFrame::default(),
                    SemanticFrame::default(),
                    Detector(Arc::new(profile)),
                    Detections::default(),
                    KnownObjects::default(),
                    SemanticMaps::new(&[target]),
                ));
                agent.insert(map_components(start, MappingConfig::default()));
                agent.insert(planner_components(PlannerConfig::default()));
                Ok(())
            });
        app.add_systems(Step, decide_fbe.in_set(StepSet::Decide));
    }
}

/// A chosen frontier is kept while some frontier waypoint lies within this many cells of it.
const STILL_THERE_CELLS: i32 = 10;

/// Sets the planner's goal: the mapped target if any, else the nearest reachable frontier.
#[allow(clippy::type_complexity)]
pub fn decide_fbe(
    mut agents: Query<
        (
            &mut Fbe,
            &Episode,
            &MapFrame,
            &AgentPose,
            &SemanticMaps,
            &Frontiers,
            &ObstacleMap,
            (&CollisionMap, &VisitedMap),
            &PlannerConfig,
            &PlannerState,
            &Odometry,
            &mut NavGoal,
        ),
        (Without<AwaitingVlm>, Without<EpisodeEnded>),
    >,
) {
    agents.par_iter_mut().for_each(
        |(
            mut fbe,
            episode,
            frame,
            pose,
            semantic,
            frontiers,
            obstacle,
            (collision, visited),
            config,
            state,
            odometry,
            mut goal,
        )| {
            let agent = frame.0.cell_of(pose.position);
            let window = GridWindow::centred(agent, config.window_cells);
            // The target on the map: every cell of its layer in the window.
            let mut target = Vec::new();
            if let Some(layer) = semantic.layer(episode.spec.category) {
                layer.for_each_in_window(&window, |cell, v| {
                    if v > 0 {
                        target.push(cell);
                    }
                });
            }
            if !target.is_empty() {
                goal.set(target, true);
                return;
            }
            let current = goal.cells.first().copied();
            // Frontiers are re-extracted whenever the map grows and their waypoints shift by a
            // few cells; the chosen one is still there while a waypoint stays within 0.5 m.
            let still_there = current.is_some_and(|c| {
                frontiers.clusters.iter().any(|f| {
                    let (dr, dc) = (f.waypoint.r - c.r, f.waypoint.c - c.c);
                    dr * dr + dc * dc <= STILL_THERE_CELLS * STILL_THERE_CELLS
                })
            });
            let due = odometry.steps >= fbe.chosen_at + fbe.reselect_every;
            if current.is_some() && still_there && !due && !state.at_goal && !state.unreachable {
                return;
            }
            // Nearest frontier waypoint by FMM from the agent on its own traversable map.
            let maps = PlanMaps::of(obstacle, collision, None, visited);
            let trav = traversable(window, &maps, true, config, agent);
            // The march stops at the nearest candidate, so the field is only as large as
            // the distance to it.
            let candidates: Vec<Cell> = frontiers
                .clusters
                .iter()
                .map(|f| f.waypoint)
                .filter(|&w| Some(w) != current.filter(|_| state.at_goal))
                .collect();
            let mut targets = vec![false; window.area()];
            for &w in &candidates {
                if let Some(k) = window.index(w) {
                    targets[k] = true;
                }
            }
            let until = Until::Nearest {
                targets: &targets,
                min: fbe.min_distance_cells,
            };
            let from_agent = goal_field(window, &trav, &[agent], 0, until);
            let best = candidates
                .iter()
                .filter_map(|&w| {
                    let d = from_agent[window.index(w)?];
                    (d.is_finite() && d >= fbe.min_distance_cells).then_some((d, w))
                })
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            fbe.chosen_at = odometry.steps;
            match best {
                Some((_, waypoint)) => goal.set(vec![waypoint], false),
                // Nothing left to explore in reach: spin in place and wait for the map to grow.
                None => goal.set(
                    vec![Cell::new(agent.r, agent.c + 2 * config.step_cells)],
                    false,
                ),
            }
        },
    );
}
