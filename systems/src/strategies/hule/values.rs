//! HuLE-Nav's value maps (HuLE-Nav §3, eqs. 1–7): the object, trajectory and direction values
//! of a frontier waypoint, the long-term goal by eq. 7, and the observation points of eq. 6.

use ferret_components::agent::Trajectory;
use ferret_components::grid::{Cell, TiledGrid};
use ferret_components::maps::{SemanticMaps, ValueLayers};
use ferret_scenes::Category;

use super::{HuleNav, HuleState};
use crate::kit::cells::components;
use crate::kit::frontier_choice::PlanViewItem;
use crate::planning::line_cells;

/// Objects are components of a semantic layer with at least this many cells (§2.6, our choice).
const OBJECT_MIN_CELLS: usize = 5;
/// S_d at a waypoint no scan covered: the mean of scanned cells within this radius (cells).
const DIRECTION_NEAR_CELLS: i32 = 5;
/// Eq. 6: frontier centroids farther than this do not make an observation point (cells).
const SIGHT_CELLS: i32 = 100;
/// Observation points lie at least this far from every earlier one (cells; 2 m, our choice).
const OBSERVATION_SPACING_CELLS: i32 = 40;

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

/// The value terms of each reachable waypoint `(waypoint, FMM distance)`.
pub(super) fn value_terms(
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
