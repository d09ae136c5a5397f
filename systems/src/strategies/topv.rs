//! `topv_nav`: TopV-Nav (METHODS.md §2.8). The agent's map is drawn as a top-view picture with
//! adaptive visual prompts (explored floor, obstacles, trajectory, frontier cells, the objects
//! worth showing, numbered key-area markers found by DBSCAN, the previous predicted target);
//! dynamic map scaling lets the VLM zoom in around the agent and the map is redrawn at that
//! scale; target-guided navigation takes the VLM's predicted target location (possibly in
//! unknown space) and its per-marker layout scores, adds a Gaussian position score around the
//! target and sends the FMM planner to the best marker. A mapped target is gone for directly.

use std::collections::BTreeMap;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::agent::{Action, AgentPose, NextAction, Odometry, Stepping, Trajectory};
use ferret_components::episode::{Episode, EpisodeEnded};
use ferret_components::grid::{Cell, GridWindow};
use ferret_components::maps::{
    ExploredMap, Frontiers, MapFrame, MappingConfig, ObstacleMap, SemanticMaps, ValueLayers,
};
use ferret_components::objects::{KnownObjects, ObjectBelief};
use ferret_components::planning::{NavGoal, PlannerConfig, PlannerState};
use ferret_components::strategy::{StrategyRegistry, parse_params};
use ferret_components::vlm::{TopViewMap, VlmAnswer, VlmQuery, VlmReply, VlmRequest};
use ferret_scenes::Category;
use serde::Deserialize;

use super::l3mvn::MAP_CATEGORIES;
use crate::planning::{disk, planner_components};
use crate::schedule::{Step, StepSet};
use crate::vlm::topview::{TopViewSpec, draw_top_view};

/// The zoom ratios offered to the VLM (TopV-Nav Tab. 4).
pub const ZOOM_RATIOS: [f32; 4] = [1.0, 0.5, 1.0 / 3.0, 0.2];
/// Frontier cells on the picture.
const FRONTIER_COLOUR: [u8; 3] = [0xFF, 0x7F, 0x0E];
/// The history trajectory on the picture.
const TRAJECTORY_COLOUR: [u8; 3] = [0x1F, 0x77, 0xB4];
/// The previous predicted target on the picture.
const PREVIOUS_TARGET_COLOUR: [u8; 3] = [0xE0, 0x00, 0xE0];
/// A marker snaps to an explored navigable cell at most this far from its cluster mean (cells).
const SNAP_CELLS: i32 = 20;
/// Radius of a marker's disk on the value layer (cells; 0.5 m).
const MARKER_PAINT_CELLS: i32 = 10;
/// Steps before deciding again when no key area was found (a full turn).
const NO_MARKER_RETRY_STEPS: u32 = 12;
/// Markers nearer the agent, or a dropped moving location, than this are not offered (cells;
/// 1 m, our choice): the planner's dilated goal would be reached already.
const MIN_MARKER_CELLS: i32 = 20;

/// TopV-Nav parameters (the switches are the ablations) and state.
#[derive(Component, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct TopvNav {
    /// Detector profile (`noisy` or `ground_truth`).
    pub detector: String,
    /// TURN_LEFTs at the start (12 = a full turn).
    pub initial_turns: u32,
    /// Detections reach the semantic layers (and so become the target) from this confidence
    /// (METHODS.md §1.8: 0.4, GroundingDINO's default).
    pub detection_confidence: f32,
    /// Steps after which a decision is taken again at the latest (our choice: 40).
    pub decide_every: u32,
    /// Side of the full top-view map (cells; 800 = 40 m).
    pub map_cells: i32,
    /// Object priority weight α of score = α·conf + (1 − α)·similarity (0.4).
    pub object_alpha: f32,
    /// Objects are shown from this score (0.6).
    pub object_threshold: f32,
    /// DBSCAN neighbourhood radius (cells; 7).
    pub dbscan_eps: f32,
    /// DBSCAN core size, the point itself included (5).
    pub dbscan_min_points: usize,
    /// Position-score Gaussian σ (cells; 100).
    pub sigma_cells: f32,
    /// Keep the paper's 1/(2πσ²) factor on the position score.
    pub literal_gaussian: bool,
    /// Draw the objects (prompt component).
    pub object_prompts: bool,
    /// Draw the history trajectory (prompt component).
    pub trajectory_prompt: bool,
    /// Draw the previous predicted target (prompt component).
    pub previous_target_prompt: bool,
    /// Dynamic map scaling: ask for a zoom ratio (else always 1).
    pub dms: bool,
    /// Target-guided navigation: use the predicted target's position score (else layout only).
    pub tgn: bool,
    /// The conversation with the VLM and the decision state.
    #[serde(skip)]
    pub state: TopvState,
}

impl TopvNav {
    /// The full top-view map: `map_cells` square, centred on the episode's start cell.
    fn full_map(&self, frame: &MapFrame, trajectory: &Trajectory) -> GridWindow {
        GridWindow::centred(frame.0.cell_of(trajectory.0[0]), self.map_cells)
    }
}

impl Default for TopvNav {
    fn default() -> Self {
        TopvNav {
            detector: "noisy".into(),
            initial_turns: 12,
            detection_confidence: 0.4,
            decide_every: 40,
            map_cells: 800,
            object_alpha: 0.4,
            object_threshold: 0.6,
            dbscan_eps: 7.0,
            dbscan_min_points: 5,
            sigma_cells: 100.0,
            literal_gaussian: false,
            object_prompts: true,
            trajectory_prompt: true,
            previous_target_prompt: true,
            dms: true,
            tgn: true,
            state: TopvState::default(),
        }
    }
}

/// A drawn map: the cells it shows and its scale, to read picture pixels back as cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrawnMap {
    /// The map cells shown.
    pub window: GridWindow,
    /// Picture pixels per cell.
    pub px_per_cell: u32,
}

impl DrawnMap {
    /// The crop of side `ratio`·full centred on the agent (clamped inside the full map), drawn
    /// at round(1/ratio) pixels a cell so the picture keeps the full map's size (DMS).
    pub fn around(full: GridWindow, agent: Cell, ratio: f32) -> DrawnMap {
        let side = ((full.rows as f32 * ratio).round() as i32).clamp(1, full.rows);
        let r0 = (agent.r - side / 2).clamp(full.r0, full.r0 + full.rows - side);
        let c0 = (agent.c - side / 2).clamp(full.c0, full.c0 + full.cols - side);
        DrawnMap {
            window: GridWindow {
                r0,
                c0,
                rows: side,
                cols: side,
            },
            px_per_cell: (1.0 / ratio).round().max(1.0) as u32,
        }
    }

    /// The cell under picture pixel `(x, y)`.
    pub fn cell_at(&self, px: [f32; 2]) -> Cell {
        let s = self.px_per_cell as f32;
        Cell::new(
            self.window.r0 + (px[1] / s).floor() as i32,
            self.window.c0 + (px[0] / s).floor() as i32,
        )
    }
}

/// TopV-Nav's state between steps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TopvState {
    /// Whether the relevance question was asked.
    pub started: bool,
    /// R(k) vs the target for the map categories, once answered (empty if the call failed).
    pub relevance: BTreeMap<Category, f32>,
    /// The relevance request in flight.
    pub relevance_asking: Option<Entity>,
    /// The zoom request in flight.
    pub zoom_asking: Option<Entity>,
    /// The layout request in flight and the map it was drawn on.
    pub layout_asking: Option<(Entity, DrawnMap)>,
    /// The markers of the decision under way: number, cell, frontier cells in its area.
    pub markers: Vec<(u32, Cell, u32)>,
    /// The objects of the decision under way: category and cells.
    pub objects: Vec<(Category, Vec<Cell>)>,
    /// The last predicted target location (cell).
    pub previous_target: Option<Cell>,
    /// The next decision is due at this step at the latest.
    pub next_decision_at: u32,
    /// The moving location chosen last.
    pub moving_to: Option<Cell>,
    /// Whether a decision was taken yet.
    pub decided: bool,
    /// Moving locations reached or found unreachable: no marker is offered near them again.
    pub dropped: Vec<Cell>,
}

/// Registers `topv_nav` and its systems.
pub struct TopvNavPlugin;

impl Plugin for TopvNavPlugin {
    fn build(&self, app: &mut App) {
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register("topv_nav", |agent, params| {
                let topv = parse_params::<TopvNav>(params)?;
                if topv.map_cells < 100 || topv.dbscan_min_points == 0 {
                    return Err("map_cells must be ≥ 100 and dbscan_min_points ≥ 1".into());
                }
                let (detector, confidence) = (topv.detector.clone(), topv.detection_confidence);
                agent.insert((topv, ValueLayers::default()));
                super::insert_perception(
                    agent,
                    &detector,
                    Some(&MAP_CATEGORIES),
                    MappingConfig {
                        semantic_confidence: confidence,
                        ..MappingConfig::default()
                    },
                    false,
                )?;
                agent.insert(planner_components(PlannerConfig::default()));
                Ok(())
            });
        app.add_systems(
            Step,
            (read_topv_replies, ask_topv_queries, decide_topv_nav)
                .chain()
                .in_set(StepSet::Decide),
        );
    }
}

/// DBSCAN over cells (Euclidean, `eps` cells; a core point has ≥ `min_points` neighbours, itself
/// included). Returns the clusters, each sorted; noise is dropped. Deterministic: points are
/// visited in row-major order.
pub fn dbscan(points: &[Cell], eps: f32, min_points: usize) -> Vec<Vec<Cell>> {
    let mut pts = points.to_vec();
    pts.sort_unstable();
    pts.dedup();
    let k = eps.floor() as i32;
    let neighbours = |p: Cell| -> Vec<usize> {
        let mut out = Vec::new();
        for dr in -k..=k {
            for dc in -k..=k {
                if (dr * dr + dc * dc) as f32 <= eps * eps
                    && let Ok(j) = pts.binary_search(&Cell::new(p.r + dr, p.c + dc))
                {
                    out.push(j);
                }
            }
        }
        out
    };
    const UNSEEN: usize = usize::MAX;
    const NOISE: usize = usize::MAX - 1;
    let mut label = vec![UNSEEN; pts.len()];
    let mut clusters: Vec<Vec<Cell>> = Vec::new();
    for i in 0..pts.len() {
        if label[i] != UNSEEN {
            continue;
        }
        let n = neighbours(pts[i]);
        if n.len() < min_points {
            label[i] = NOISE;
            continue;
        }
        let id = clusters.len();
        let mut members = vec![pts[i]];
        label[i] = id;
        let mut queue = n;
        while let Some(j) = queue.pop() {
            if label[j] == NOISE {
                // A border point: it joins but does not expand.
                label[j] = id;
                members.push(pts[j]);
                continue;
            }
            if label[j] != UNSEEN {
                continue;
            }
            label[j] = id;
            members.push(pts[j]);
            let nj = neighbours(pts[j]);
            if nj.len() >= min_points {
                queue.extend(
                    nj.into_iter()
                        .filter(|&x| label[x] == UNSEEN || label[x] == NOISE),
                );
            }
        }
        members.sort_unstable();
        clusters.push(members);
    }
    clusters
}

/// TGN's position score of a marker: exp(−‖m − g‖²/(2σ²)) with distances in cells, times
/// 1/(2πσ²) when `literal` (the paper's formula, which makes it a tie-breaker).
pub fn position_score(marker: Cell, target: Cell, sigma: f32, literal: bool) -> f32 {
    let (dr, dc) = ((marker.r - target.r) as f32, (marker.c - target.c) as f32);
    let g = (-(dr * dr + dc * dc) / (2.0 * sigma * sigma)).exp();
    if literal {
        g / (2.0 * std::f32::consts::PI * sigma * sigma)
    } else {
        g
    }
}

/// Each marker's decision score: its layout score plus, with a predicted target, its position
/// score; markers the VLM did not score have layout 0.
pub fn marker_scores(
    markers: &[(u32, Cell, u32)],
    layout: &BTreeMap<u32, f32>,
    target: Option<Cell>,
    sigma: f32,
    literal: bool,
) -> Vec<(u32, Cell, f32)> {
    markers
        .iter()
        .map(|&(id, cell, _)| {
            let l = layout.get(&id).copied().unwrap_or(0.0);
            let p = target.map_or(0.0, |g| position_score(cell, g, sigma, literal));
            (id, cell, l + p)
        })
        .collect()
}

/// The moving location: the marker with the largest decision score (ties to the lower number).
pub fn choose_marker(scored: &[(u32, Cell, f32)]) -> Option<(u32, Cell)> {
    scored
        .iter()
        .max_by(|a, b| a.2.total_cmp(&b.2).then(b.0.cmp(&a.0)))
        .map(|&(id, cell, _)| (id, cell))
}

/// The value layer a picture shows: each marker's decision score over half its range (layout
/// and position each ≤ 1) on a 0.5 m disk around it.
fn paint_marker_scores(layers: &mut ValueLayers, scored: &[(u32, Cell, f32)]) {
    *layers = ValueLayers::default();
    for &(_, cell, score) in scored {
        for (dr, dc) in disk(MARKER_PAINT_CELLS) {
            let c = Cell::new(cell.r + dr, cell.c + dc);
            layers.value.set(c, (0.5 * score).clamp(0.0, 1.0));
            layers.confidence.set(c, 1.0);
        }
    }
}

/// Whether an object is shown: α·conf + (1 − α)·s ≥ threshold, s = (R + 1)/2 (1 for the target).
pub fn object_shown(topv: &TopvNav, category: Category, target: Category, confidence: f32) -> bool {
    let s = if category == target {
        1.0
    } else {
        (topv.state.relevance.get(&category).copied().unwrap_or(0.0) + 1.0) / 2.0
    };
    topv.object_alpha * confidence + (1.0 - topv.object_alpha) * s >= topv.object_threshold
}

/// Key-area markers: DBSCAN clusters of `points`, each at its mean snapped to the nearest
/// explored navigable cell, numbered 1… by distance from the agent; with each area's frontier
/// cells. Areas within 1 m of the agent or of an `excluded` cell are left out.
pub fn key_area_markers(
    topv: &TopvNav,
    points: &[Cell],
    frontier: &[Cell],
    agent: Cell,
    excluded: &[Cell],
    navigable: impl Fn(Cell) -> bool,
) -> Vec<(u32, Cell, u32)> {
    let near = |a: Cell, b: Cell| a.distance_sq(b) < MIN_MARKER_CELLS * MIN_MARKER_CELLS;
    let mut found: Vec<(i32, Cell, u32)> = dbscan(points, topv.dbscan_eps, topv.dbscan_min_points)
        .into_iter()
        .filter_map(|cluster| {
            let n = cluster.len() as f32;
            let (sr, sc) = cluster.iter().fold((0.0f32, 0.0f32), |a, c| {
                (a.0 + c.r as f32, a.1 + c.c as f32)
            });
            let mean = Cell::new((sr / n).round() as i32, (sc / n).round() as i32);
            let snapped = snap_to(mean, &navigable)?;
            let fc = cluster
                .iter()
                .filter(|c| frontier.binary_search(c).is_ok())
                .count() as u32;
            let keep = !near(snapped, agent) && excluded.iter().all(|&e| !near(snapped, e));
            keep.then_some((snapped.distance_sq(agent), snapped, fc))
        })
        .collect();
    found.sort_by_key(|m| (m.0, m.1));
    found
        .into_iter()
        .enumerate()
        .map(|(i, (_, c, fc))| (i as u32 + 1, c, fc))
        .collect()
}

/// The nearest cell to `at` for which `ok` holds, within 20 cells (ring by ring, row-major).
fn snap_to(at: Cell, ok: &impl Fn(Cell) -> bool) -> Option<Cell> {
    for k in 0..=SNAP_CELLS {
        let mut best: Option<(i32, Cell)> = None;
        for dr in -k..=k {
            for dc in -k..=k {
                if dr.abs().max(dc.abs()) != k {
                    continue;
                }
                let c = Cell::new(at.r + dr, at.c + dc);
                let d = dr * dr + dc * dc;
                if ok(c) && best.is_none_or(|b| d < b.0) {
                    best = Some((d, c));
                }
            }
        }
        if let Some((_, c)) = best {
            return Some(c);
        }
    }
    None
}

/// Draws the decision's map as `drawn` with the prompt components switched on.
fn draw_map(
    topv: &TopvNav,
    maps: (&ExploredMap, &ObstacleMap, &MapFrame),
    frontier: &[Cell],
    trajectory: &[Cell],
    agent: Cell,
    drawn: DrawnMap,
) -> TopViewMap {
    let (explored, obstacle, frame) = maps;
    let DrawnMap {
        window,
        px_per_cell,
    } = drawn;
    let mut areas = vec![(frontier.to_vec(), FRONTIER_COLOUR)];
    if topv.trajectory_prompt {
        areas.push((trajectory.to_vec(), TRAJECTORY_COLOUR));
    }
    if topv.previous_target_prompt
        && let Some(g) = topv.state.previous_target
    {
        let cross = (-4..=4)
            .flat_map(|k| [Cell::new(g.r + k, g.c + k), Cell::new(g.r + k, g.c - k)])
            .collect();
        areas.push((cross, PREVIOUS_TARGET_COLOUR));
    }
    let objects: &[(Category, Vec<Cell>)] = if topv.object_prompts {
        &topv.state.objects
    } else {
        &[]
    };
    let markers: Vec<(u32, Cell, u32)> = topv
        .state
        .markers
        .iter()
        .copied()
        .filter(|m| window.contains(m.1))
        .collect();
    draw_top_view(&TopViewSpec {
        explored: &explored.0,
        obstacle: &obstacle.0,
        frame: &frame.0,
        window,
        px_per_cell,
        agent,
        areas: &areas,
        objects,
        markers: &markers,
    })
}

/// Books TopV-Nav's VLM answers: the relevance table; a zoom ratio (then the layout question on
/// the redrawn map); the layout answer, which picks the moving location (Decide, first).
#[allow(clippy::type_complexity)]
pub fn read_topv_replies(
    mut commands: Commands,
    replies: Query<&VlmReply>,
    mut agents: Query<
        (
            Entity,
            &mut TopvNav,
            &Episode,
            (&Odometry, &AgentPose, &Trajectory),
            (&ExploredMap, &ObstacleMap, &MapFrame, &Frontiers),
            (&mut NavGoal, &mut ValueLayers),
        ),
        Without<EpisodeEnded>,
    >,
) {
    for (
        entity,
        mut topv,
        episode,
        (odometry, pose, trajectory),
        (explored, obstacle, frame, frontiers),
        (mut goal, mut layers),
    ) in &mut agents
    {
        let take = |commands: &mut Commands, asking: Option<Entity>| {
            super::take_reply(commands, &replies, asking)
        };
        if let Some(answer) = take(&mut commands, topv.state.relevance_asking) {
            topv.state.relevance_asking = None;
            if let Some(VlmAnswer::Relevance(r)) = answer {
                topv.state.relevance = r;
            }
        }
        if let Some(answer) = take(&mut commands, topv.state.zoom_asking) {
            topv.state.zoom_asking = None;
            // A failed zoom keeps the full map.
            let ratio = match answer {
                Some(VlmAnswer::Zoom(r)) if r > 0.0 && r <= 1.0 => r,
                _ => 1.0,
            };
            let agent = frame.0.cell_of(pose.position);
            let drawn = DrawnMap::around(topv.full_map(frame, trajectory), agent, ratio);
            let (frontier, path) = frontier_and_path(frontiers, trajectory, frame);
            let maps = (explored, obstacle, frame);
            let map = draw_map(&topv, maps, &frontier, &path, agent, drawn);
            let request = ask_layout(&mut commands, entity, episode, odometry, map);
            topv.state.layout_asking = Some((request, drawn));
        }
        if let Some((request, drawn)) = topv.state.layout_asking
            && let Some(answer) = take(&mut commands, Some(request))
        {
            topv.state.layout_asking = None;
            let (layout, target) = match answer {
                Some(VlmAnswer::Layout {
                    target_xy,
                    layout_scores,
                    ..
                }) => (layout_scores, Some(drawn.cell_at(target_xy))),
                // No usable answer: the nearest marker (number 1).
                _ => (BTreeMap::new(), None),
            };
            let target = target.filter(|_| topv.tgn);
            if target.is_some() {
                topv.state.previous_target = target;
            }
            let scored = marker_scores(
                &topv.state.markers,
                &layout,
                target,
                topv.sigma_cells,
                topv.literal_gaussian,
            );
            paint_marker_scores(&mut layers, &scored);
            let chosen = choose_marker(&scored);
            topv.state.moving_to = chosen.map(|c| c.1);
            match chosen {
                Some((_, cell)) => goal.set(vec![cell], false),
                // No key area: a full turn on the spot, then decide again.
                None => {
                    let agent = frame.0.cell_of(pose.position);
                    goal.set(vec![Cell::new(agent.r, agent.c + 10)], false);
                    topv.state.next_decision_at = odometry.steps + NO_MARKER_RETRY_STEPS;
                }
            }
        }
    }
}

/// Spawns the layout question on a drawn map.
fn ask_layout(
    commands: &mut Commands,
    entity: Entity,
    episode: &Episode,
    odometry: &Odometry,
    map: TopViewMap,
) -> Entity {
    let query = VlmQuery::TopViewLayout {
        target: episode.spec.category,
        map,
    };
    commands
        .spawn(VlmRequest::new(entity, episode, odometry.steps, query))
        .id()
}

/// The frontier-cluster cells (sorted) and the trajectory's cells, as the picture shows them.
fn frontier_and_path(
    frontiers: &Frontiers,
    trajectory: &Trajectory,
    frame: &MapFrame,
) -> (Vec<Cell>, Vec<Cell>) {
    let mut frontier: Vec<Cell> = frontiers
        .clusters
        .iter()
        .flat_map(|f| f.members.iter().copied())
        .collect();
    frontier.sort_unstable();
    let path = trajectory.0.iter().map(|p| frame.0.cell_of(*p)).collect();
    (frontier, path)
}

/// Starts TopV-Nav's questions: the relevance table at the start; a decision after the start
/// turn, on reaching the moving location, when it is unreachable or every 40 steps — objects
/// and markers are gathered, then the zoom question (DMS) or straight the layout question.
#[allow(clippy::type_complexity)]
pub fn ask_topv_queries(
    mut commands: Commands,
    beliefs: Query<&ObjectBelief>,
    mut agents: Query<
        (
            Entity,
            &mut TopvNav,
            &Episode,
            (&Odometry, &AgentPose, &Trajectory),
            (&ExploredMap, &ObstacleMap, &MapFrame, &Frontiers),
            (&SemanticMaps, &KnownObjects, &PlannerState, &NavGoal),
            &PlannerConfig,
        ),
        Stepping,
    >,
) {
    for (
        entity,
        mut topv,
        episode,
        (odometry, pose, trajectory),
        (explored, obstacle, frame, frontiers),
        (semantic, known, state, goal),
        config,
    ) in &mut agents
    {
        let target = episode.spec.category;
        if !topv.state.started {
            topv.state.started = true;
            let request = commands
                .spawn(VlmRequest::new(
                    entity,
                    episode,
                    odometry.steps,
                    VlmQuery::ObjectRelevance {
                        target,
                        categories: MAP_CATEGORIES.to_vec(),
                    },
                ))
                .id();
            topv.state.relevance_asking = Some(request);
        }
        let agent = frame.0.cell_of(pose.position);
        let mapped_target = semantic.layer(target).is_some_and(|l| {
            let mut any = false;
            l.for_each_in_window(&GridWindow::centred(agent, config.window_cells), |_, v| {
                any |= v > 0
            });
            any
        });
        let busy = topv.state.relevance_asking.is_some()
            || topv.state.zoom_asking.is_some()
            || topv.state.layout_asking.is_some();
        // The planner's verdict counts only once it planned for the current moving location.
        let planned = state.field_goal_version == goal.version;
        let due = !topv.state.decided
            || (topv.state.moving_to.is_some() && planned && (state.at_goal || state.unreachable))
            || odometry.steps >= topv.state.next_decision_at;
        if busy || mapped_target || odometry.steps < topv.initial_turns || !due {
            continue;
        }
        topv.state.next_decision_at = odometry.steps + topv.decide_every;
        topv.state.decided = true;
        if planned
            && (state.unreachable || state.at_goal)
            && let Some(m) = topv.state.moving_to
        {
            topv.state.dropped.push(m);
        }
        let objects: Vec<(Category, Vec<Cell>)> = known
            .0
            .iter()
            .filter_map(|&e| beliefs.get(e).ok())
            .filter(|b| object_shown(&topv, b.category, target, b.max_confidence))
            .map(|b| (b.category, b.cells.clone()))
            .collect();
        let (frontier, path) = frontier_and_path(frontiers, trajectory, frame);
        let mut points = frontier.clone();
        if topv.object_prompts {
            points.extend(objects.iter().flat_map(|o| o.1.iter().copied()));
        }
        let navigable = |c: Cell| explored.0.get(c) && !obstacle.0.get(c);
        topv.state.markers = key_area_markers(
            &topv,
            &points,
            &frontier,
            agent,
            &topv.state.dropped,
            navigable,
        );
        topv.state.objects = objects;
        // DMS asks for the zoom on the whole map first; without it the whole map is the view.
        let whole = DrawnMap::around(topv.full_map(frame, trajectory), agent, 1.0);
        let map = draw_map(
            &topv,
            (explored, obstacle, frame),
            &frontier,
            &path,
            agent,
            whole,
        );
        if topv.dms {
            let query = VlmQuery::TopViewZoom {
                target,
                map,
                ratios: ZOOM_RATIOS.to_vec(),
            };
            let request = commands
                .spawn(VlmRequest::new(entity, episode, odometry.steps, query))
                .id();
            topv.state.zoom_asking = Some(request);
        } else {
            let request = ask_layout(&mut commands, entity, episode, odometry, map);
            topv.state.layout_asking = Some((request, whole));
        }
    }
}

/// The start turn, the mapped target's largest component (go and STOP), or a turn in place
/// while the first decision is under way (Decide, last).
#[allow(clippy::type_complexity)]
pub fn decide_topv_nav(
    mut agents: Query<
        (
            &TopvNav,
            &Episode,
            (&MapFrame, &AgentPose, &Odometry),
            &SemanticMaps,
            &PlannerConfig,
            &mut NavGoal,
            &mut NextAction,
        ),
        Stepping,
    >,
) {
    agents.par_iter_mut().for_each(
        |(topv, episode, (frame, pose, odometry), semantic, config, mut goal, mut next)| {
            let agent = frame.0.cell_of(pose.position);
            let window = GridWindow::centred(agent, config.window_cells);
            if let Some(layer) = semantic.layer(episode.spec.category) {
                let comp = super::largest_component(layer, &window);
                if !comp.is_empty() {
                    goal.set(comp, true);
                    return;
                }
            }
            if odometry.steps < topv.initial_turns || goal.cells.is_empty() {
                next.0 = Some(Action::TurnLeft);
            }
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob(at: Cell, k: i32) -> Vec<Cell> {
        (0..k)
            .flat_map(|dr| (0..k).map(move |dc| Cell::new(at.r + dr, at.c + dc)))
            .collect()
    }

    #[test]
    fn dbscan_finds_dense_areas_and_drops_noise() {
        // Two 4 × 4 blobs 30 cells apart, a line of frontier cells joining nothing, a lone cell.
        let mut pts = blob(Cell::new(0, 0), 4);
        pts.extend(blob(Cell::new(0, 30), 4));
        pts.push(Cell::new(50, 50));
        let clusters = dbscan(&pts, 7.0, 5);
        assert_eq!(clusters.len(), 2);
        assert_eq!(clusters[0].len(), 16);
        assert_eq!(clusters[1][0], Cell::new(0, 30));
        // Four cells in reach of each other are not a core with minPts 5 (it counts itself).
        let four: Vec<Cell> = (0..4).map(|k| Cell::new(0, 3 * k)).collect();
        assert!(dbscan(&four, 7.0, 5).is_empty());
        let five: Vec<Cell> = (0..5).map(|k| Cell::new(0, k)).collect();
        assert_eq!(dbscan(&five, 7.0, 5).len(), 1);
        // A chain of cells 7 apart links; 8 apart does not.
        let chain: Vec<Cell> = (0..5).map(|k| Cell::new(0, 7 * k)).collect();
        assert_eq!(dbscan(&chain, 7.0, 2).len(), 1);
        let gaps: Vec<Cell> = (0..5).map(|k| Cell::new(0, 8 * k)).collect();
        assert!(dbscan(&gaps, 7.0, 2).is_empty());
    }

    #[test]
    fn markers_are_snapped_and_numbered_by_distance() {
        let topv = TopvNav::default();
        let mut pts = blob(Cell::new(40, 40), 5);
        pts.extend(blob(Cell::new(20, 20), 5));
        let frontier = {
            let mut f = blob(Cell::new(40, 40), 5);
            f.sort_unstable();
            f
        };
        // Navigable everywhere but the first blob's mean, which snaps one cell off.
        let navigable = |c: Cell| c != Cell::new(42, 42);
        let markers = key_area_markers(&topv, &pts, &frontier, Cell::new(0, 0), &[], navigable);
        assert_eq!(markers.len(), 2);
        assert_eq!(markers[0], (1, Cell::new(22, 22), 0));
        assert_eq!(markers[1].0, 2);
        assert_eq!(markers[1].2, 25);
        let m = markers[1].1;
        assert_eq!((m.r - 42).abs().max((m.c - 42).abs()), 1, "{m:?}");
        // Within 1 m of the agent, or of a dropped moving location, an area is not offered.
        let near = key_area_markers(&topv, &pts, &frontier, Cell::new(15, 15), &[], navigable);
        assert_eq!(near.len(), 1);
        let dropped = [Cell::new(40, 45)];
        let left = key_area_markers(&topv, &pts, &frontier, Cell::new(0, 0), &dropped, navigable);
        assert_eq!(left, vec![(1, Cell::new(22, 22), 0)]);
    }

    #[test]
    fn the_position_score_is_a_gaussian_of_sigma_100_cells() {
        let g = Cell::new(0, 0);
        assert!((position_score(g, g, 100.0, false) - 1.0).abs() < 1e-6);
        let one_sigma = position_score(Cell::new(0, 100), g, 100.0, false);
        assert!((one_sigma - (-0.5f32).exp()).abs() < 1e-6);
        let literal = position_score(g, g, 100.0, true);
        assert!((literal - 1.0 / (2.0 * std::f32::consts::PI * 1e4)).abs() < 1e-9);
        // TGN: layout 0.5 vs 0.6, but the first marker lies at the predicted target.
        let markers = [(1, Cell::new(0, 0), 10), (2, Cell::new(0, 200), 10)];
        let layout = BTreeMap::from([(1, 0.5), (2, 0.6)]);
        let pick = |target, literal| {
            choose_marker(&marker_scores(&markers, &layout, target, 100.0, literal)).map(|m| m.0)
        };
        assert_eq!(pick(Some(g), false), Some(1));
        // Without TGN (no target), or with the literal factor, the layout decides.
        assert_eq!(pick(None, false), Some(2));
        assert_eq!(pick(Some(g), true), Some(2));
        // A marker the VLM left unscored counts layout 0.
        let scored = marker_scores(&markers, &BTreeMap::new(), Some(g), 100.0, false);
        assert!((scored[1].2 - (-2.0f32).exp()).abs() < 1e-6);
    }

    #[test]
    fn objects_are_shown_by_confidence_and_similarity() {
        let mut topv = TopvNav::default();
        topv.state.relevance = BTreeMap::from([(Category::Sink, 0.6), (Category::Sofa, -0.4)]);
        // Target always at conf ≥ 0: 0.6·1 ≥ 0.6.
        assert!(object_shown(&topv, Category::Toilet, Category::Toilet, 0.0));
        // Sink: s = 0.8, 0.48 + 0.4·conf ≥ 0.6 from conf 0.3.
        assert!(object_shown(&topv, Category::Sink, Category::Toilet, 0.31));
        assert!(!object_shown(&topv, Category::Sink, Category::Toilet, 0.29));
        // Sofa: s = 0.3, 0.18 + 0.4 = 0.58 < 0.6 even at conf 1.
        assert!(!object_shown(&topv, Category::Sofa, Category::Toilet, 1.0));
    }

    #[test]
    fn a_crop_is_centred_on_the_agent_and_clamped_to_the_map() {
        let full = GridWindow::centred(Cell::new(0, 0), 800);
        let d = DrawnMap::around(full, Cell::new(0, 0), 0.5);
        let c = d.window;
        assert_eq!((c.rows, c.r0, c.c0, d.px_per_cell), (400, -200, -200, 2));
        let edge = DrawnMap::around(full, Cell::new(-390, 390), 0.2).window;
        assert_eq!(
            (edge.r0, edge.c0 + edge.cols),
            (full.r0, full.c0 + full.cols)
        );
        // Ratio 1 is the full map at one pixel a cell.
        assert_eq!(
            DrawnMap::around(full, Cell::new(100, -50), 1.0),
            DrawnMap {
                window: full,
                px_per_cell: 1
            }
        );
        assert_eq!(d.cell_at([401.0, 3.0]), Cell::new(-199, 0));
    }
}
