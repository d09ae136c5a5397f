//! `fbe`: frontier-based exploration (METHODS.md §2.2). SemExp mapping, default frontiers, goal
//! = the frontier waypoint nearest by FMM on the agent's own map, re-chosen every 25 steps, on
//! arrival or when it disappears; once the detector has put the target on the map, go there
//! and STOP. `fbe_verify` (PEANUT-LLM's validation idea) is FBE with `verify: true`: at the
//! target it asks the VLM "is there a <target> in this image?" with the current view and the
//! detection's box before it STOPs, and keeps exploring with those cells blacklisted on a "no".

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::agent::Stepping;
use ferret_components::agent::{AgentPose, CameraPitch, Odometry};
use ferret_components::episode::Episode;
use ferret_components::grid::{Cell, GridWindow};
use ferret_components::maps::{Frontiers, MapFrame, MappingConfig, ObstacleMap, SemanticMaps};
use ferret_components::objects::RejectedTargets;
use ferret_components::perception::Detections;
use ferret_components::planning::{CollisionMap, NavGoal, PlannerConfig, PlannerState, VisitedMap};
use ferret_components::scene_library::SceneLibrary;
use ferret_components::sensors::CameraRig;
use ferret_components::strategy::{StrategyRegistry, parse_params};
use ferret_components::vlm::{VlmAnswer, VlmQuery, VlmReply, VlmRequest};
use glam::Vec2;
use serde::Deserialize;

use crate::planning::{PlanMaps, goal_field, planner_components, traversable};
use crate::schedule::{Step, StepSet};
use crate::vlm::views::capture_view;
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
    /// Ask the VLM to verify the target before STOP (`fbe_verify`).
    pub verify: bool,
    /// Step of the last choice.
    #[serde(skip)]
    pub chosen_at: u32,
    /// Verification in flight: the request entity.
    #[serde(skip)]
    pub asking: Option<Entity>,
    /// The VLM said yes (or could not answer): STOP at the target.
    #[serde(skip)]
    pub confirmed: bool,
    /// Turns taken at the target without the detector seeing it.
    #[serde(skip)]
    pub turns_at_target: u32,
    /// The goal handed to the planner is the mapped target (not a frontier).
    #[serde(skip)]
    pub on_target: bool,
}

impl Default for Fbe {
    fn default() -> Self {
        Fbe {
            detector: "noisy".into(),
            reselect_every: 25,
            min_distance_cells: 10.0,
            verify: false,
            chosen_at: 0,
            asking: None,
            confirmed: false,
            turns_at_target: 0,
            on_target: false,
        }
    }
}

/// Registers `fbe` and its decision system.
pub struct FbePlugin;

impl Plugin for FbePlugin {
    fn build(&self, app: &mut App) {
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register("fbe", |agent, params| spawn_fbe(agent, params, false));
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register("fbe_verify", |agent, params| spawn_fbe(agent, params, true));
        app.add_systems(
            Step,
            (verify_fbe_target, decide_fbe)
                .chain()
                .in_set(StepSet::Decide),
        );
    }
}

/// Inserts FBE's components; `verify` is the registered name's default for the parameter.
fn spawn_fbe(agent: &mut EntityWorldMut, params: &ron::Value, verify: bool) -> Result<(), String> {
    let mut fbe = parse_params::<Fbe>(params)?;
    fbe.verify |= verify;
    let detector = fbe.detector.clone();
    agent.insert(fbe);
    super::insert_perception(agent, &detector, None, MappingConfig::default(), false)?;
    agent.insert(planner_components(PlannerConfig::default()));
    agent.insert(RejectedTargets::default());
    Ok(())
}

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
            &mut Frontiers,
            &ObstacleMap,
            (&CollisionMap, &VisitedMap, &RejectedTargets),
            &PlannerConfig,
            &PlannerState,
            &Odometry,
            &mut NavGoal,
        ),
        Stepping,
    >,
) {
    agents.par_iter_mut().for_each(
        |(
            mut fbe,
            episode,
            frame,
            pose,
            semantic,
            mut frontiers,
            obstacle,
            (collision, visited, rejected),
            config,
            state,
            odometry,
            mut goal,
        )| {
            let agent = frame.0.cell_of(pose.position);
            let window = GridWindow::centred(agent, config.window_cells);
            // The target on the map: every cell of its layer in the window.
            let target = super::target_cells(
                semantic,
                episode.spec.category,
                &window,
                &frame.0,
                &rejected.0,
            );
            if !target.is_empty() {
                // Verifying agents only STOP once the VLM agreed.
                goal.set(target, !fbe.verify || fbe.confirmed);
                fbe.on_target = true;
                return;
            }
            fbe.confirmed = false;
            fbe.on_target = false;
            let current = goal.cells.first().copied();
            let still_there = current.is_some_and(|c| {
                super::still_there(frontiers.clusters.iter().map(|f| f.waypoint), c)
            });
            let due = odometry.steps >= fbe.chosen_at + fbe.reselect_every;
            if current.is_some() && still_there && !due && !state.at_goal && !state.unreachable {
                return;
            }
            super::note_reached(&mut frontiers, &goal, state);
            // Nearest frontier waypoint by FMM from the agent on its own traversable map.
            let maps = PlanMaps::of(obstacle, collision, None, visited);
            let trav = traversable(window, &maps, true, config, agent);
            // The march stops at the nearest candidate, so the field is only as large as
            // the distance to it.
            let candidates: Vec<Cell> = frontiers
                .clusters
                .iter()
                .map(|f| f.waypoint)
                .filter(|&w| super::unreached(&frontiers, w))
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

/// Full turns' worth of 30° turns spent looking for the target at the goal before asking
/// without a box.
const TURNS_BEFORE_ASKING: u32 = 12;

/// `fbe_verify` (Decide, before `decide_fbe`): at the target (the planner reached it without
/// stopping) asks the VLM to verify it with the current view and the target detection's box;
/// on "yes", or when the call failed (unverified FBE's behaviour), lets the agent STOP; on
/// "no", blacklists the target cells so exploration goes on.
#[allow(clippy::type_complexity)]
pub fn verify_fbe_target(
    mut commands: Commands,
    library: Res<SceneLibrary>,
    replies: Query<&VlmReply>,
    mut agents: Query<
        (
            Entity,
            &mut Fbe,
            &Episode,
            (&CameraRig, &CameraPitch, &AgentPose, &Odometry),
            &Detections,
            &NavGoal,
            &PlannerState,
            &MapFrame,
            &mut RejectedTargets,
        ),
        Stepping,
    >,
) {
    for (
        entity,
        mut fbe,
        episode,
        (rig, pitch, pose, odometry),
        detections,
        goal,
        state,
        frame,
        mut rejected,
    ) in &mut agents
    {
        if !fbe.verify {
            continue;
        }
        if fbe.asking.is_some() {
            let Some(answer) = super::take_reply(&mut commands, &replies, fbe.asking) else {
                continue;
            };
            match answer {
                Some(VlmAnswer::Verify { yes: false, .. }) if !goal.cells.is_empty() => {
                    let sum: Vec2 = goal.cells.iter().map(|&c| frame.0.centre_xz(c)).sum();
                    rejected.0.push(sum / goal.cells.len() as f32);
                    fbe.confirmed = false;
                }
                // "yes", or no usable answer: fall back to trusting the detector.
                _ => fbe.confirmed = true,
            }
            fbe.asking = None;
            fbe.turns_at_target = 0;
            continue;
        }
        if !fbe.on_target || fbe.confirmed || !state.at_goal {
            fbe.turns_at_target = 0;
            continue;
        }
        // The planner turns the agent in place at the goal: ask once the target is in view.
        let seen = detections
            .list
            .iter()
            .filter(|d| d.category == episode.spec.category)
            .max_by_key(|d| d.pixels);
        fbe.turns_at_target += 1;
        if seen.is_none() && fbe.turns_at_target < TURNS_BEFORE_ASKING {
            continue;
        }
        let scene = library.get(episode.spec.scene);
        let request = commands
            .spawn(VlmRequest::new(
                entity,
                episode,
                odometry.steps,
                VlmQuery::VerifyTarget {
                    target: episode.spec.category,
                    view: capture_view(scene, rig, pose, pitch.0),
                    region: seen.map(|d| d.bbox),
                },
            ))
            .id();
        fbe.asking = Some(request);
    }
}
