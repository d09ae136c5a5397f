//! TopV-Nav's visual prompts and marker scores: the drawn map and its crop (DMS), the
//! objects worth showing, the DBSCAN key-area markers, TGN's position score, and the booking
//! of the map questions' answers (a zoom answer redraws the map for the layout question).

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::{AgentPose, Odometry, Trajectory};
use ferret_components::episode::{Episode, EpisodeEnded};
use ferret_components::grid::{Cell, GridWindow};
use ferret_components::maps::{ExploredMap, Frontiers, MapFrame, ObstacleMap, ValueLayers};
use ferret_components::vlm::TopViewMap;
use ferret_components::vlm::{ObjectRelevance, TopViewLayout, TopViewZoom};
use ferret_scenes::Category;

use super::{TopvNav, TopvState};
use crate::kit::cells::dbscan;
use crate::kit::requests::{Asker, Asking};
use crate::planning::disk;
use crate::vlm::topview::{TopViewSpec, draw_top_view};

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
/// Markers nearer the agent, or a dropped moving location, than this are not offered (cells;
/// 1 m, our choice): the planner's dilated goal would be reached already.
const MIN_MARKER_CELLS: i32 = 20;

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
pub fn paint_marker_scores(layers: &mut ValueLayers, scored: &[(u32, Cell, f32)]) {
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
pub fn object_shown(
    topv: &TopvNav,
    relevance: &BTreeMap<Category, f32>,
    (category, target): (Category, Category),
    confidence: f32,
) -> bool {
    let s = if category == target {
        1.0
    } else {
        (relevance.get(&category).copied().unwrap_or(0.0) + 1.0) / 2.0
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
pub fn draw_map(
    (topv, state): (&TopvNav, &TopvState),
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
        && let Some(g) = state.previous_target
    {
        let cross = (-4..=4)
            .flat_map(|k| [Cell::new(g.r + k, g.c + k), Cell::new(g.r + k, g.c - k)])
            .collect();
        areas.push((cross, PREVIOUS_TARGET_COLOUR));
    }
    let objects: &[(Category, Vec<Cell>)] = if topv.object_prompts {
        &state.objects
    } else {
        &[]
    };
    let markers: Vec<(u32, Cell, u32)> = state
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

/// The frontier-cluster cells (sorted) and the trajectory's cells, as the picture shows them.
pub fn frontier_and_path(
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

/// TopV-Nav's conversation with the VLM and the map its pictures are drawn from.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct TopvConversation {
    /// The agent.
    pub entity: Entity,
    /// Its parameters.
    pub topv: &'static TopvNav,
    /// Its state.
    pub state: &'static mut TopvState,
    /// The relevance slot.
    pub relevance: &'static mut Asking<ObjectRelevance>,
    /// The zoom slot.
    pub zoom: &'static mut Asking<TopViewZoom>,
    /// The layout slot.
    pub layout: &'static mut Asking<TopViewLayout>,
    /// The episode.
    pub episode: &'static Episode,
    /// Its steps.
    pub odometry: &'static Odometry,
    /// Its pose.
    pub pose: &'static AgentPose,
    /// Its path.
    pub trajectory: &'static Trajectory,
    /// Explored cells.
    pub explored: &'static ExploredMap,
    /// Obstacles.
    pub obstacle: &'static ObstacleMap,
    /// The map frame.
    pub frame: &'static MapFrame,
    /// Frontiers.
    pub frontiers: &'static Frontiers,
}

/// Books TopV-Nav's VLM answers (Reason, Read): the relevance table; a zoom ratio, after which
/// the layout question follows on the map redrawn at that scale.
pub fn read_topv_replies(mut agents: Query<TopvConversation, Without<EpisodeEnded>>) {
    for TopvConversationItem {
        entity,
        topv,
        mut state,
        mut relevance,
        mut zoom,
        mut layout,
        episode,
        odometry,
        pose,
        trajectory,
        explored,
        obstacle,
        frame,
        frontiers,
    } in &mut agents
    {
        if let Some(a) = relevance.take()
            && let Some(r) = a.answer
        {
            state.relevance = r;
        }
        let Some(a) = zoom.take() else {
            continue;
        };
        // A failed zoom keeps the full map.
        let ratio = a.answer.filter(|&r| r > 0.0 && r <= 1.0).unwrap_or(1.0);
        let agent = frame.0.cell_of(pose.position);
        let drawn = DrawnMap::around(topv.full_map(frame, trajectory), agent, ratio);
        let (frontier, path) = frontier_and_path(frontiers, trajectory, frame);
        let maps = (explored, obstacle, frame);
        let map = draw_map((topv, &state), maps, &frontier, &path, agent, drawn);
        let question = TopViewLayout {
            target: episode.spec.category,
            map,
        };
        layout.ask(Asker::new(entity, episode, odometry.steps), question);
        state.layout_map = Some(drawn);
    }
}
