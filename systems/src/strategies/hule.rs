//! `hule_nav`: HuLE-Nav (docs/METHODS.md §2.6) on the L3MVN base. A multi-dimensional semantic
//! value map scores every frontier waypoint p: the object value S_o (eqs. 1–2, relevance of the
//! mapped object instances radiated over r = 30 cells), the direction value S_d (eq. 3, the
//! VLM's scores of six-view circular scans projected over what each view saw, averaged where
//! they overlap) and the trajectory value S_t (eqs. 4–5, λ = 10); the long-term goal is the
//! argmax of eq. 7. Scans run at the start and at observation points (eq. 6); a stuck agent
//! asks the VLM for a 10-action escape plan; a detected target is verified before STOP.

use std::collections::{BTreeMap, VecDeque};

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::{
    Action, AgentPose, CameraPitch, NextAction, Odometry, Stepping, Trajectory,
};
use ferret_components::episode::{Episode, EpisodeEnded};
use ferret_components::grid::{Cell, TiledGrid};
use ferret_components::maps::{
    Frontiers, MAP_CATEGORIES, MappingConfig, SemanticMaps, ValueLayers,
};
use ferret_components::objects::RejectedTargets;
use ferret_components::perception::{Detections, Detector};
use ferret_components::planning::{NavGoal, PlannerConfig};
use ferret_components::scene_library::SceneLibrary;
use ferret_components::sensors::{CameraRig, DepthFrame};
use ferret_components::strategy::{StrategyRegistry, by_name};
use ferret_components::vlm::{VlmQuery, VlmRequest, VlmView};
use ferret_scenes::Category;
use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::kit::cells::components;
use crate::kit::frontier_choice::{
    FrontierChoice, Keep, MIN_FRONTIER_CELLS, PlanView, PlanViewItem, Reach, spin_goal,
};
use crate::kit::perception::insert_perception;
use crate::kit::requests::{Asking, DirectionScores, EscapePlan, ObjectRelevance, VerifyTarget};
use crate::kit::target_check::{
    TargetCheck, centre_of, target_box, target_cells, target_check_components, target_goal,
    verify_request,
};
use crate::mapping::view_cone_cells;
use crate::planning::{line_cells, planner_components};
use crate::schedule::{ReasonSet, Step, StepSet};
use crate::vlm::views::capture_view;

#[cfg(test)]
mod tests;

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

/// HuLE-Nav's parameters (the switches are the ablations).
#[derive(Component, Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct HuleNav {
    /// Detector profile.
    #[serde(deserialize_with = "by_name")]
    pub detector: Detector,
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
}

impl Default for HuleNav {
    fn default() -> Self {
        HuleNav {
            detector: Detector::Noisy,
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

/// HuLE-Nav's state between steps (its long-term goal L is the agent's `FrontierChoice`).
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct HuleState {
    /// Whether the start (relevance question, first scan) happened.
    pub started: bool,
    /// R(k) for every map category vs the target, once answered (empty if the call failed).
    pub relevance: BTreeMap<Category, f32>,
    /// The scan under way.
    pub scan: Option<Scan>,
    /// The cells each view of the scan whose direction scores are asked saw.
    pub scan_cells: Vec<Vec<Cell>>,
    /// Step of the last scan's start.
    pub last_scan_step: u32,
    /// Where the scans were taken.
    pub observation_points: Vec<Cell>,
    /// The last actions and whether each collided, oldest first.
    pub recent: VecDeque<(Action, bool)>,
    /// Escape actions still to run, in order.
    pub escape_plan: VecDeque<Action>,
    /// No escape request before this step.
    pub escape_ready_at: u32,
}

/// HuLE-Nav's question slots.
type HuleSlots = (
    Asking<ObjectRelevance>,
    Asking<DirectionScores>,
    Asking<EscapePlan>,
);

/// Registers `hule_nav` and its systems.
pub struct HuleNavPlugin;

impl Plugin for HuleNavPlugin {
    fn build(&self, app: &mut App) {
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register_params::<HuleNav>("hule_nav", |agent, hule| {
                let mapping = MappingConfig::default();
                insert_perception(agent, hule.detector, Some(&MAP_CATEGORIES), mapping, false)?;
                let choice = FrontierChoice::new(
                    Keep::ChosenNearFrontier,
                    hule.reselect_every,
                    MIN_FRONTIER_CELLS,
                );
                agent.insert((hule, HuleState::default(), choice, ValueLayers::default()));
                agent.insert((target_check_components(), HuleSlots::default()));
                agent.insert(planner_components(PlannerConfig::default()));
                Ok(())
            });
        app.add_systems(
            Step,
            (
                read_hule_replies.in_set(ReasonSet::Read),
                (ask_hule_queries, decide_hule_nav)
                    .chain()
                    .in_set(StepSet::Decide),
            ),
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

/// Books HuLE-Nav's VLM answers (Reason, Read): the relevance table, a scan's direction scores
/// (projected into the direction map, then the long-term goal is chosen again), an escape
/// plan, a verification ("no" rejects the candidate).
pub fn read_hule_replies(
    mut agents: Query<
        (
            (&mut HuleState, &mut FrontierChoice, &mut ValueLayers),
            (
                &mut Asking<ObjectRelevance>,
                &mut Asking<DirectionScores>,
                &mut Asking<EscapePlan>,
            ),
            (
                &mut TargetCheck,
                &mut Asking<VerifyTarget>,
                &mut RejectedTargets,
            ),
            &Odometry,
        ),
        Without<EpisodeEnded>,
    >,
) {
    for (
        (mut s, mut choice, mut layers),
        (mut relevance, mut directions, mut escape),
        (mut check, mut verify, mut rejected),
        odometry,
    ) in &mut agents
    {
        if let Some(a) = relevance.take()
            && let Some(r) = a.answer
        {
            s.relevance = r;
        }
        if let Some(a) = directions.take() {
            let cells = std::mem::take(&mut s.scan_cells);
            // A failed call leaves the map as it was: the direction is unknown, not zero.
            if let Some(probs) = a.answer
                && probs.len() == cells.len()
            {
                for (view_cells, p) in cells.iter().zip(probs) {
                    add_direction_score(&mut layers, view_cells, p);
                }
            }
            choice.choose_now = true;
        }
        // An unusable plan leaves the planner's brute-force untrap to it (§1.7).
        if let Some(a) = escape.take()
            && let Some(actions) = a.answer
        {
            s.escape_plan = actions.into_iter().collect();
        }
        check.read(&mut verify, &mut rejected, odometry.steps, || None);
    }
}

/// What HuLE-Nav's open loop reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct HuleLoop {
    entity: Entity,
    hule: &'static HuleNav,
    state: &'static mut HuleState,
    choice: &'static mut FrontierChoice,
    slots: (
        &'static mut Asking<ObjectRelevance>,
        &'static mut Asking<DirectionScores>,
        &'static mut Asking<EscapePlan>,
    ),
    check: (
        &'static mut TargetCheck,
        &'static mut Asking<VerifyTarget>,
        &'static RejectedTargets,
    ),
    episode: &'static Episode,
    camera: (
        &'static CameraRig,
        &'static AgentPose,
        &'static CameraPitch,
        &'static DepthFrame,
    ),
    odometry: &'static Odometry,
    trajectory: &'static Trajectory,
    maps: (
        &'static MappingConfig,
        &'static SemanticMaps,
        &'static Frontiers,
        &'static Detections,
    ),
    plan: PlanView,
    next: &'static mut NextAction,
}

/// Decides what HuLE-Nav asks and runs what is open-loop (Decide, before `decide_hule_nav`):
/// the relevance table and a scan at the start, the verification of a newly mapped target, an
/// escape plan's actions, a scan at each observation point (a view every two left turns, then
/// the direction question), the escape question when stuck.
pub fn ask_hule_queries(library: Res<SceneLibrary>, mut agents: Query<HuleLoop, Stepping>) {
    agents.par_iter_mut().for_each(|mut a| {
        let scene = library.get(a.episode.spec.scene);
        let (rig, pose, pitch, depth) = a.camera;
        let (mapping, semantic, frontiers, detections) = a.maps;
        let (steps, target) = (a.odometry.steps, a.episode.spec.category);
        let ask = |query| VlmRequest::new(a.entity, a.episode, steps, query);
        let agent = a.plan.agent();
        let (relevance, directions, escape) = &mut a.slots;
        let s = &mut *a.state;
        if let Some(last) = a.odometry.last_action {
            s.recent.push_back((last, a.odometry.collided));
            if s.recent.len() > ESCAPE_HISTORY {
                s.recent.pop_front();
            }
        }
        if !s.started {
            s.started = true;
            let categories = MAP_CATEGORIES.to_vec();
            relevance.ask(ask(VlmQuery::ObjectRelevance { target, categories }));
            start_scan(s, agent, steps);
        }
        // A newly mapped target (away from rejected ones) is verified before anything else.
        let (check, verify, rejected) = &mut a.check;
        let frame = &a.plan.frame.0;
        let candidate = target_cells(semantic, target, &a.plan.window(), frame, &rejected.0);
        if candidate.is_empty() {
            check.confirmed = false;
        } else if a.hule.verify && !check.confirmed && !verify.is_waiting() {
            let seen = target_box(detections, target, f32::MIN);
            let request =
                verify_request(a.entity, a.episode, steps, scene, (rig, pose, pitch), seen);
            check.ask(verify, request, centre_of(&candidate, frame));
            return;
        }
        if !candidate.is_empty() {
            // Going for the target: no scans, no escapes.
            s.scan = None;
            s.escape_plan.clear();
            return;
        }
        if let Some(action) = s.escape_plan.pop_front() {
            a.next.0 = Some(action);
            return;
        }
        if s.scan.is_none()
            && !directions.is_waiting()
            && steps >= s.last_scan_step + SCAN_SPACING_STEPS
        {
            let centroids: Vec<Cell> = frontiers
                .clusters
                .iter()
                .map(|f| frame.cell_of(glam::Vec3::new(f.centroid.x, 0.0, f.centroid.y)))
                .collect();
            let obstacle = &a.plan.obstacle.0;
            if is_observation_point(agent, &s.observation_points, &centroids, obstacle) {
                start_scan(s, agent, steps);
            }
        }
        if let Some(mut scan) = s.scan.take() {
            let direction_map = a.hule.direction_map;
            if scan.turns % 2 == 0 {
                let obstacle = &a.plan.obstacle.0;
                scan.cells.push(view_cone_cells(
                    rig, &depth.0, pose, mapping, frame, obstacle,
                ));
                if direction_map {
                    scan.views.push(capture_view(scene, rig, pose, pitch.0));
                }
            }
            if scan.cells.len() < SCAN_VIEWS {
                scan.turns += 1;
                a.next.0 = Some(Action::TurnLeft);
                s.scan = Some(scan);
            } else if direction_map {
                let views = scan.views;
                directions.ask(ask(VlmQuery::DirectionScores { target, views }));
                s.scan_cells = scan.cells;
            } else {
                a.choice.choose_now = true;
            }
            return;
        }
        if a.hule.escape && !escape.is_waiting() && stuck(a.hule, s, &a.choice, a.trajectory, steps)
        {
            let view = capture_view(scene, rig, pose, pitch.0);
            let recent = s.recent.iter().copied().collect();
            escape.ask(ask(VlmQuery::EscapePlan {
                target,
                view,
                recent,
            }));
            s.escape_ready_at = steps + ESCAPE_COOLDOWN_STEPS;
        }
    });
}

/// Starts a circular scan at the agent's cell.
fn start_scan(s: &mut HuleState, agent: Cell, steps: u32) {
    s.scan = Some(Scan::default());
    s.last_scan_step = steps;
    s.observation_points.push(agent);
}

/// Stuck: out of the escape cool-down, the long-term goal unchanged for `escape_after` steps
/// and the agent moved less than 0.5 m in the last 20.
fn stuck(
    hule: &HuleNav,
    s: &HuleState,
    choice: &FrontierChoice,
    trajectory: &Trajectory,
    steps: u32,
) -> bool {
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
    steps >= s.escape_ready_at
        && choice
            .chosen
            .is_some_and(|(_, since)| steps >= since + hule.escape_after)
        && moved < STUCK_DISPLACEMENT_M
}

/// The verified target's largest component, else the long-term goal by eq. 7, re-chosen after
/// a scan, every 25 steps, on arrival, when unreachable or when its frontier vanished (Decide).
pub fn decide_hule_nav(
    mut agents: Query<
        (
            (
                &HuleNav,
                &HuleState,
                &TargetCheck,
                &RejectedTargets,
                &Asking<DirectionScores>,
            ),
            (&Episode, &Odometry, &Trajectory),
            (&SemanticMaps, &mut Frontiers, &ValueLayers),
            (&mut FrontierChoice, &mut NavGoal, &mut NextAction),
            PlanView,
        ),
        Stepping,
    >,
) {
    agents.par_iter_mut().for_each(
        |(
            (hule, s, check, rejected, directions),
            (episode, odometry, trajectory),
            (semantic, mut frontiers, layers),
            (mut choice, mut goal, mut next),
            plan,
        )| {
            if next.0.is_some() {
                return;
            }
            let target = episode.spec.category;
            let frame = &plan.frame.0;
            let candidate = target_cells(semantic, target, &plan.window(), frame, &rejected.0);
            if !candidate.is_empty() {
                goal.set(target_goal(candidate), !hule.verify || check.confirmed);
                return;
            }
            if directions.is_waiting() && goal.cells.is_empty() {
                next.0 = Some(Action::TurnLeft);
                return;
            }
            let steps = odometry.steps;
            if !choice.should_choose(&goal, &frontiers, plan.state, steps) {
                return;
            }
            let reachable = choice.candidates(&mut frontiers, &goal, &plan, Reach::All);
            let terms = value_terms(
                (hule, s, target),
                (semantic, layers, trajectory),
                &plan,
                &reachable,
            );
            let chosen = choose_long_term_goal(hule, &terms);
            // Nothing left to explore in reach: spin in place while the map grows.
            let spin = spin_goal(plan.agent(), plan.config);
            choice.commit(&mut goal, steps, chosen, || spin);
        },
    );
}

/// The value terms of each reachable waypoint `(waypoint, FMM distance)`.
fn value_terms(
    (hule, s, target): (&HuleNav, &HuleState, Category),
    (semantic, layers, trajectory): (&SemanticMaps, &ValueLayers, &Trajectory),
    plan: &PlanViewItem,
    reachable: &[(Cell, f32)],
) -> Vec<(Cell, HuleTerms)> {
    let window = plan.window();
    let max_d = reachable.iter().map(|c| c.1).fold(0.0f32, f32::max);
    let objects: Vec<(f32, Vec<Cell>)> = if hule.object_map {
        semantic
            .classes
            .iter()
            .zip(&semantic.layers)
            .filter(|(c, _)| **c != target)
            .filter_map(|(c, layer)| Some((*s.relevance.get(c)?, layer)))
            .flat_map(|(r, layer)| {
                components(layer, &window)
                    .into_iter()
                    .filter(|o| o.len() >= OBJECT_MIN_CELLS)
                    .map(move |o| (r, o))
            })
            .collect()
    } else {
        Vec::new()
    };
    let path: Vec<Cell> = trajectory
        .0
        .iter()
        .map(|p| plan.frame.0.cell_of(*p))
        .collect();
    reachable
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
        .collect()
}
