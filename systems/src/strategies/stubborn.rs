//! `stubborn`: the Stubborn agent (docs/METHODS.md §2.3; Luo et al. 2022, §5). Semantics-agnostic
//! corner-goal exploration that switches corners only when the goal can no longer be planned
//! to; goal evidence accumulated over frames in 24 × 24-cell blocks; a per-category Naive
//! Bayes on five candidate features decides at the planner's STOP; the collision-avoidance
//! update (two collision layers, visited path, collision aversion, untrap) as switches.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::{Action, AgentPose, NextAction, Odometry, Stepping};
use ferret_components::episode::{Episode, TaskConfig};
use ferret_components::grid::{Cell, GridWindow};
use ferret_components::maps::{FrontierConfig, Frontiers, MappingConfig, SemanticMaps};
use ferret_components::perception::{Detections, Detector};
use ferret_components::planning::{
    CollisionRule, NavGoal, PessimisticCollisionMap, PlannerConfig, PlannerState, VisitedRule,
};
use ferret_components::sensors::{DepthFrame, SemanticFrame, SuiteCamera};
use ferret_components::strategy::{StrategyRegistry, by_name};
use ferret_components::stubborn::{EMBEDDED_STUBBORN_MODEL_PATH, StubbornEvidence, goal_threshold};
use ferret_scenes::geodesic::Until;
use serde::{Deserialize, Serialize};

use crate::kit::frontier_choice::corner_goal;
use crate::kit::perception::detector_model;
use crate::mapping::map_components;
use crate::planning::{
    PlanMaps, PlannerInputs, disk, goal_field, plan_step, planner_components, traversable,
};
use crate::schedule::{MapSet, Step, StepSet, agent_batches};

mod classifier;
mod evidence;
#[cfg(test)]
mod tests;

pub use classifier::StubbornClassifier;
pub use evidence::{
    StubbornIdentifier, StubbornSamples, accumulate_stubborn_evidence, label_stubborn_candidates,
    load_classifier,
};

/// Side of Stubborn's local window (cells; 12 m).
const WINDOW_CELLS: i32 = 240;
/// A candidate's goal is dilated at most this many times (Stubborn: 10).
const MAGNIFY_TIMES: usize = 10;

/// How a candidate is judged at the planner's STOP.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Identification {
    /// Stubborn: accept after step 200, else when the category's Naive Bayes says > 0.5.
    #[default]
    Classifier,
    /// The paper's "Naive" baseline: any candidate above τ is accepted.
    MaxConfidence,
    /// Training: record every candidate's features, then blacklist it and explore on.
    Collect,
}

/// Stubborn's parameters (with the paper's ablation switches).
#[derive(Component, Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Stubborn {
    /// Detector profile (its paper's detector, docs/METHODS.md §1.8).
    #[serde(deserialize_with = "by_name")]
    pub detector: Detector,
    /// How candidates are judged.
    #[serde(deserialize_with = "by_name")]
    pub identification: Identification,
    /// Classifier file; `None` = the embedded `config/models/stubborn_nb.ron`.
    pub model: Option<String>,
    /// ObsSize: pessimistic and optimistic collision layers (off: SemExp's single layer).
    pub obstacle_size: bool,
    /// VisPath: the visited path is traversable while hemmed in (off: never).
    pub visited_path: bool,
    /// ColAver: switch corners when the pessimistic layer fails (off: only when no layer can).
    pub collision_aversion: bool,
    /// BFUntrap: brute-force untrap after 10 blocked forwards.
    pub untrap: bool,
    /// Steps between global decisions (Stubborn's `num_local_steps`, 25).
    #[serde(deserialize_with = "ferret_scenes::limits::steps")]
    pub global_every: u32,
    /// Accept any candidate after this step (Stubborn: 200).
    #[serde(deserialize_with = "ferret_scenes::limits::steps_or_zero")]
    pub accept_after: u32,
    /// Magnify a candidate's goal while the agent is further than this (cells; 100).
    #[serde(deserialize_with = "ferret_scenes::limits::cells_or_zero")]
    pub magnify_beyond_cells: f32,
}

impl Default for Stubborn {
    fn default() -> Self {
        Stubborn {
            detector: Detector::MaskRcnn,
            identification: Identification::Classifier,
            model: None,
            obstacle_size: true,
            visited_path: true,
            collision_aversion: true,
            untrap: true,
            global_every: 25,
            accept_after: 200,
            magnify_beyond_cells: 100.0,
        }
    }
}

impl Stubborn {
    /// The planner settings its switches give.
    pub fn planner_config(&self) -> PlannerConfig {
        PlannerConfig {
            collision: if self.obstacle_size {
                CollisionRule::TwoMaps
            } else {
                CollisionRule::SemExp
            },
            visited: if self.visited_path {
                VisitedRule::WhenHemmedIn
            } else {
                VisitedRule::Never
            },
            untrap_after: if self.untrap { 10 } else { u32::MAX },
            // Stubborn takes its extra forward itself, after judging the candidate.
            forward_before_stop: false,
            ..PlannerConfig::default()
        }
    }
}

/// Stubborn's state between steps.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct StubbornState {
    /// Corner currently pursued (0..4).
    pub corner: usize,
    /// The corner goal could not be planned to: switch at the next global step.
    pub hard_goal: bool,
    /// Step of the last global decision.
    pub global_at: u32,
    /// Blocks of the candidate being approached.
    pub candidate: Vec<(i32, i32)>,
    /// The candidate was accepted: the extra forward is done, STOP next.
    pub stopping: bool,
    /// Candidates judged so far (features and goal cells), drained by training.
    pub judged: Vec<(ferret_components::stubborn::CandidateFeatures, Vec<Cell>)>,
}

/// The load-time check of Stubborn's parameters: a classifier file they name must load (which
/// goal categories it covers is checked per episode).
fn check_stubborn_params(stubborn: &Stubborn) -> Result<(), String> {
    if stubborn.identification == Identification::Classifier {
        load_classifier(stubborn.model.as_deref())?;
    }
    Ok(())
}

/// Registers `stubborn` and its systems.
pub struct StubbornPlugin;

impl Plugin for StubbornPlugin {
    fn build(&self, app: &mut App) {
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register_params_checked::<Stubborn>("stubborn", check_stubborn_params, |agent, stubborn| {
                let detector = detector_model(agent, stubborn.detector);
                let target = agent
                    .get::<Episode>()
                    .ok_or("agent has no episode")?
                    .spec
                    .category;
                if stubborn.identification == Identification::Classifier {
                    let classifier = load_classifier(stubborn.model.as_deref())?;
                    if !classifier.categories().any(|c| c == target) {
                        return Err(format!(
                            "model {}: no classifier for {target:?} (run `ferret train stubborn`)",
                            stubborn
                                .model
                                .as_deref()
                                .unwrap_or(EMBEDDED_STUBBORN_MODEL_PATH)
                        ));
                    }
                    agent.insert(StubbornIdentifier(classifier));
                }
                let rig = agent.world().resource::<SuiteCamera>().0;
                let start = agent
                    .get::<AgentPose>()
                    .ok_or("agent has no pose")?
                    .position;
                let planner = stubborn.planner_config();
                agent.insert((
                    rig,
                    DepthFrame::default(),
                    SemanticFrame::default(),
                    detector,
                    Detections::default(),
                    StubbornEvidence::default(),
                    // No SemExp layers: its own goal layer replaces them, but the projection
                    // still hands over every detected pixel's cell.
                    SemanticMaps::new(&[]),
                ));
                agent.insert(map_components(start, MappingConfig::default()));
                // Stubborn's exploration does not use frontiers.
                agent.remove::<(Frontiers, FrontierConfig)>();
                agent.insert(planner_components(planner));
                if planner.collision == CollisionRule::TwoMaps {
                    agent.insert(PessimisticCollisionMap::default());
                }
                agent.insert((stubborn, StubbornState::default()));
                Ok(())
            });
        app.add_systems(
            Step,
            (
                accumulate_stubborn_evidence.in_set(MapSet::Derive),
                decide_stubborn.in_set(StepSet::Decide),
                label_stubborn_candidates
                    .in_set(StepSet::Measure)
                    .run_if(resource_exists::<StubbornSamples>),
            ),
        );
    }
}

/// What `decide_stubborn` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct DecideStubbornQuery {
    params: &'static Stubborn,
    stubborn: &'static mut StubbornState,
    identifier: Option<&'static StubbornIdentifier>,
    episode: &'static Episode,
    odometry: &'static Odometry,
    evidence: &'static mut StubbornEvidence,
    view: PlannerInputs,
    state: &'static mut PlannerState,
    goal: &'static mut NavGoal,
    next: &'static mut NextAction,
}

/// Chooses the goal (a candidate or a corner), judges candidates at the planner's STOP.
pub fn decide_stubborn(task: Res<TaskConfig>, mut agents: Query<DecideStubbornQuery, Stepping>) {
    let step_limit = task.step_limit;
    agents
        .par_iter_mut()
        .batching_strategy(agent_batches())
        .for_each(
            |DecideStubbornQueryItem {
                 params,
                 mut stubborn,
                 identifier,
                 episode,
                 odometry,
                 mut evidence,
                 view,
                 mut state,
                 mut goal,
                 mut next,
             }| {
                if next.0.is_some() {
                    return;
                }
                if stubborn.stopping {
                    next.0 = Some(Action::Stop);
                    return;
                }
                let target = episode.spec.category;
                let tau = goal_threshold(target);
                let step = odometry.steps;
                let ctx = view.context();
                let (config, pessimistic, maps) = (view.config, view.pessimistic, &ctx.maps);
                let agent = view.frame.0.cell_of(view.pose.position);
                if let Some((_, blocks)) = evidence.best_blocks(tau) {
                    // Stubborn stops at its last steps when it holds a candidate.
                    if step + 4 >= step_limit {
                        next.0 = Some(Action::Stop);
                        return;
                    }
                    if blocks != stubborn.candidate {
                        let cells = evidence.goal_cells(&blocks, tau);
                        let cells = magnify(
                            maps,
                            config,
                            &state,
                            agent,
                            cells,
                            params.magnify_beyond_cells,
                        );
                        goal.set(cells, true);
                        stubborn.candidate = blocks;
                    }
                    let action = plan_step(&ctx, &goal, odometry, &mut state);
                    if action != Action::Stop {
                        next.0 = Some(action);
                        return;
                    }
                    let cells = evidence.goal_cells(&stubborn.candidate, tau);
                    let x = evidence.features(&stubborn.candidate, &cells);
                    let accept = match params.identification {
                        Identification::MaxConfidence => true,
                        Identification::Collect => false,
                        Identification::Classifier => {
                            step > params.accept_after
                                || identifier
                                    .and_then(|id| id.0.accepts(target, &x))
                                    .unwrap_or(false)
                        }
                    };
                    if params.identification == Identification::Collect {
                        stubborn.judged.push((x, cells));
                    }
                    if accept {
                        stubborn.stopping = true;
                    } else {
                        for b in std::mem::take(&mut stubborn.candidate) {
                            if let Some(e) = evidence.blocks.get_mut(&b) {
                                e.blacklisted = true;
                            }
                        }
                        goal.set(Vec::new(), false);
                    }
                    // The extra forward before STOP, or a step away from a rejected candidate.
                    next.0 = Some(Action::MoveForward);
                    return;
                }
                stubborn.candidate.clear();
                // Exploration: the corner goal, switched only when it cannot be planned to.
                let exploring = !goal.cells.is_empty() && !goal.stop_at_goal;
                let failed = if params.collision_aversion && pessimistic.is_some() {
                    state.pessimistic_failed || state.unreachable
                } else {
                    state.unreachable
                };
                if exploring && failed {
                    stubborn.hard_goal = true;
                }
                let due = step >= stubborn.global_at + params.global_every;
                // The window is centred on the agent at each global step, when the corner is reached
                // and when exploration resumes.
                if due || !exploring || state.at_goal {
                    if due {
                        if stubborn.hard_goal {
                            stubborn.corner = (stubborn.corner + 1) % 4;
                            stubborn.hard_goal = false;
                        }
                        stubborn.global_at = step;
                    }
                    goal.set(
                        vec![corner_goal(agent, stubborn.corner, WINDOW_CELLS)],
                        false,
                    );
                    // Only failures to plan to this corner count against it.
                    state.pessimistic_failed = false;
                    state.unreachable = false;
                }
            },
        );
}

/// Dilates a candidate's goal cells by disk(2) while the agent is further than `beyond` cells
/// from them (at most 10 times; Stubborn's goal magnification).
fn magnify(
    maps: &PlanMaps,
    config: &PlannerConfig,
    state: &PlannerState,
    agent: Cell,
    mut cells: Vec<Cell>,
    beyond: f32,
) -> Vec<Cell> {
    let window = GridWindow::centred(agent, config.window_cells);
    let trav = traversable(window, maps, state.field_optimistic, config, agent);
    let stamp = disk(2);
    for _ in 0..MAGNIFY_TIMES {
        let Some(at) = window.index(agent) else { break };
        let until = Until::Past {
            cell: at,
            margin: 0.0,
        };
        let d = goal_field(window, &trav, &cells, config.goal_disk, until)[at];
        if d <= beyond {
            break;
        }
        let mut grown: Vec<Cell> = cells
            .iter()
            .flat_map(|c| {
                stamp
                    .iter()
                    .map(move |&(dr, dc)| Cell::new(c.r + dr, c.c + dc))
            })
            .collect();
        grown.sort_unstable();
        grown.dedup();
        cells = grown;
    }
    cells
}
