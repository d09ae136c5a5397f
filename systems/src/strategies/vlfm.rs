//! `vlfm`: VLFM-like (docs/METHODS.md §2.4). A value map fed every step by the VLM's view score
//! ("Seems like there is a <target> ahead.") over the visible cone, each cell weighted by the
//! cos² confidence of its angle off the heading and fused with the confidence rule; frontiers
//! valued by the median value near their waypoint; keep-last-frontier hysteresis and the cycle
//! guard; 12 turns at the start; the point-goal routine once the target is detected.

use std::collections::BTreeSet;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::{Action, NextAction, Odometry, Stepping};
use ferret_components::episode::Episode;
use ferret_components::grid::{Cell, TiledGrid};
use ferret_components::maps::{
    ConeConfidence, Frontiers, MapScratch, MappingConfig, ValueFusion, ValueLayers,
};
use ferret_components::perception::{Detections, Detector};
use ferret_components::planning::NavGoal;
use ferret_components::strategy::{StrategyRegistry, by_name};
use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::kit::frontier_choice::{PlanView, still_there};
use crate::kit::perception::{POINT_GOAL_STOP_M, insert_perception, point_goal_planner};
use crate::kit::target_check::detected_target_points;
use crate::planning::planner_components;
use crate::schedule::{Step, StepSet, agent_batches};
use crate::values::view_scoring_components;

/// Frontier value: cells within this radius of the waypoint (cells; 0.5 m).
const FRONTIER_RADIUS_CELLS: i32 = 10;
/// The previous frontier is kept while its value has not dropped by more than this.
const KEEP_MARGIN: f32 = 0.01;

/// How VLFM fuses a view score into its value map.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Fusion {
    /// Confidence-weighted; a low-confidence reading never lowers a better-seen cell (VLFM).
    Weighted,
    /// Replace when the new confidence is higher (ablation).
    MaxConfidence,
}

/// VLFM's parameters.
#[derive(Component, Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Vlfm {
    /// Detector profile (its paper's detector, docs/METHODS.md §1.8).
    #[serde(deserialize_with = "by_name")]
    pub detector: Detector,
    /// TURN_LEFTs at the start (12 = a full turn).
    #[serde(deserialize_with = "ferret_scenes::limits::steps_or_zero")]
    pub initial_turns: u32,
    /// Value-map fusion.
    #[serde(deserialize_with = "by_name")]
    pub fusion: Fusion,
}

impl Default for Vlfm {
    fn default() -> Self {
        Vlfm {
            detector: Detector::Yolov7,
            initial_turns: 12,
            fusion: Fusion::Weighted,
        }
    }
}

/// VLFM's state between steps.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct VlfmState {
    /// The frontier chosen last and its value then.
    pub last: Option<(Cell, f32)>,
    /// Cycle guard: hashes of (agent cell, frontier, top-two values) already chosen.
    pub guard: BTreeSet<u64>,
    /// The point goal once the target was detected (world x, z).
    pub point_goal: Option<Vec2>,
}

/// Registers `vlfm` and its systems.
pub struct VlfmPlugin;

impl Plugin for VlfmPlugin {
    fn build(&self, app: &mut App) {
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register_params::<Vlfm>("vlfm", |agent, vlfm| {
                let fusion = match vlfm.fusion {
                    Fusion::Weighted => ValueFusion::Vlfm,
                    Fusion::MaxConfidence => ValueFusion::MaxConfidence,
                };
                let mapping = MappingConfig::fog_of_war();
                insert_perception(agent, vlfm.detector, None, mapping, true)?;
                agent.insert(view_scoring_components(ConeConfidence::VlfmCos2, fusion));
                agent.insert((vlfm, VlfmState::default()));
                agent.insert(planner_components(point_goal_planner()));
                Ok(())
            });
        app.add_systems(Step, decide_vlfm.in_set(StepSet::Decide));
    }
}

/// Median of the nonzero value cells within 0.5 m of a waypoint; −1 if none (§2.4 step 5).
pub fn frontier_value(value: &TiledGrid<f32>, waypoint: Cell) -> f32 {
    let k = FRONTIER_RADIUS_CELLS;
    let mut v = Vec::new();
    for dr in -k..=k {
        for dc in -k..=k {
            if dr * dr + dc * dc <= k * k {
                let x = value.get(Cell::new(waypoint.r + dr, waypoint.c + dc));
                if x != 0.0 {
                    v.push(x);
                }
            }
        }
    }
    if v.is_empty() {
        return -1.0;
    }
    v.sort_by(f32::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The frontier VLFM goes to: the previous one while it is still there and its value has not
/// dropped; else the best valued one the cycle guard has not seen in this state; if every one
/// is flagged, the nearest (§2.4 step 6). `valued` is sorted best first; `nearest` picks by FMM.
pub fn choose_frontier(
    valued: &[(Cell, f32)],
    last: Option<(Cell, f32)>,
    guard: &mut BTreeSet<u64>,
    agent: Cell,
    nearest: impl FnOnce(&[(Cell, f32)]) -> Option<Cell>,
) -> Option<(Cell, f32)> {
    if let Some((prev, prev_value)) = last
        && let Some(&(w, v)) = valued.iter().find(|(w, _)| still_there([*w], prev))
        && v + KEEP_MARGIN > prev_value
    {
        return Some((w, v));
    }
    let top: Vec<u32> = valued.iter().take(2).map(|(_, v)| v.to_bits()).collect();
    let state = |w: Cell| {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        for x in [agent.r, agent.c, w.r, w.c]
            .iter()
            .map(|&x| x as u32)
            .chain(top.iter().copied())
        {
            h = (h ^ x as u64).wrapping_mul(0x0100_0000_01b3);
        }
        h
    };
    if let Some(&(w, v)) = valued.iter().find(|(w, _)| !guard.contains(&state(*w))) {
        guard.insert(state(w));
        return Some((w, v));
    }
    let w = nearest(valued)?;
    valued.iter().find(|(c, _)| *c == w).copied()
}

/// What `decide_vlfm` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct DecideVlfmQuery {
    vlfm: &'static Vlfm,
    state: &'static mut VlfmState,
    episode: &'static Episode,
    odometry: &'static Odometry,
    detections: &'static Detections,
    scratch: &'static MapScratch,
    frontiers: &'static Frontiers,
    layers: &'static ValueLayers,
    goal: &'static mut NavGoal,
    next: &'static mut NextAction,
    plan: PlanView,
}

/// The start turns, the point-goal routine on a detection, else the frontier choice (Decide).
pub fn decide_vlfm(mut agents: Query<DecideVlfmQuery, Stepping>) {
    agents
        .par_iter_mut()
        .batching_strategy(agent_batches())
        .for_each(
            |DecideVlfmQueryItem {
                 vlfm,
                 mut state,
                 episode,
                 odometry,
                 detections,
                 scratch,
                 frontiers,
                 layers,
                 mut goal,
                 mut next,
                 plan,
             }| {
                if odometry.steps < vlfm.initial_turns {
                    next.0 = Some(Action::TurnLeft);
                    return;
                }
                let (pose, frame) = (plan.pose, &plan.frame.0);
                let at = Vec2::new(pose.position.x, pose.position.z);
                // Point goal: the nearest detected target point, moved only when it shifts enough.
                let nearest_point =
                    detected_target_points(episode, detections, scratch, frame, &[])
                        .into_iter()
                        .min_by(|a, b| a.distance_squared(at).total_cmp(&b.distance_squared(at)));
                if let Some(p) = nearest_point {
                    let moved = state.point_goal.is_none_or(|g| {
                        let shift = g.distance(p);
                        shift > 0.1 || (shift > 0.5 && at.distance(g) > 2.0)
                    });
                    if moved {
                        state.point_goal = Some(p);
                    }
                }
                if let Some(g) = state.point_goal {
                    if at.distance(g) < POINT_GOAL_STOP_M {
                        next.0 = Some(Action::Stop);
                        return;
                    }
                    goal.set(vec![frame.cell_of(Vec3::new(g.x, 0.0, g.y))], false);
                    return;
                }
                let mut valued: Vec<(Cell, f32)> = frontiers
                    .clusters
                    .iter()
                    .map(|f| (f.waypoint, frontier_value(&layers.value, f.waypoint)))
                    .collect();
                valued.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
                let (last, agent) = (state.last, plan.agent());
                let nearest =
                    |valued: &[(Cell, f32)]| plan.nearest_reachable(valued.iter().map(|v| v.0));
                match choose_frontier(&valued, last, &mut state.guard, agent, nearest) {
                    Some((w, v)) => {
                        state.last = Some((w, v));
                        goal.set(vec![w], false);
                    }
                    // Nothing to explore in reach: turn and wait for the map to grow.
                    None => next.0 = Some(Action::TurnLeft),
                }
            },
        );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frontier_values_are_medians_and_the_choice_keeps_a_frontier_that_holds_its_value() {
        let mut value = TiledGrid::new();
        for (k, v) in [0.2f32, 0.9, 0.4].iter().enumerate() {
            value.set(Cell::new(0, k as i32), *v);
        }
        assert_eq!(frontier_value(&value, Cell::new(0, 1)), 0.4);
        assert_eq!(frontier_value(&value, Cell::new(100, 100)), -1.0);
        let (a, b) = (Cell::new(0, 0), Cell::new(50, 50));
        let mut guard = BTreeSet::new();
        let agent = Cell::new(20, 20);
        // First choice: the best valued.
        let valued = [(b, 0.7), (a, 0.5)];
        assert_eq!(
            choose_frontier(&valued, None, &mut guard, agent, |_| None),
            Some((b, 0.7))
        );
        // b moved by 3 cells and kept its value: still b, though a is now better.
        let moved = Cell::new(52, 51);
        let valued = [(a, 0.8), (moved, 0.7)];
        assert_eq!(
            choose_frontier(&valued, Some((b, 0.7)), &mut guard, agent, |_| None),
            Some((moved, 0.7))
        );
        // Its value dropped: switch to the best.
        let valued = [(a, 0.8), (moved, 0.6)];
        assert_eq!(
            choose_frontier(&valued, Some((b, 0.7)), &mut guard, agent, |_| None),
            Some((a, 0.8))
        );
        // The same state again is a cycle: a is flagged, so the next one is taken.
        assert_eq!(
            choose_frontier(&valued, None, &mut guard, agent, |_| None),
            Some((moved, 0.6))
        );
        // Everything flagged: the nearest (by the caller's FMM).
        assert_eq!(
            choose_frontier(&valued, None, &mut guard, agent, |_| Some(a)),
            Some((a, 0.8))
        );
    }
}
