//! `hule_nav`: HuLE-Nav (METHODS.md §2.6) on the L3MVN base. A multi-dimensional semantic
//! value map scores every frontier waypoint p: the object value S_o (eqs. 1–2, relevance of the
//! mapped object instances radiated over r = 30 cells), the direction value S_d (eq. 3, the
//! VLM's scores of six-view circular scans projected over what each view saw, averaged where
//! they overlap) and the trajectory value S_t (eqs. 4–5, λ = 10); the long-term goal is the
//! argmax of eq. 7. Scans run at the start and at observation points (eq. 6); a stuck agent
//! asks the VLM for a 10-action escape plan; a detected target is verified before STOP.

use std::collections::{BTreeMap, VecDeque};

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::agent::{
    Action, AgentPose, CameraPitch, NextAction, Odometry, Stepping, Trajectory,
};
use ferret_components::episode::{Episode, EpisodeEnded};
use ferret_components::grid::{Cell, GridWindow, TiledGrid};
use ferret_components::maps::{
    Frontiers, MapFrame, MappingConfig, ObstacleMap, SemanticMaps, ValueLayers,
};
use ferret_components::objects::RejectedTargets;
use ferret_components::perception::Detections;
use ferret_components::planning::{CollisionMap, NavGoal, PlannerConfig, PlannerState, VisitedMap};
use ferret_components::scene_library::SceneLibrary;
use ferret_components::sensors::{CameraRig, DepthFrame};
use ferret_components::strategy::{StrategyRegistry, parse_params};
use ferret_components::vlm::{VlmAnswer, VlmQuery, VlmReply, VlmRequest, VlmView};
use ferret_scenes::Category;
use ferret_scenes::geodesic::Until;
use glam::Vec2;
use serde::Deserialize;

use super::l3mvn::MAP_CATEGORIES;
use crate::mapping::view_cone_cells;
use crate::planning::{PlanMaps, goal_field, line_cells, planner_components, traversable};
use crate::schedule::{Step, StepSet};
use crate::vlm::views::capture_view;

/// Views in a circular scan, 60° apart (HuLE-Nav §3.2).
const SCAN_VIEWS: usize = 6;
/// Objects are components of a semantic layer with at least this many cells (§2.6, our choice).
const OBJECT_MIN_CELLS: usize = 5;
/// S_d at a waypoint no scan covered: the mean of scanned cells within this radius (cells).
const DIRECTION_NEAR_CELLS: i32 = 5;
/// Eq. 6: frontier centroids farther than this do not make an observation point (cells).
const SIGHT_CELLS: i32 = 100;
/// Observation points lie at least this far from every earlier one (cells; 2 m, our choice).
const OBSERVATION_SPACING_CELLS: i32 = 40;
/// Steps between scans at the least (our choice).
const SCAN_SPACING_STEPS: u32 = 25;
/// Escape trigger: net displacement over the last 20 steps below this (m, our choice).
const STUCK_DISPLACEMENT_M: f32 = 0.5;
/// Steps over which the displacement is measured.
const STUCK_WINDOW_STEPS: usize = 20;
/// Steps after an escape request before another (our choice).
const ESCAPE_COOLDOWN_STEPS: u32 = 20;
/// Actions and collision flags the escape request carries.
const ESCAPE_HISTORY: usize = 10;

/// HuLE-Nav parameters (the switches are the ablations) and state.
#[derive(Component, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct HuleNav {
    /// Detector profile (`noisy` or `ground_truth`).
    pub detector: String,
    /// Steps between long-term-goal choices.
    pub reselect_every: u32,
    /// Eq. 7 weight of the trajectory value (α = 0.5).
    pub alpha: f32,
    /// Eq. 7 weight of the object value (β = 0.3).
    pub beta: f32,
    /// Eq. 7 weight of the distance penalty (γ = 0.1).
    pub gamma: f32,
    /// Radius of object and trajectory influence, eqs. 1, 4, 5 (cells; r = 30).
    pub radius_cells: f32,
    /// Trajectory saturation, eq. 5 (λ = 10).
    pub lambda: f32,
    /// Escape when the long-term goal has not changed for this many steps (our choice: 40).
    pub escape_after: u32,
    /// Use the object value S_o.
    pub object_map: bool,
    /// Use the trajectory value S_t.
    pub trajectory_map: bool,
    /// Use the direction value S_d (and ask the scans' direction scores).
    pub direction_map: bool,
    /// Use the distance term −γ·d_norm.
    pub distance_term: bool,
    /// Ask the VLM for an escape plan when stuck.
    pub escape: bool,
    /// Verify a detected target before STOP.
    pub verify: bool,
    /// The conversation with the VLM and the exploration loop's state.
    #[serde(skip)]
    pub state: HuleState,
}

impl Default for HuleNav {
    fn default() -> Self {
        HuleNav {
            detector: "noisy".into(),
            reselect_every: 25,
            alpha: 0.5,
            beta: 0.3,
            gamma: 0.1,
            radius_cells: 30.0,
            lambda: 10.0,
            escape_after: 40,
            object_map: true,
            trajectory_map: true,
            direction_map: true,
            distance_term: true,
            escape: true,
            verify: true,
            state: HuleState::default(),
        }
    }
}

/// A circular scan under way: the views captured so far and the map cells each one saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scan {
    /// Turns taken so far (two between captures).
    pub turns: u32,
    /// Captured views, in scan order.
    pub views: Vec<VlmView>,
    /// The cells each view saw.
    pub cells: Vec<Vec<Cell>>,
}

/// HuLE-Nav's state between steps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HuleState {
    /// Whether the start (relevance question, first scan) happened.
    pub started: bool,
    /// R(k) for every map category vs the target, once answered (empty if the call failed).
    pub relevance: BTreeMap<Category, f32>,
    /// The relevance request in flight.
    pub relevance_asking: Option<Entity>,
    /// The scan under way.
    pub scan: Option<Scan>,
    /// The direction request in flight, with the cells each view saw.
    pub scan_asking: Option<(Entity, Vec<Vec<Cell>>)>,
    /// Step of the last scan's start.
    pub last_scan_step: u32,
    /// Where the scans were taken.
    pub observation_points: Vec<Cell>,
    /// A scan's answer came in: choose the long-term goal now.
    pub choose_now: bool,
    /// The long-term goal L and the step it was last changed.
    pub goal: Option<(Cell, u32)>,
    /// Step of the last choice.
    pub chosen_at: u32,
    /// The last actions and whether each collided, oldest first.
    pub recent: VecDeque<(Action, bool)>,
    /// The escape request in flight.
    pub escape_asking: Option<Entity>,
    /// Escape actions still to run, in order.
    pub escape_plan: VecDeque<Action>,
    /// No escape request before this step.
    pub escape_ready_at: u32,
    /// The verification in flight and the candidate's centre (world x, z).
    pub verify_asking: Option<(Entity, Vec2)>,
    /// The VLM confirmed the mapped target (or could not answer).
    pub confirmed: bool,
}

/// Registers `hule_nav` and its systems.
pub struct HuleNavPlugin;

impl Plugin for HuleNavPlugin {
    fn build(&self, app: &mut App) {
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register("hule_nav", |agent, params| {
                let hule = parse_params::<HuleNav>(params)?;
                let detector = hule.detector.clone();
                agent.insert((hule, ValueLayers::default(), RejectedTargets::default()));
                super::insert_perception(
                    agent,
                    &detector,
                    Some(&MAP_CATEGORIES),
                    MappingConfig::default(),
                    false,
                )?;
                agent.insert(planner_components(PlannerConfig::default()));
                Ok(())
            });
        app.add_systems(
            Step,
            (read_hule_replies, ask_hule_queries, decide_hule_nav)
                .chain()
                .in_set(StepSet::Decide),
        );
    }
}

/// Eq. 1–2: the object value at `p`: R(k_o)·(1 − d/r) of the object whose term is largest in
/// magnitude, d the distance (cells) from `p` to its nearest cell; 0 with no object within r.
pub fn object_value(objects: &[(f32, Vec<Cell>)], p: Cell, r: f32) -> f32 {
    let mut best = 0.0f32;
    for (relevance, cells) in objects {
        let d2 = cells
            .iter()
            .map(|c| {
                let (dr, dc) = ((c.r - p.r) as f32, (c.c - p.c) as f32);
                dr * dr + dc * dc
            })
            .fold(f32::INFINITY, f32::min);
        let d = d2.sqrt();
        if d <= r {
            let s = relevance * (1.0 - d / r);
            if s.abs() > best.abs() {
                best = s;
            }
        }
    }
    best
}

/// Eqs. 4–5: the trajectory value at `p`: −(1 − d_t/r)·n/(λ + n) where d_t is the distance
/// (cells) to the nearest visited cell and n counts the steps that ended within r.
pub fn trajectory_value(trajectory: &[Cell], p: Cell, r: f32, lambda: f32) -> f32 {
    let mut d_min = f32::INFINITY;
    let mut n = 0u32;
    for t in trajectory {
        let (dr, dc) = ((t.r - p.r) as f32, (t.c - p.c) as f32);
        let d = (dr * dr + dc * dc).sqrt();
        d_min = d_min.min(d);
        if d <= r {
            n += 1;
        }
    }
    if d_min > r {
        return 0.0;
    }
    -(1.0 - d_min / r) * (n as f32 / (lambda + n as f32))
}

/// Eq. 3 read at `p`: the averaged direction score there, else the mean over scanned cells
/// within 5 cells, else 0. `layers.value` holds the mean, `layers.confidence` the count.
pub fn direction_value(layers: &ValueLayers, p: Cell) -> f32 {
    if layers.confidence.get(p) > 0.0 {
        return layers.value.get(p);
    }
    let k = DIRECTION_NEAR_CELLS;
    let (mut sum, mut n) = (0.0, 0);
    for dr in -k..=k {
        for dc in -k..=k {
            let c = Cell::new(p.r + dr, p.c + dc);
            if dr * dr + dc * dc <= k * k && layers.confidence.get(c) > 0.0 {
                sum += layers.value.get(c);
                n += 1;
            }
        }
    }
    if n == 0 { 0.0 } else { sum / n as f32 }
}

/// Adds a view's direction score to the cells it saw; a cell seen by several views (of one
/// scan or several) holds their mean (eq. 3).
pub fn add_direction_score(layers: &mut ValueLayers, cells: &[Cell], score: f32) {
    for &c in cells {
        let (mean, n) = (layers.value.get(c), layers.confidence.get(c));
        layers.value.set(c, (mean * n + score) / (n + 1.0));
        layers.confidence.set(c, n + 1.0);
    }
}

/// The value terms of one frontier waypoint.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HuleTerms {
    /// S_d(p).
    pub direction: f32,
    /// S_t(p).
    pub trajectory: f32,
    /// S_o(p).
    pub object: f32,
    /// FMM distance over the largest candidate's, in [0, 1].
    pub distance: f32,
}

impl HuleNav {
    /// Eq. 7 with the switched-off terms dropped: S_d + α·S_t + β·S_o − γ·d_norm.
    pub fn score(&self, t: &HuleTerms) -> f32 {
        let on = |b: bool| if b { 1.0 } else { 0.0 };
        on(self.direction_map) * t.direction
            + on(self.trajectory_map) * self.alpha * t.trajectory
            + on(self.object_map) * self.beta * t.object
            - on(self.distance_term) * self.gamma * t.distance
    }
}

/// The long-term goal by eq. 7 among `(waypoint, terms)`; ties go to the lower cell.
pub fn choose_long_term_goal(hule: &HuleNav, candidates: &[(Cell, HuleTerms)]) -> Option<Cell> {
    candidates
        .iter()
        .map(|(w, t)| (*w, hule.score(t)))
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
        .map(|(w, _)| w)
}

/// Whether no obstacle cell lies on the Bresenham line from `a` to `b` (eq. 6).
fn clear_line(obstacle: &TiledGrid<bool>, a: Cell, b: Cell) -> bool {
    line_cells(a, b).all(|c| !obstacle.get(c))
}

/// Eq. 6 with its spacing rules: the agent's cell is an observation point when it is 2 m from
/// every earlier one and it sees (an obstacle-free line, ≤ 100 cells) the centroid of a
/// frontier that no earlier observation point sees.
pub fn is_observation_point(
    agent: Cell,
    earlier: &[Cell],
    centroids: &[Cell],
    obstacle: &TiledGrid<bool>,
) -> bool {
    let within = |a: Cell, b: Cell, k: i32| a.distance_sq(b) <= k * k;
    if earlier
        .iter()
        .any(|&o| within(o, agent, OBSERVATION_SPACING_CELLS - 1))
    {
        return false;
    }
    let sees = |from: Cell, c: Cell| within(from, c, SIGHT_CELLS) && clear_line(obstacle, from, c);
    centroids
        .iter()
        .any(|&c| sees(agent, c) && earlier.iter().all(|&o| !sees(o, c)))
}

/// Books HuLE-Nav's VLM answers: the relevance table, a scan's direction scores (projected
/// into the direction map), an escape plan, a verification (Decide, first).
#[allow(clippy::type_complexity)]
pub fn read_hule_replies(
    mut commands: Commands,
    replies: Query<&VlmReply>,
    mut agents: Query<
        (&mut HuleNav, &mut ValueLayers, &mut RejectedTargets),
        Without<EpisodeEnded>,
    >,
) {
    for (mut hule, mut layers, mut rejected) in &mut agents {
        let s = &mut hule.state;
        let mut take = |asking: Option<Entity>| super::take_reply(&mut commands, &replies, asking);
        if let Some(answer) = take(s.relevance_asking) {
            s.relevance_asking = None;
            if let Some(VlmAnswer::Relevance(r)) = answer {
                s.relevance = r;
            }
        }
        if let Some(answer) = take(s.scan_asking.as_ref().map(|(e, _)| *e)) {
            let (_, cells) = s.scan_asking.take().expect("asked");
            // A failed call leaves the map as it was: the direction is unknown, not zero.
            if let Some(VlmAnswer::Directions(probs)) = answer
                && probs.len() == cells.len()
            {
                for (view_cells, p) in cells.iter().zip(probs) {
                    add_direction_score(&mut layers, view_cells, p);
                }
            }
            s.choose_now = true;
        }
        if let Some(answer) = take(s.escape_asking) {
            s.escape_asking = None;
            // An unusable plan leaves the planner's brute-force untrap to it (§1.7).
            if let Some(VlmAnswer::Escape(actions)) = answer {
                s.escape_plan = actions.into_iter().collect();
            }
        }
        if let Some(answer) = take(s.verify_asking.map(|(e, _)| e)) {
            let (_, centre) = s.verify_asking.take().expect("asked");
            match answer {
                Some(VlmAnswer::Verify { yes: false, .. }) => {
                    rejected.0.push(centre);
                    s.confirmed = false;
                }
                // "yes", or no usable answer: trust the detector.
                _ => s.confirmed = true,
            }
        }
    }
}

/// Asks what HuLE-Nav asks and runs its open-loop actions: the relevance table and a scan at
/// the start, a scan at each observation point (capturing a view every two left turns), the
/// escape plan when stuck, the verification of a newly mapped target.
#[allow(clippy::type_complexity)]
pub fn ask_hule_queries(
    mut commands: Commands,
    library: Res<SceneLibrary>,
    mut agents: Query<
        (
            Entity,
            &mut HuleNav,
            &Episode,
            (&CameraRig, &CameraPitch, &AgentPose, &Odometry, &DepthFrame),
            &Trajectory,
            (&MapFrame, &MappingConfig, &ObstacleMap, &Frontiers),
            (&SemanticMaps, &Detections, &RejectedTargets, &PlannerConfig),
            &mut NextAction,
        ),
        Stepping,
    >,
) {
    for (
        entity,
        mut hule,
        episode,
        (rig, pitch, pose, odometry, depth),
        trajectory,
        (frame, mapping, obstacle, frontiers),
        (semantic, detections, rejected, config),
        mut next,
    ) in &mut agents
    {
        let target = episode.spec.category;
        let scene = library.get(episode.spec.scene);
        let ask = |commands: &mut Commands, query: VlmQuery| {
            commands
                .spawn(VlmRequest::new(entity, episode, odometry.steps, query))
                .id()
        };
        let agent = frame.0.cell_of(pose.position);
        let (verify, escape, direction_map, escape_after) = (
            hule.verify,
            hule.escape,
            hule.direction_map,
            hule.escape_after,
        );
        let s = &mut hule.state;
        if let Some(a) = odometry.last_action {
            s.recent.push_back((a, odometry.collided));
            if s.recent.len() > ESCAPE_HISTORY {
                s.recent.pop_front();
            }
        }
        if !s.started {
            s.started = true;
            s.relevance_asking = Some(ask(
                &mut commands,
                VlmQuery::ObjectRelevance {
                    target,
                    categories: MAP_CATEGORIES.to_vec(),
                },
            ));
            s.scan = Some(Scan::default());
            s.last_scan_step = odometry.steps;
            s.observation_points.push(agent);
        }
        // A newly mapped target (away from rejected ones) is verified before anything else.
        let window = GridWindow::centred(agent, config.window_cells);
        let candidate = super::target_cells(semantic, target, &window, &frame.0, &rejected.0);
        if candidate.is_empty() {
            s.confirmed = false;
        } else if verify && !s.confirmed && s.verify_asking.is_none() {
            let seen = detections
                .list
                .iter()
                .filter(|d| d.category == target)
                .max_by_key(|d| d.pixels);
            let centre = candidate
                .iter()
                .map(|&c| frame.0.centre_xz(c))
                .sum::<Vec2>()
                / candidate.len() as f32;
            let request = ask(
                &mut commands,
                VlmQuery::VerifyTarget {
                    target,
                    view: capture_view(scene, rig, pose, pitch.0),
                    region: seen.map(|d| d.bbox),
                },
            );
            s.verify_asking = Some((request, centre));
            continue;
        }
        if !candidate.is_empty() {
            // Going for the target: no scans, no escapes.
            s.scan = None;
            s.escape_plan.clear();
            continue;
        }
        if let Some(a) = s.escape_plan.pop_front() {
            next.0 = Some(a);
            continue;
        }
        if s.scan.is_none()
            && s.scan_asking.is_none()
            && odometry.steps >= s.last_scan_step + SCAN_SPACING_STEPS
        {
            let centroids: Vec<Cell> = frontiers
                .clusters
                .iter()
                .map(|f| {
                    frame
                        .0
                        .cell_of(glam::Vec3::new(f.centroid.x, 0.0, f.centroid.y))
                })
                .collect();
            if is_observation_point(agent, &s.observation_points, &centroids, &obstacle.0) {
                s.scan = Some(Scan::default());
                s.last_scan_step = odometry.steps;
                s.observation_points.push(agent);
            }
        }
        if let Some(mut scan) = s.scan.take() {
            if scan.turns % 2 == 0 {
                scan.cells.push(view_cone_cells(
                    rig,
                    &depth.0,
                    pose,
                    mapping,
                    &frame.0,
                    &obstacle.0,
                ));
                if direction_map {
                    scan.views.push(capture_view(scene, rig, pose, pitch.0));
                }
            }
            if scan.cells.len() == SCAN_VIEWS {
                if direction_map {
                    let request = ask(
                        &mut commands,
                        VlmQuery::DirectionScores {
                            target,
                            views: std::mem::take(&mut scan.views),
                        },
                    );
                    s.scan_asking = Some((request, scan.cells));
                } else {
                    s.choose_now = true;
                }
            } else {
                scan.turns += 1;
                next.0 = Some(Action::TurnLeft);
                s.scan = Some(scan);
            }
            continue;
        }
        // Stuck: the goal has not changed for long and the agent has barely moved.
        let path = &trajectory.0;
        let moved = if path.len() > STUCK_WINDOW_STEPS {
            let (a, b) = (
                path[path.len() - 1 - STUCK_WINDOW_STEPS],
                path[path.len() - 1],
            );
            Vec2::new(a.x, a.z).distance(Vec2::new(b.x, b.z))
        } else {
            f32::INFINITY
        };
        if escape
            && s.escape_asking.is_none()
            && odometry.steps >= s.escape_ready_at
            && s.goal
                .is_some_and(|(_, since)| odometry.steps >= since + escape_after)
            && moved < STUCK_DISPLACEMENT_M
        {
            let request = ask(
                &mut commands,
                VlmQuery::EscapePlan {
                    target,
                    view: capture_view(scene, rig, pose, pitch.0),
                    recent: s.recent.iter().copied().collect(),
                },
            );
            s.escape_asking = Some(request);
            s.escape_ready_at = odometry.steps + ESCAPE_COOLDOWN_STEPS;
        }
    }
}

/// The verified target's largest component, else the long-term goal by eq. 7, re-chosen after
/// a scan, every 25 steps, on arrival, when unreachable or when its frontier vanished (Decide).
#[allow(clippy::type_complexity)]
pub fn decide_hule_nav(
    mut agents: Query<
        (
            &mut HuleNav,
            &Episode,
            (&MapFrame, &AgentPose, &Odometry, &Trajectory),
            (
                &SemanticMaps,
                &mut Frontiers,
                &ValueLayers,
                &RejectedTargets,
            ),
            (&ObstacleMap, &CollisionMap, &VisitedMap),
            (&PlannerConfig, &PlannerState),
            &mut NavGoal,
            &mut NextAction,
        ),
        Stepping,
    >,
) {
    agents.par_iter_mut().for_each(
        |(
            mut hule,
            episode,
            (frame, pose, odometry, trajectory),
            (semantic, mut frontiers, layers, rejected),
            (obstacle, collision, visited),
            (config, state),
            mut goal,
            mut next,
        )| {
            if next.0.is_some() {
                return;
            }
            let agent = frame.0.cell_of(pose.position);
            let window = GridWindow::centred(agent, config.window_cells);
            let target = episode.spec.category;
            let candidate = super::target_cells(semantic, target, &window, &frame.0, &rejected.0);
            if !candidate.is_empty() {
                let comp = super::largest(super::components_of(candidate));
                let stop = !hule.verify || hule.state.confirmed;
                goal.set(comp, stop);
                return;
            }
            let s = &hule.state;
            if s.scan_asking.is_some() && goal.cells.is_empty() {
                next.0 = Some(Action::TurnLeft);
                return;
            }
            let still_there = s.goal.is_some_and(|(c, _)| {
                goal.cells == [c]
                    && super::still_there(frontiers.clusters.iter().map(|f| f.waypoint), c)
            });
            let due = odometry.steps >= s.chosen_at + hule.reselect_every;
            if !s.choose_now && still_there && !due && !state.at_goal && !state.unreachable {
                return;
            }
            let plan = PlanMaps::of(obstacle, collision, None, visited);
            let trav = traversable(window, &plan, true, config, agent);
            let field = goal_field(window, &trav, &[agent], 0, Until::Done);
            super::note_reached(&mut frontiers, &goal, state);
            let reachable: Vec<(Cell, f32)> = frontiers
                .clusters
                .iter()
                .filter(|f| super::unreached(&frontiers, f.waypoint))
                .filter_map(|f| {
                    let d = field[window.index(f.waypoint)?];
                    (d.is_finite() && d >= super::MIN_FRONTIER_CELLS).then_some((f.waypoint, d))
                })
                .collect();
            let max_d = reachable.iter().map(|c| c.1).fold(0.0f32, f32::max);
            let objects: Vec<(f32, Vec<Cell>)> = if hule.object_map {
                semantic
                    .classes
                    .iter()
                    .zip(&semantic.layers)
                    .filter(|(c, _)| **c != target)
                    .filter_map(|(c, layer)| Some((*s.relevance.get(c)?, layer)))
                    .flat_map(|(r, layer)| {
                        super::components(layer, &window)
                            .into_iter()
                            .filter(|o| o.len() >= OBJECT_MIN_CELLS)
                            .map(move |o| (r, o))
                    })
                    .collect()
            } else {
                Vec::new()
            };
            let path: Vec<Cell> = trajectory.0.iter().map(|p| frame.0.cell_of(*p)).collect();
            let candidates: Vec<(Cell, HuleTerms)> = reachable
                .iter()
                .map(|&(w, d)| {
                    let terms = HuleTerms {
                        direction: direction_value(layers, w),
                        trajectory: trajectory_value(&path, w, hule.radius_cells, hule.lambda),
                        object: object_value(&objects, w, hule.radius_cells),
                        distance: if max_d > 0.0 { d / max_d } else { 0.0 },
                    };
                    (w, terms)
                })
                .collect();
            let chosen = choose_long_term_goal(&hule, &candidates);
            let steps = odometry.steps;
            let s = &mut hule.state;
            s.choose_now = false;
            s.chosen_at = steps;
            match chosen {
                Some(w) => {
                    if s.goal.map(|(c, _)| c) != Some(w) {
                        s.goal = Some((w, steps));
                    }
                    goal.set(vec![w], false);
                }
                // Nothing left to explore in reach: spin in place while the map grows.
                None => {
                    s.goal = None;
                    goal.set(
                        vec![Cell::new(agent.r, agent.c + 2 * config.step_cells)],
                        false,
                    );
                }
            }
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hule() -> HuleNav {
        HuleNav::default()
    }

    #[test]
    fn eq7_picks_the_frontier_the_equations_say() {
        // Frontier a: a scan scored its direction 0.5, the agent lingered 6 cells from it
        // (10 steps), no object near. Frontier b: direction 0.3, an object of relevance 0.8
        // 3 cells away, far from the path, twice as far by FMM.
        let (a, b) = (Cell::new(0, 50), Cell::new(0, 120));
        let mut layers = ValueLayers::default();
        add_direction_score(&mut layers, &[a], 0.5);
        add_direction_score(&mut layers, &[b], 0.3);
        let path = vec![Cell::new(0, 44); 10];
        let objects = vec![(0.8, vec![Cell::new(3, 120), Cell::new(4, 120)])];
        let r = 30.0;
        let terms = |w: Cell, d: f32| HuleTerms {
            direction: direction_value(&layers, w),
            trajectory: trajectory_value(&path, w, r, 10.0),
            object: object_value(&objects, w, r),
            distance: d,
        };
        let (ta, tb) = (terms(a, 0.5), terms(b, 1.0));
        // S_t(a) = −(1 − 6/30)·10/20 = −0.4; S_o(b) = 0.8·(1 − 3/30) = 0.72.
        assert!((ta.trajectory + 0.4).abs() < 1e-6, "{ta:?}");
        assert!((tb.object - 0.72).abs() < 1e-6, "{tb:?}");
        assert_eq!((ta.object, tb.trajectory), (0.0, 0.0));
        // Eq. 7: a = 0.5 − 0.5·0.4 − 0.1·0.5 = 0.25; b = 0.3 + 0.3·0.72 − 0.1 = 0.416.
        let h = hule();
        assert!((h.score(&ta) - 0.25).abs() < 1e-6);
        assert!((h.score(&tb) - 0.416).abs() < 1e-6);
        assert_eq!(choose_long_term_goal(&h, &[(a, ta), (b, tb)]), Some(b));
        // Without the object map b scores 0.2 and a wins; without the trajectory map a scores
        // 0.45 and wins too.
        let no_object = HuleNav {
            object_map: false,
            ..hule()
        };
        assert_eq!(
            choose_long_term_goal(&no_object, &[(a, ta), (b, tb)]),
            Some(a)
        );
        let no_trajectory = HuleNav {
            trajectory_map: false,
            ..hule()
        };
        assert_eq!(
            choose_long_term_goal(&no_trajectory, &[(a, ta), (b, tb)]),
            Some(a)
        );
    }

    #[test]
    fn the_object_value_keeps_the_strongest_term_and_its_sign() {
        let p = Cell::new(0, 0);
        // A toilet (R = −0.6) 3 cells away outweighs a towel (R = 0.5) 15 cells away.
        let objects = vec![(0.5, vec![Cell::new(0, 15)]), (-0.6, vec![Cell::new(0, 3)])];
        let v = object_value(&objects, p, 30.0);
        assert!((v + 0.6 * 0.9).abs() < 1e-6, "{v}");
        assert_eq!(object_value(&[(0.9, vec![Cell::new(0, 31)])], p, 30.0), 0.0);
    }

    #[test]
    fn trajectory_value_saturates_with_lingering() {
        let p = Cell::new(0, 0);
        let once = trajectory_value(&[Cell::new(0, 0)], p, 30.0, 10.0);
        let often = trajectory_value(&vec![Cell::new(0, 0); 90], p, 30.0, 10.0);
        assert!((once + 1.0 / 11.0).abs() < 1e-6);
        assert!((often + 0.9).abs() < 1e-6);
        assert_eq!(trajectory_value(&[Cell::new(0, 40)], p, 30.0, 10.0), 0.0);
    }

    #[test]
    fn overlapping_views_average_their_direction_scores() {
        let mut layers = ValueLayers::default();
        let (shared, alone) = (Cell::new(0, 0), Cell::new(0, 3));
        add_direction_score(&mut layers, &[shared, alone], 0.6);
        add_direction_score(&mut layers, &[shared], 0.2);
        assert!((direction_value(&layers, shared) - 0.4).abs() < 1e-6);
        assert!((direction_value(&layers, alone) - 0.6).abs() < 1e-6);
        // An unscanned cell takes the mean of the scanned ones within 5 cells.
        assert!((direction_value(&layers, Cell::new(0, 6)) - 0.6).abs() < 1e-6);
        assert!((direction_value(&layers, Cell::new(0, 2)) - 0.5).abs() < 1e-6);
        assert_eq!(direction_value(&layers, Cell::new(0, 20)), 0.0);
    }

    #[test]
    fn observation_points_need_a_new_frontier_in_sight() {
        let mut obstacle = TiledGrid::new();
        for r in -50..50 {
            obstacle.set(Cell::new(r, 30), true);
        }
        let agent = Cell::new(0, 0);
        let open = Cell::new(0, -60);
        let walled = Cell::new(0, 60);
        assert!(is_observation_point(agent, &[], &[open], &obstacle));
        assert!(!is_observation_point(agent, &[], &[walled], &obstacle));
        // An earlier point that saw the frontier, or one closer than 2 m, rules it out.
        assert!(!is_observation_point(
            agent,
            &[Cell::new(0, -100)],
            &[open],
            &obstacle
        ));
        assert!(!is_observation_point(
            agent,
            &[Cell::new(20, 0)],
            &[Cell::new(0, -60)],
            &obstacle
        ));
        // Farther than 100 cells is out of sight.
        assert!(!is_observation_point(
            agent,
            &[],
            &[Cell::new(0, -101)],
            &obstacle
        ));
    }
}
