//! Built-in strategies, each a plugin: `random`, `oracle` (the check on the whole chain),
//! `fbe` (frontier-based exploration on the agent's own maps), `fbe_verify`, `stubborn` (Luo
//! et al. 2022), `vlfm` (VLFM-like value-map exploration), `chain_of_search` and `l3mvn`
//! (L3MVN-like frontier scoring by the objects near each frontier), `hule_nav` (HuLE-Nav's
//! multi-dimensional semantic value map) and `topv_nav` (TopV-Nav's top-view map prompts).

mod cos;
mod fbe;
mod hule;
mod l3mvn;
mod oracle;
mod random;
mod stubborn;
mod topv;
mod vlfm;

pub use cos::{
    ChainOfSearch, ChainOfSearchPlugin, FrontierScore, choose_destination, decide_cos,
    frontier_score, nearest_quarter_centroid, verify_cos_candidate,
};
pub use fbe::{Fbe, FbePlugin, decide_fbe, verify_fbe_target};
pub use hule::{
    HuleNav, HuleNavPlugin, HuleState, HuleTerms, Scan, add_direction_score, ask_hule_queries,
    choose_long_term_goal, decide_hule_nav, direction_value, is_observation_point, object_value,
    read_hule_replies, trajectory_value,
};
pub use l3mvn::{
    L3mvn, L3mvnPlugin, MAP_CATEGORIES, ask_relevance_l3mvn, choose_l3mvn, decide_l3mvn,
    frontier_text_score, objects_near, read_relevance_l3mvn,
};
pub use oracle::{Oracle, OraclePlugin, decide_oracle};
pub use random::{RandomPlugin, RandomWalker, decide_random};
pub use stubborn::{
    Identification, Stubborn, StubbornIdentifier, StubbornPlugin, StubbornSamples,
    accumulate_stubborn_evidence, decide_stubborn, label_stubborn_candidates, load_classifier,
};
pub use topv::{
    DrawnMap, TopvNav, TopvNavPlugin, TopvState, ZOOM_RATIOS, ask_topv_queries, choose_marker,
    dbscan, decide_topv_nav, key_area_markers, marker_scores, object_shown, position_score,
    read_topv_replies,
};
pub use vlfm::{Vlfm, VlfmPlugin, choose_frontier, decide_vlfm, frontier_value};

use std::sync::Arc;

use bevy_ecs::prelude::{Commands, Entity, Query};
use bevy_ecs::world::EntityWorldMut;
use ferret_components::agent::AgentPose;
use ferret_components::episode::Episode;
use ferret_components::grid::{Cell, GridFrame, GridWindow, TiledGrid};
use ferret_components::maps::{Frontiers, MapScratch, MappingConfig, SemanticMaps};
use ferret_components::objects::KnownObjects;
use ferret_components::perception::{Detections, Detector, DetectorProfile};
use ferret_components::planning::{NavGoal, PlannerConfig, PlannerState};
use ferret_components::sensors::{DepthFrame, RgbFrame, RgbRequest, SemanticFrame, SuiteCamera};
use ferret_components::vlm::{VlmAnswer, VlmReply};
use ferret_scenes::Category;
use glam::Vec2;

use crate::mapping::map_components;

/// Frontiers nearer than this by FMM are skipped (cells; METHODS.md §1.4: 0.5 m).
const MIN_FRONTIER_CELLS: f32 = 10.0;
/// A chosen frontier is still there while a frontier waypoint lies within this many cells of
/// it (0.5 m): waypoints shift by a few cells whenever the map grows.
const STILL_THERE_CELLS: i32 = 10;
/// Point goal: STOP closer than this (m, VLFM `pointnav_stop_radius`, METHODS.md §1.8).
const POINT_GOAL_STOP_M: f32 = 0.9;
/// Detections of COCO classes count from this confidence (METHODS.md §1.8, YOLOv7).
const COCO_CONFIDENCE: f32 = 0.8;
/// Cells within this of a rejected candidate's centre are no longer the target (m; our
/// choice: a re-detection farther away may be verified again, METHODS.md §2.6).
const REJECTED_RADIUS_M: f32 = 1.0;

/// A detector by profile name, or the error naming the field.
fn detector(name: &str) -> Result<Detector, String> {
    DetectorProfile::builtin(name)
        .map(|p| Detector(Arc::new(p)))
        .ok_or_else(|| format!("detector: unknown profile `{name}` (known: ground_truth, noisy)"))
}

/// Inserts what the detector-driven map strategies stand on: the suite camera with depth and
/// semantic frames (and an RGB frame rendered every step when `rgb`), the named detector with
/// its detections and object beliefs, semantic layers for `classes` (the target's alone when
/// `None`) and the map layers with `mapping`.
fn insert_perception(
    agent: &mut EntityWorldMut,
    detector_name: &str,
    classes: Option<&[Category]>,
    mapping: MappingConfig,
    rgb: bool,
) -> Result<(), String> {
    let detector = detector(detector_name)?;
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
        rig,
        DepthFrame::default(),
        SemanticFrame::default(),
        detector,
        Detections::default(),
        KnownObjects::default(),
        SemanticMaps::new(classes.unwrap_or(&[target])),
    ));
    if rgb {
        agent.insert((RgbFrame::default(), RgbRequest));
    }
    agent.insert(map_components(start, mapping));
    Ok(())
}

/// The planner of the point-goal routine (VLFM, CoS). METHODS.md §1.8 plans to a disk(2) goal,
/// but a detected point lies on the object, inside the obstacles dilated by disk(3): disk(2)
/// would never reach free space, disk(3 + 2) does (our correction).
fn point_goal_planner() -> PlannerConfig {
    let planner = PlannerConfig::default();
    PlannerConfig {
        goal_disk: planner.obstacle_disk + 2,
        ..planner
    }
}

/// The target's points this frame: world (x, z) of the pixels of confident target detections,
/// away from rejected candidates.
fn detected_target_points(
    episode: &Episode,
    detections: &Detections,
    scratch: &MapScratch,
    frame: &GridFrame,
    rejected: &[Vec2],
) -> Vec<Vec2> {
    scratch
        .detected
        .iter()
        .filter(|(label, _)| {
            let d = detections.list[*label as usize - 1];
            d.category == episode.spec.category && d.confidence >= COCO_CONFIDENCE
        })
        .map(|(_, cell)| frame.centre_xz(*cell))
        .filter(|p| rejected.iter().all(|r| r.distance(*p) > REJECTED_RADIUS_M))
        .collect()
}

/// Whether `cell` is still there: within 0.5 m of one of `waypoints`.
fn still_there(waypoints: impl IntoIterator<Item = Cell>, cell: Cell) -> bool {
    waypoints
        .into_iter()
        .any(|w| w.distance_sq(cell) <= STILL_THERE_CELLS * STILL_THERE_CELLS)
}

/// Notes the exploration goal as reached when the planner arrived at it (a frontier strategy
/// about to choose again), so that [`unreached`] skips frontiers there from now on.
fn note_reached(frontiers: &mut Frontiers, goal: &NavGoal, state: &PlannerState) {
    if state.at_goal
        && !goal.stop_at_goal
        && let Some(&c) = goal.cells.first()
    {
        frontiers.reached.push(c);
    }
}

/// Whether a frontier waypoint is more than 0.5 m from every waypoint already reached.
fn unreached(frontiers: &Frontiers, waypoint: Cell) -> bool {
    !still_there(frontiers.reached.iter().copied(), waypoint)
}

/// The target's mapped cells in a window, away from rejected candidates (world `(x, z)`).
fn target_cells(
    semantic: &SemanticMaps,
    target: Category,
    window: &GridWindow,
    frame: &GridFrame,
    rejected: &[Vec2],
) -> Vec<Cell> {
    let mut cells = Vec::new();
    if let Some(layer) = semantic.layer(target) {
        layer.for_each_in_window(window, |c, v| {
            let p = frame.centre_xz(c);
            if v > 0 && rejected.iter().all(|r| r.distance(p) > REJECTED_RADIUS_M) {
                cells.push(c);
            }
        });
    }
    cells
}

/// The 8-connected components of a layer's set cells in a window (each row-major), in order of
/// their first cell; an object instance on a semantic layer is one component.
fn components(layer: &TiledGrid<u8>, window: &GridWindow) -> Vec<Vec<Cell>> {
    let mut cells = Vec::new();
    layer.for_each_in_window(window, |c, v| {
        if v > 0 {
            cells.push(c);
        }
    });
    components_of(cells)
}

/// The 8-connected components of a set of cells (each row-major), in order of their first cell.
fn components_of(mut cells: Vec<Cell>) -> Vec<Vec<Cell>> {
    cells.sort_unstable();
    cells.dedup();
    let mut seen = vec![false; cells.len()];
    let mut out = Vec::new();
    for start in 0..cells.len() {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        let mut comp = vec![cells[start]];
        let mut i = 0;
        while i < comp.len() {
            let at = comp[i];
            i += 1;
            for dr in -1..=1 {
                for dc in -1..=1 {
                    if let Ok(j) = cells.binary_search(&Cell::new(at.r + dr, at.c + dc))
                        && !seen[j]
                    {
                        seen[j] = true;
                        comp.push(cells[j]);
                    }
                }
            }
        }
        comp.sort_unstable();
        out.push(comp);
    }
    out
}

/// The largest of some components (the first of equals; empty if none).
fn largest(components: Vec<Vec<Cell>>) -> Vec<Cell> {
    components.into_iter().fold(
        Vec::new(),
        |best, c| if c.len() > best.len() { c } else { best },
    )
}

/// The largest 8-connected component of a layer's set cells in a window (the first of equals).
fn largest_component(layer: &TiledGrid<u8>, window: &GridWindow) -> Vec<Cell> {
    largest(components(layer, window))
}

/// The answer to `request` once its reply is in (`None` inside for a failed call), despawning
/// the request; `None` while it is still out or when nothing was asked.
fn take_reply(
    commands: &mut Commands,
    replies: &Query<&VlmReply>,
    request: Option<Entity>,
) -> Option<Option<VlmAnswer>> {
    let request = request?;
    let reply = replies.get(request).ok()?;
    commands.entity(request).despawn();
    Some(reply.answer.clone())
}
