//! `fbe`: frontier-based exploration (docs/METHODS.md §2.2). SemExp mapping, default frontiers, goal
//! = the frontier waypoint nearest by FMM on the agent's own map, re-chosen every 25 steps, on
//! arrival or when it disappears; once the detector has put the target on the map, go there
//! and STOP. `fbe_verify` (PEANUT-LLM's validation idea) is FBE with `verify: true`: at the
//! target it asks the VLM "is there a <target> in this image?" with the current view and the
//! detection's box before it STOPs, and keeps exploring with those cells blacklisted on a "no".

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::{AgentPose, CameraPitch, Odometry, Stepping};
use ferret_components::episode::{Episode, EpisodeEnded};
use ferret_components::maps::{Frontiers, MapFrame, MappingConfig, SemanticMaps};
use ferret_components::objects::RejectedTargets;
use ferret_components::perception::{Detections, Detector};
use ferret_components::planning::{NavGoal, PlannerConfig, PlannerState};
use ferret_components::scene_library::SceneLibrary;
use ferret_components::sensors::CameraRig;
use ferret_components::strategy::{StrategyRegistry, by_name};
use ferret_components::vlm::VerifyTarget;
use serde::{Deserialize, Serialize};

use crate::kit::frontier_choice::{FrontierChoice, Keep, PlanView, Reach, nearest, spin_goal};
use crate::kit::perception::insert_perception;
use crate::kit::requests::{Asker, Asking};
use crate::kit::target_check::{
    TargetCheck, centre_of, target_box, target_cells, target_check_components, verify_question,
};
use crate::planning::planner_components;
use crate::schedule::{ReasonSet, Step, StepSet, agent_batches};

/// FBE's parameters.
#[derive(Component, Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Fbe {
    /// Detector profile (its paper's detector, docs/METHODS.md §1.8).
    #[serde(deserialize_with = "by_name")]
    pub detector: Detector,
    /// Steps between frontier choices (SemExp's global step).
    #[serde(deserialize_with = "ferret_scenes::limits::steps")]
    pub reselect_every: u32,
    /// Frontiers closer than this (cells) are skipped (docs/METHODS.md §1.4: 0.5 m).
    #[serde(deserialize_with = "ferret_scenes::limits::cells_or_zero")]
    pub min_distance_cells: f32,
    /// Ask the VLM to verify the target before STOP (`fbe_verify`).
    pub verify: bool,
}

impl Default for Fbe {
    fn default() -> Self {
        Fbe {
            detector: Detector::MaskRcnn,
            reselect_every: 25,
            min_distance_cells: 10.0,
            verify: false,
        }
    }
}

/// FBE's state between steps.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct FbeState {
    /// Turns taken at the target without the detector seeing it.
    pub turns_at_target: u32,
    /// The goal handed to the planner is the mapped target (not a frontier).
    pub on_target: bool,
}

/// Registers `fbe`, `fbe_verify` and their systems.
pub struct FbePlugin;

impl Plugin for FbePlugin {
    fn build(&self, app: &mut App) {
        let mut registry = app.world_mut().resource_mut::<StrategyRegistry>();
        registry.register_params::<Fbe>("fbe", |agent, fbe| spawn_fbe(agent, fbe, false));
        registry.register_params::<Fbe>("fbe_verify", |agent, fbe| spawn_fbe(agent, fbe, true));
        app.add_systems(
            Step,
            (
                read_fbe_verdict.in_set(ReasonSet::Read),
                (verify_fbe_target, decide_fbe)
                    .chain()
                    .in_set(StepSet::Decide),
            ),
        );
    }
}

/// Inserts FBE's components; `verify` is the registered name's default for the parameter.
fn spawn_fbe(agent: &mut EntityWorldMut, mut fbe: Fbe, verify: bool) -> Result<(), String> {
    fbe.verify |= verify;
    insert_perception(agent, fbe.detector, None, MappingConfig::default(), false)?;
    let choice = FrontierChoice::new(
        Keep::GoalNearFrontier,
        fbe.reselect_every,
        fbe.min_distance_cells,
    );
    agent.insert((fbe, FbeState::default(), choice, target_check_components()));
    agent.insert(planner_components(PlannerConfig::default()));
    Ok(())
}

/// What `decide_fbe` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct DecideFbeQuery {
    fbe: &'static Fbe,
    state: &'static mut FbeState,
    check: &'static mut TargetCheck,
    rejected: &'static RejectedTargets,
    episode: &'static Episode,
    odometry: &'static Odometry,
    semantic: &'static SemanticMaps,
    frontiers: &'static mut Frontiers,
    choice: &'static mut FrontierChoice,
    goal: &'static mut NavGoal,
    plan: PlanView,
}

/// Sets the planner's goal: the mapped target if any, else the nearest reachable frontier.
pub fn decide_fbe(mut agents: Query<DecideFbeQuery, Stepping>) {
    agents
        .par_iter_mut()
        .batching_strategy(agent_batches())
        .for_each(
            |DecideFbeQueryItem {
                 fbe,
                 mut state,
                 mut check,
                 rejected,
                 episode,
                 odometry,
                 semantic,
                 mut frontiers,
                 mut choice,
                 mut goal,
                 plan,
             }| {
                let (agent, window) = (plan.agent(), plan.window());
                let target = target_cells(
                    semantic,
                    episode.spec.category,
                    &window,
                    &plan.frame.0,
                    &rejected.0,
                );
                if !target.is_empty() {
                    // Verifying agents only STOP once the VLM agreed.
                    goal.set(target, !fbe.verify || check.confirmed);
                    state.on_target = true;
                    return;
                }
                check.confirmed = false;
                state.on_target = false;
                let steps = odometry.steps;
                if !choice.should_choose(&goal, &frontiers, plan.state, steps) {
                    return;
                }
                let candidates = choice.candidates(&mut frontiers, &goal, &plan, Reach::Nearest);
                // Nothing left to explore in reach: spin in place and wait for the map to grow.
                let spin = spin_goal(agent, plan.config);
                choice.commit(&mut goal, steps, nearest(&candidates), || spin);
            },
        );
}

/// Full turns' worth of 30° turns spent looking for the target at the goal before asking
/// without a box.
const TURNS_BEFORE_ASKING: u32 = 12;

/// What `read_fbe_verdict` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct ReadFbeVerdictQuery {
    state: &'static mut FbeState,
    check: &'static mut TargetCheck,
    slot: &'static mut Asking<VerifyTarget>,
    rejected: &'static mut RejectedTargets,
    goal: &'static NavGoal,
    frame: &'static MapFrame,
    odometry: &'static Odometry,
}

/// Books a verification's verdict (Reason, Read): "no" rejects the target cells' centre.
pub fn read_fbe_verdict(mut agents: Query<ReadFbeVerdictQuery, Without<EpisodeEnded>>) {
    for ReadFbeVerdictQueryItem {
        mut state,
        mut check,
        mut slot,
        mut rejected,
        goal,
        frame,
        odometry,
    } in &mut agents
    {
        let centre = || centre_of(&goal.cells, &frame.0);
        if check
            .read(&mut slot, &mut rejected, odometry.steps, centre)
            .is_some()
        {
            state.turns_at_target = 0;
        }
    }
}

/// What `verify_fbe_target` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct VerifyFbeTargetQuery {
    entity: Entity,
    fbe: &'static Fbe,
    state: &'static mut FbeState,
    check: &'static mut TargetCheck,
    slot: &'static mut Asking<VerifyTarget>,
    episode: &'static Episode,
    odometry: &'static Odometry,
    detections: &'static Detections,
    planner: &'static PlannerState,
    camera: (&'static CameraRig, &'static AgentPose, &'static CameraPitch),
}

/// `fbe_verify` (Decide, before `decide_fbe`): at the target (the planner reached it without
/// stopping) asks the VLM to verify it with the current view and the target detection's box;
/// `decide_fbe` lets the agent STOP once it is confirmed.
pub fn verify_fbe_target(
    library: Res<SceneLibrary>,
    mut agents: Query<VerifyFbeTargetQuery, Stepping>,
) {
    for VerifyFbeTargetQueryItem {
        entity,
        fbe,
        mut state,
        mut check,
        mut slot,
        episode,
        odometry,
        detections,
        planner,
        camera,
    } in &mut agents
    {
        if !fbe.verify || slot.is_waiting() || check.answered_at(odometry.steps) {
            continue;
        }
        if !state.on_target || check.confirmed || !planner.at_goal {
            state.turns_at_target = 0;
            continue;
        }
        // The planner turns the agent in place at the goal: ask once the target is in view.
        let seen = target_box(detections, episode.spec.category, f32::MIN);
        state.turns_at_target += 1;
        if seen.is_none() && state.turns_at_target < TURNS_BEFORE_ASKING {
            continue;
        }
        let scene = library.get(episode.spec.scene);
        let question = verify_question(episode, scene, camera, seen);
        let by = Asker::new(entity, episode, odometry.steps);
        check.ask(&mut slot, by, question, None);
    }
}
