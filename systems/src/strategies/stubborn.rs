//! `stubborn`: the Stubborn agent (METHODS.md §2.3; Luo et al. 2022, §5). Semantics-agnostic
//! corner-goal exploration that switches corners only when the goal can no longer be planned
//! to; goal evidence accumulated over frames in 24 × 24-cell blocks; a per-category Naive
//! Bayes on five candidate features decides at the planner's STOP; the collision-avoidance
//! update (two collision layers, visited path, collision aversion, untrap) as switches.

use std::sync::{Arc, Mutex, OnceLock};

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::agent::Stepping;
use ferret_components::agent::{Action, AgentPose, NextAction, Odometry};
use ferret_components::episode::{Episode, TaskConfig};
use ferret_components::grid::{Cell, GridWindow};
use ferret_components::maps::{
    FrontierConfig, Frontiers, MapChanges, MapFrame, MapScratch, MappingConfig, ObstacleMap,
    SemanticMaps, explored_points,
};
use ferret_components::perception::Detections;
use ferret_components::planning::{
    CollisionMap, CollisionRule, NavGoal, PessimisticCollisionMap, PlannerConfig, PlannerState,
    VisitedMap, VisitedRule,
};
use ferret_components::scene_library::SceneLibrary;
use ferret_components::sensors::{DepthFrame, SemanticFrame, SuiteCamera};
use ferret_components::strategy::{StrategyRegistry, parse_params};
use ferret_components::stubborn::{
    BlockEvidence, EMBEDDED_STUBBORN_MODEL, EMBEDDED_STUBBORN_MODEL_PATH, StubbornClassifier,
    StubbornEvidence, StubbornModelFile, StubbornSample, block_of, compatible, goal_threshold,
};
use ferret_scenes::model::polygon_contains;
use serde::Deserialize;

use crate::mapping::{map_components, project_depth};
use crate::planning::{PlanMaps, disk, goal_field, plan_step, planner_components, traversable};
use crate::schedule::{Step, StepSet};
use ferret_scenes::geodesic::Until;

/// How a candidate is judged at the planner's STOP; named in RON as `"classifier"`,
/// `"max_confidence"` or `"collect"` (strategy parameters pass through `ron::Value`, which
/// keeps strings but not enum variant names).
#[derive(Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(try_from = "String")]
pub enum Identification {
    /// Stubborn: accept after step 200, else when the category's Naive Bayes says > 0.5.
    #[default]
    Classifier,
    /// The paper's "Naive" baseline: any candidate above τ is accepted.
    MaxConfidence,
    /// Training: record every candidate's features, then blacklist it and explore on.
    Collect,
}

impl TryFrom<String> for Identification {
    type Error = String;

    fn try_from(name: String) -> Result<Self, String> {
        match name.as_str() {
            "classifier" => Ok(Identification::Classifier),
            "max_confidence" => Ok(Identification::MaxConfidence),
            "collect" => Ok(Identification::Collect),
            other => Err(format!(
                "identification: unknown `{other}` (known: classifier, max_confidence, collect)"
            )),
        }
    }
}

/// Stubborn parameters (with the paper's ablation switches) and state.
#[derive(Component, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Stubborn {
    /// Detector profile (`noisy` or `ground_truth`).
    pub detector: String,
    /// How candidates are judged.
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
    pub global_every: u32,
    /// Accept any candidate after this step (Stubborn: 200).
    pub accept_after: u32,
    /// Magnify a candidate's goal while the agent is further than this (cells; 100).
    pub magnify_beyond_cells: f32,
    /// Corner currently pursued (0..4).
    #[serde(skip)]
    pub corner: usize,
    /// The corner goal could not be planned to: switch at the next global step.
    #[serde(skip)]
    pub hard_goal: bool,
    /// Step of the last global decision.
    #[serde(skip)]
    pub global_at: u32,
    /// Blocks of the candidate being approached.
    #[serde(skip)]
    pub candidate: Vec<(i32, i32)>,
    /// The candidate was accepted: the extra forward is done, STOP next.
    #[serde(skip)]
    pub stopping: bool,
    /// Candidates judged so far (features and goal cells), drained by training.
    #[serde(skip)]
    pub judged: Vec<(ferret_components::stubborn::CandidateFeatures, Vec<Cell>)>,
}

impl Default for Stubborn {
    fn default() -> Self {
        Stubborn {
            detector: "noisy".into(),
            identification: Identification::Classifier,
            model: None,
            obstacle_size: true,
            visited_path: true,
            collision_aversion: true,
            untrap: true,
            global_every: 25,
            accept_after: 200,
            magnify_beyond_cells: 100.0,
            corner: 0,
            hard_goal: false,
            global_at: 0,
            candidate: Vec::new(),
            stopping: false,
            judged: Vec::new(),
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

/// The agent's fitted classifier.
#[derive(Component, Clone, Debug)]
pub struct StubbornIdentifier(pub Arc<StubbornClassifier>);

/// Where training collects labelled candidates; present only while `ferret train stubborn` runs.
#[derive(Resource, Clone, Default)]
pub struct StubbornSamples(pub Arc<Mutex<Vec<StubbornSample>>>);

/// Corner goals as fractions of the 240-cell window, (x, z) (Stubborn: 0.1 / 0.9).
const CORNERS: [(f32, f32); 4] = [(0.1, 0.1), (0.9, 0.1), (0.9, 0.9), (0.1, 0.9)];
/// Side of Stubborn's local window (cells; 12 m).
const WINDOW_CELLS: i32 = 240;
/// A candidate's goal is dilated at most this many times (Stubborn: 10).
const MAGNIFY_TIMES: usize = 10;
/// A candidate is a true target when this share of its goal cells lies on one (METHODS §2.3).
const LABEL_OVERLAP: f32 = 0.6;
/// Ground-truth footprints are grown by this much before the overlap test, for the 5 cm
/// discretisation of projected points (m; our choice).
const LABEL_MARGIN_M: f32 = 0.1;

/// Registers `stubborn` and its systems.
pub struct StubbornPlugin;

impl Plugin for StubbornPlugin {
    fn build(&self, app: &mut App) {
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register("stubborn", |agent, params| {
                let stubborn = parse_params::<Stubborn>(params)?;
                let detector = super::detector(&stubborn.detector)?;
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
                agent.insert(stubborn);
                Ok(())
            });
        app.add_systems(
            Step,
            (
                accumulate_stubborn_evidence
                    .in_set(StepSet::Map)
                    .after(project_depth),
                decide_stubborn.in_set(StepSet::Decide),
                label_stubborn_candidates
                    .in_set(StepSet::Measure)
                    .run_if(resource_exists::<StubbornSamples>),
            ),
        );
    }
}

/// The classifier of a model file, or of the embedded one (fitted once per process).
pub fn load_classifier(path: Option<&str>) -> Result<Arc<StubbornClassifier>, String> {
    static EMBEDDED: OnceLock<Result<Arc<StubbornClassifier>, String>> = OnceLock::new();
    let fit = |name: &str, text: &str| {
        let file: StubbornModelFile =
            ferret_scenes::io::parse_ron(text, std::path::Path::new(name))
                .map_err(|e| e.to_string())?;
        StubbornClassifier::fit(&file)
            .map(Arc::new)
            .map_err(|e| format!("{name}: {e}"))
    };
    match path {
        None => EMBEDDED
            .get_or_init(|| fit(EMBEDDED_STUBBORN_MODEL_PATH, EMBEDDED_STUBBORN_MODEL))
            .clone(),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("model {p}: {e}"))?;
            fit(p, &text)
        }
    }
}

/// Accumulates this frame's goal and conflict evidence (METHODS.md §2.3 channels and blocks).
pub fn accumulate_stubborn_evidence(
    mut agents: Query<(&Episode, &Detections, &MapScratch, &mut StubbornEvidence), Stepping>,
) {
    agents
        .par_iter_mut()
        .for_each(|(episode, detections, scratch, mut evidence)| {
            let target = episode.spec.category;
            let frame_max = detections
                .list
                .iter()
                .filter(|d| d.category == target)
                .map(|d| d.confidence)
                .fold(0.0f32, f32::max);
            // goal: target pixels within 0.05 of the frame's best and at least 0.7.
            let goal_floor = (frame_max - 0.05).max(0.7);
            let is_goal = |k: usize| {
                let d = &detections.list[k];
                d.category == target && d.confidence >= goal_floor
            };
            // conflict: confident pixels of categories that cannot share a target's cells.
            let is_conflict = |k: usize| {
                let d = &detections.list[k];
                d.confidence >= 0.9 && !compatible(target, d.category)
            };
            let conflict_max = (0..detections.list.len())
                .filter(|&k| is_conflict(k))
                .map(|k| detections.list[k].confidence)
                .fold(0.0f32, f32::max);
            let evidence = &mut *evidence;
            evidence.frame_blocks.clear();
            for &(label, cell) in &scratch.detected {
                let k = label as usize - 1;
                if is_goal(k) {
                    if frame_max > evidence.goal.get(cell) {
                        evidence.goal.set(cell, frame_max);
                    }
                    evidence
                        .frame_blocks
                        .push((block_of(cell), detections.list[k].confidence));
                }
                if is_conflict(k) && conflict_max > evidence.conflict.get(cell) {
                    evidence.conflict.set(cell, conflict_max);
                }
            }
            // Blocks observed this frame: those with explored-band points. Neighbouring samples
            // mostly share a block, so a run of one block is pushed once.
            let mut last = None;
            for &(cell, points) in &scratch.counts {
                let block = block_of(cell);
                if explored_points(points) > 0 && last != Some(block) {
                    evidence.frame_blocks.push((block, 0.0));
                    last = Some(block);
                }
            }
            evidence
                .frame_blocks
                .sort_unstable_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)));
            let StubbornEvidence {
                blocks,
                frame_blocks,
                ..
            } = evidence;
            for run in frame_blocks.chunk_by(|a, b| a.0 == b.0) {
                // Sorted with the highest confidence first within a block.
                let (block, best) = run[0];
                let e = blocks.entry(block).or_insert_with(BlockEvidence::default);
                e.views += 1;
                if best > 0.0 {
                    e.cumulative += best;
                    e.max_confidence = e.max_confidence.max(frame_max);
                }
            }
        });
}

/// The corner goal cell for corner `k` of a window centred on `centre`.
fn corner_cell(centre: Cell, k: usize) -> Cell {
    let (fx, fz) = CORNERS[k % 4];
    let offset = |f: f32| (f * WINDOW_CELLS as f32).round() as i32 - WINDOW_CELLS / 2;
    Cell::new(centre.r + offset(fz), centre.c + offset(fx))
}

/// Chooses the goal (a candidate or a corner), judges candidates at the planner's STOP.
#[allow(clippy::type_complexity)]
pub fn decide_stubborn(
    task: Res<TaskConfig>,
    mut agents: Query<
        (
            (&mut Stubborn, Option<&StubbornIdentifier>, &Episode),
            (&MapFrame, &AgentPose, &Odometry),
            &mut StubbornEvidence,
            (
                &ObstacleMap,
                &CollisionMap,
                Option<&PessimisticCollisionMap>,
                &VisitedMap,
                &MapChanges,
            ),
            (
                &PlannerConfig,
                &mut PlannerState,
                &mut NavGoal,
                &mut NextAction,
            ),
        ),
        Stepping,
    >,
) {
    let step_limit = task.step_limit;
    agents.par_iter_mut().for_each(
        |(
            (mut stubborn, identifier, episode),
            (frame, pose, odometry),
            mut evidence,
            (obstacle, collision, pessimistic, visited, changes),
            (config, mut state, mut goal, mut next),
        )| {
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
            let maps = PlanMaps::of(obstacle, collision, pessimistic, visited);
            let agent = frame.0.cell_of(pose.position);
            if let Some((_, blocks)) = evidence.best_blocks(tau) {
                // Stubborn stops at its last steps when it holds a candidate.
                if step + 4 >= step_limit {
                    next.0 = Some(Action::Stop);
                    return;
                }
                if blocks != stubborn.candidate {
                    let cells = evidence.goal_cells(&blocks, tau);
                    let cells = magnify(
                        &maps,
                        config,
                        &state,
                        agent,
                        cells,
                        stubborn.magnify_beyond_cells,
                    );
                    goal.set(cells, true);
                    stubborn.candidate = blocks;
                }
                let action = plan_step(
                    &frame.0, pose, &maps, changes, config, &goal, odometry, &mut state,
                );
                if action != Action::Stop {
                    next.0 = Some(action);
                    return;
                }
                let cells = evidence.goal_cells(&stubborn.candidate, tau);
                let x = evidence.features(&stubborn.candidate, &cells);
                let accept = match stubborn.identification {
                    Identification::MaxConfidence => true,
                    Identification::Collect => false,
                    Identification::Classifier => {
                        step > stubborn.accept_after
                            || identifier
                                .and_then(|id| id.0.accepts(target, &x))
                                .unwrap_or(false)
                    }
                };
                if stubborn.identification == Identification::Collect {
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
            let failed = if stubborn.collision_aversion && pessimistic.is_some() {
                state.pessimistic_failed || state.unreachable
            } else {
                state.unreachable
            };
            if exploring && failed {
                stubborn.hard_goal = true;
            }
            let due = step >= stubborn.global_at + stubborn.global_every;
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
                goal.set(vec![corner_cell(agent, stubborn.corner)], false);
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

/// Labels the candidates judged this step against the ground truth (training only): true when
/// more than 60 % of the goal cells lie on a target instance's footprint.
pub fn label_stubborn_candidates(
    library: Res<SceneLibrary>,
    samples: Res<StubbornSamples>,
    mut agents: Query<(&Episode, &MapFrame, &mut Stubborn)>,
) {
    let mut out = Vec::new();
    for (episode, frame, mut stubborn) in &mut agents {
        if stubborn.judged.is_empty() {
            continue;
        }
        let scene = &library.get(episode.spec.scene).scene;
        let footprints: Vec<[glam::Vec2; 4]> = scene
            .objects
            .iter()
            .filter(|o| o.category == episode.spec.category)
            .map(|o| {
                let mut b = o.bounds;
                b.half_extents += glam::Vec3::splat(LABEL_MARGIN_M);
                b.footprint()
            })
            .collect();
        for (features, cells) in stubborn.judged.drain(..) {
            let on = cells
                .iter()
                .filter(|&&c| {
                    let p = frame.0.centre_xz(c);
                    footprints.iter().any(|f| polygon_contains(f, p))
                })
                .count();
            out.push(StubbornSample {
                category: episode.spec.category,
                features,
                label: on as f32 > LABEL_OVERLAP * cells.len() as f32,
                episode: episode.spec.key.id(),
            });
        }
    }
    if !out.is_empty() {
        samples.0.lock().expect("sample log").extend(out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferret_components::episode::{EpisodeKey, EpisodeSpec};
    use ferret_components::grid::GridFrame;
    use ferret_components::scene_library::SceneHandle;
    use ferret_components::stubborn::{CandidateFeatures, block_window};
    use ferret_scenes::Category;
    use glam::Vec3;

    /// A classifier that calls a rarely seen, conflicted candidate false and a well-seen,
    /// clean one true.
    fn classifier() -> Arc<StubbornClassifier> {
        let sample = |label: bool| StubbornSample {
            category: Category::Bed,
            features: CandidateFeatures(if label {
                [9.0, 10.0, 0.9, 0.95, 0.0]
            } else {
                [0.9, 1.0, 0.9, 0.9, 0.95]
            }),
            label,
            episode: String::new(),
        };
        let file = StubbornModelFile {
            trained_on: "test".into(),
            alpha: 1.0,
            samples: vec![sample(true), sample(false), sample(true), sample(false)],
        };
        Arc::new(StubbornClassifier::fit(&file).unwrap())
    }

    /// Plants a candidate: goal cells around `at` with this evidence (and conflict).
    fn plant(
        evidence: &mut StubbornEvidence,
        at: Cell,
        views: u32,
        cumulative: f32,
        conflict: f32,
    ) {
        for dr in -1..=1 {
            for dc in -1..=1 {
                let c = Cell::new(at.r + dr, at.c + dc);
                evidence.goal.set(c, 0.9);
                if conflict > 0.0 {
                    evidence.conflict.set(c, conflict);
                }
            }
        }
        evidence.blocks.insert(
            block_of(at),
            BlockEvidence {
                views,
                cumulative,
                max_confidence: 0.9,
                blacklisted: false,
            },
        );
    }

    #[test]
    fn a_planted_false_candidate_is_rejected_and_a_true_one_accepted() {
        bevy_tasks::ComputeTaskPool::get_or_init(bevy_tasks::TaskPool::default);
        let mut world = World::new();
        world.insert_resource(TaskConfig::default());
        let mut schedule = Schedule::default();
        schedule.add_systems(decide_stubborn);
        let frame = GridFrame::centred_on(Vec3::ZERO, 480);
        let at = frame.cell_of(Vec3::ZERO);
        let stubborn = Stubborn::default();
        let mut evidence = StubbornEvidence::default();
        // The false candidate under the agent: seen once, with a confident conflicting label.
        plant(&mut evidence, at, 1, 0.9, 0.95);
        let spec = EpisodeSpec {
            key: EpisodeKey {
                scene_id: "test".into(),
                index: 0,
            },
            scene: SceneHandle(0),
            category: Category::Bed,
            start_position: Vec3::ZERO,
            start_yaw: 0.0,
            info_geodesic_m: 1.0,
        };
        let agent = world
            .spawn((
                (
                    planner_components(stubborn.planner_config()),
                    PessimisticCollisionMap::default(),
                    stubborn,
                    StubbornIdentifier(classifier()),
                    evidence,
                ),
                (
                    Episode {
                        spec,
                        strategy: "stubborn".into(),
                        strategy_label: "stubborn".into(),
                        seed: 0,
                        d0_m: 1.0,
                    },
                    MapFrame(frame),
                    AgentPose {
                        position: Vec3::ZERO,
                        yaw: 0.0,
                    },
                    Odometry {
                        steps: 10,
                        ..Odometry::default()
                    },
                    ObstacleMap::default(),
                    MapChanges::default(),
                    NextAction(None),
                ),
            ))
            .id();
        schedule.run(&mut world);
        let e = world.get::<StubbornEvidence>(agent).unwrap();
        assert!(
            e.blocks[&block_of(at)].blacklisted,
            "the false candidate is blacklisted"
        );
        assert_eq!(
            world.get::<NextAction>(agent).unwrap().0,
            Some(Action::MoveForward)
        );
        assert!(!world.get::<Stubborn>(agent).unwrap().stopping);
        // The next decision explores: a corner goal, not a stop goal.
        world.get_mut::<NextAction>(agent).unwrap().0 = None;
        schedule.run(&mut world);
        assert!(!world.get::<NavGoal>(agent).unwrap().stop_at_goal);
        // A true candidate in the next block: seen often, no conflict. Accept → forward, STOP.
        let next = Cell::new(block_window(block_of(at)).r0 + 30, at.c);
        world.entity_mut(agent).insert(AgentPose {
            position: Vec3::new(frame.centre_xz(next).x, 0.0, frame.centre_xz(next).y),
            yaw: 0.0,
        });
        plant(
            &mut world.get_mut::<StubbornEvidence>(agent).unwrap(),
            next,
            12,
            10.0,
            0.0,
        );
        world.get_mut::<NextAction>(agent).unwrap().0 = None;
        schedule.run(&mut world);
        assert!(world.get::<Stubborn>(agent).unwrap().stopping, "accepted");
        assert_eq!(
            world.get::<NextAction>(agent).unwrap().0,
            Some(Action::MoveForward)
        );
        world.get_mut::<NextAction>(agent).unwrap().0 = None;
        schedule.run(&mut world);
        assert_eq!(
            world.get::<NextAction>(agent).unwrap().0,
            Some(Action::Stop)
        );
    }
}
