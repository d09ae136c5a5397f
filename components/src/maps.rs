//! An agent's own maps, built from its depth, pose and detections (docs/METHODS.md §1.1–1.3).

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::grid::{Cell, CellBounds, GridFrame, TILE, TiledGrid};

/// How the explored layer is grown (docs/METHODS.md §1.3).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ExploredMode {
    /// Projected points in the explored band, plus a disk around the agent (SemExp/PEANUT).
    #[default]
    PointSplat,
    /// VLFM's visibility cone: 2-D rays per depth column, cut at the measured depth.
    FogOfWar,
}

/// Mapping constants (docs/METHODS.md §1.1, ferret defaults).
#[derive(Component, Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct MappingConfig {
    /// Depth frames wider than this are sampled every `width / target` pixels (SemExp: 160).
    pub target_width: u32,
    /// Obstacle band above the floor under the agent, [lo, hi) (m).
    pub obstacle_band_m: (f32, f32),
    /// Explored band above the floor, [lo, hi) (m).
    pub explored_band_m: (f32, f32),
    /// Points per cell and frame that make an obstacle.
    pub obstacle_threshold: u16,
    /// Points per cell and frame that make a cell explored.
    pub explored_threshold: u16,
    /// Readings at or beyond this are "at max range" and skipped (m).
    pub max_reading_m: f32,
    /// Radius of the disk marked explored around the agent every step (cells; PEANUT: 5).
    pub agent_disk_cells: i32,
    /// Explored-area model.
    pub explored: ExploredMode,
    /// Side of the full map the frame is centred on (cells; SemExp 480).
    pub full_map_cells: i32,
    /// Detections below this confidence do not reach the semantic layers (SemExp: 0.9).
    pub semantic_confidence: f32,
    /// Points per cell and frame that make a semantic value of 1 (SemExp: 5).
    pub semantic_points: u16,
    /// Height band of semantic points, [lo, hi) (m); `None` = all heights (ferret default).
    pub semantic_band_m: Option<(f32, f32)>,
}

impl MappingConfig {
    /// The default mapping with VLFM's fog-of-war explored area (VLFM, Chain-of-Search).
    pub fn fog_of_war() -> MappingConfig {
        MappingConfig {
            explored: ExploredMode::FogOfWar,
            ..MappingConfig::default()
        }
    }
}

impl Default for MappingConfig {
    fn default() -> Self {
        MappingConfig {
            target_width: 160,
            obstacle_band_m: (0.25, 0.85),
            explored_band_m: (-0.40, 3.60),
            obstacle_threshold: 1,
            explored_threshold: 1,
            max_reading_m: 4.955,
            agent_disk_cells: 5,
            explored: ExploredMode::PointSplat,
            full_map_cells: 480,
            semantic_confidence: 0.9,
            semantic_points: 5,
            semantic_band_m: None,
        }
    }
}

/// The agent's map frame: world ↔ cells, centred on its start.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct MapFrame(pub GridFrame);

/// Obstacle layer: cells where depth points fell in the obstacle band.
#[derive(Component, Clone, Default)]
pub struct ObstacleMap(pub TiledGrid<bool>);

/// One point's bands packed for summing per cell in one add: the obstacle band in the low 16
/// bits, the explored band in the high 16 (a frame has fewer than 2¹⁶ points).
pub fn band_points(obstacle: bool, explored: bool) -> u32 {
    obstacle as u32 | (explored as u32) << 16
}

/// The obstacle-band points of a [`band_points`] sum.
pub fn obstacle_points(packed: u32) -> u16 {
    (packed & 0xffff) as u16
}

/// The explored-band points of a [`band_points`] sum.
pub fn explored_points(packed: u32) -> u16 {
    (packed >> 16) as u16
}

/// `bounds` grown to contain a span of cells (its first and last).
fn grow_by_span(bounds: Option<CellBounds>, (lo, hi): (Cell, Cell)) -> CellBounds {
    CellBounds::grown(Some(CellBounds::grown(bounds, lo)), hi)
}

/// The first and last cell of a tile row's set bits (bit k: column 64·`tc` + k), if any.
pub fn tile_row_span(r: i32, tc: i32, bits: u64) -> Option<(Cell, Cell)> {
    let c = tc * TILE;
    (bits != 0).then(|| {
        (
            Cell::new(r, c + bits.trailing_zeros() as i32),
            Cell::new(r, c + 63 - bits.leading_zeros() as i32),
        )
    })
}

/// Explored layer, with the bounds of what was ever marked.
#[derive(Component, Clone, Default)]
pub struct ExploredMap(pub TiledGrid<bool>, pub Option<CellBounds>);

impl ExploredMap {
    /// Marks a cell explored; returns whether it was new.
    pub fn mark(&mut self, cell: Cell) -> bool {
        if self.0.get(cell) {
            return false;
        }
        self.0.set(cell, true);
        self.1 = Some(CellBounds::grown(self.1, cell));
        true
    }

    /// Marks the cells of row `r` set in `bits` (bit k: column 64·`tc` + k, see
    /// [`TiledGrid::set_tile_row`]); returns the bits that were new.
    pub fn mark_tile_row(&mut self, r: i32, tc: i32, bits: u64) -> u64 {
        let new = self.0.set_tile_row(r, tc, bits);
        if let Some(span) = tile_row_span(r, tc, new) {
            self.1 = Some(grow_by_span(self.1, span));
        }
        new
    }

    /// Bounds of the explored cells, if any.
    pub fn bounds(&self) -> Option<CellBounds> {
        self.1
    }
}

/// Per-category semantic layers: value = 255 · min(1, points / semantic_points), max-fused.
#[derive(Component, Clone, Default)]
pub struct SemanticMaps {
    /// The categories mapped, one layer each.
    pub classes: Vec<ferret_scenes::Category>,
    /// Layers, in `classes` order.
    pub layers: Vec<TiledGrid<u8>>,
}

impl SemanticMaps {
    /// Empty layers for these categories.
    pub fn new(classes: &[ferret_scenes::Category]) -> SemanticMaps {
        SemanticMaps {
            classes: classes.to_vec(),
            layers: classes.iter().map(|_| TiledGrid::new()).collect(),
        }
    }

    /// The layer of a category, if mapped.
    pub fn layer(&self, category: ferret_scenes::Category) -> Option<&TiledGrid<u8>> {
        self.classes
            .iter()
            .position(|&c| c == category)
            .map(|i| &self.layers[i])
    }
}

/// Per-frame point counts, kept between frames so no step allocates.
#[derive(Component, Clone, Default)]
pub struct MapScratch {
    /// Per sampled depth column, the camera-frame part of its rays (forward + right·x), as
    /// x, y and z arrays so the per-row pass runs on SIMD lanes.
    pub columns: [Vec<f32>; 3],
    /// One row's sampled depths (m).
    pub row_depth: Vec<f32>,
    /// Height over the floor (m) of each sample of the row being projected.
    pub row_height: Vec<f32>,
    /// Map cell of each sample of the row being projected.
    pub row_cell: Vec<Cell>,
    /// Per sample of the row being projected, its bands as [`band_points`] (0 or 1 each).
    pub row_points: Vec<u32>,
    /// (cell, [`band_points`]) of each of this frame's banded points.
    pub counts: Vec<(Cell, u32)>,
    /// Per cell, the [`band_points`] summed, over the bounds of this frame's points, row-major
    /// (reused between frames).
    pub dense: Vec<u32>,
    /// (cell, semantic layer index, points) of this frame's labelled points, one entry per
    /// run of neighbouring samples in one cell and layer.
    pub semantic: Vec<(Cell, u8, u16)>,
    /// Per semantic layer, the points per cell over the bounds of this frame's labelled
    /// points (layer-major, then row-major).
    pub dense_semantic: Vec<u16>,
    /// One row's semantic values, before max-fusion.
    pub row_values: Vec<u8>,
    /// Per detection label (index 0: no detection), the semantic layer its pixels go to
    /// (`u8::MAX`: none, for its category or its confidence).
    pub label_layer: Vec<u8>,
    /// (detection label, cell) of every detected pixel this frame, any confidence.
    pub detected: Vec<(u16, Cell)>,
}

/// Whether the maps changed in the last Map phase, and where (cell bounds), so frontier and
/// planning work can be skipped when nothing near them changed.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct MapChanges {
    /// Cells newly set this step.
    pub cells: u32,
    /// Bounds of the change, when `cells > 0`.
    pub bounds: CellBounds,
    /// Of those, obstacle cells (what changes traversability).
    pub obstacle_cells: u32,
    /// Bounding box of the obstacle changes, when `obstacle_cells > 0`.
    pub obstacle_bounds: CellBounds,
}

impl MapChanges {
    /// Records a new obstacle cell (also counted as a change).
    pub fn add_obstacle(&mut self, cell: Cell) {
        self.obstacle_bounds = CellBounds::grown(
            (self.obstacle_cells > 0).then_some(self.obstacle_bounds),
            cell,
        );
        self.obstacle_cells += 1;
        self.add(cell);
    }

    /// Records a changed cell.
    pub fn add(&mut self, cell: Cell) {
        self.bounds = CellBounds::grown((self.cells > 0).then_some(self.bounds), cell);
        self.cells += 1;
    }

    /// Records the new cells of a tile row (bit k: column 64·`tc` + k).
    pub fn add_tile_row(&mut self, r: i32, tc: i32, bits: u64) {
        if let Some(span) = tile_row_span(r, tc, bits) {
            self.bounds = grow_by_span((self.cells > 0).then_some(self.bounds), span);
            self.cells += bits.count_ones();
        }
    }

    /// Records the new obstacle cells of a tile row (also counted as changes).
    pub fn add_obstacle_tile_row(&mut self, r: i32, tc: i32, bits: u64) {
        if let Some(span) = tile_row_span(r, tc, bits) {
            let before = (self.obstacle_cells > 0).then_some(self.obstacle_bounds);
            self.obstacle_bounds = grow_by_span(before, span);
            self.obstacle_cells += bits.count_ones();
            self.add_tile_row(r, tc, bits);
        }
    }
}

/// A strategy's value map on the agent's map grid: a value in [0, 1] and its weight per cell —
/// the fused confidence (VLFM, Chain-of-Search), the number of readings averaged (HuLE-Nav's
/// direction map) or 1 where a score was painted (TopV-Nav's markers).
#[derive(Component, Clone, Default)]
pub struct ValueLayers {
    /// Fused value.
    pub value: TiledGrid<f32>,
    /// Confidence of the fused value.
    pub confidence: TiledGrid<f32>,
}

/// How a view's confidence falls off with a cell's angle θ off the heading (inside the view).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConeConfidence {
    /// 0.25 + 0.75·cos²((θ / (hfov/2))·π/2) (VLFM, docs/METHODS.md §2.4).
    #[default]
    VlfmCos2,
    /// cos²((π/2)·θ / (hfov/2)): 1 on the heading, 0 at the edge (CoS eq. 3).
    Cos2,
    /// 1 everywhere in the view (CoS ablation "w/o confidence map, averaged").
    Uniform,
}

/// How a new reading is fused into a value-map cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValueFusion {
    /// Confidence-weighted, but a reading under 0.35 confidence never lowers a better-seen
    /// cell (VLFM, docs/METHODS.md §2.4 step 4).
    #[default]
    Vlfm,
    /// Confidence-weighted, every reading (CoS eqs. 2 and 4).
    Weighted,
    /// Replace when the new confidence is higher.
    MaxConfidence,
}

/// The map categories of L3MVN and HuLE-Nav that ferret has (docs/METHODS.md §2.6 table).
pub const MAP_CATEGORIES: [ferret_scenes::Category; 17] = [
    ferret_scenes::Category::Chair,
    ferret_scenes::Category::Sofa,
    ferret_scenes::Category::Plant,
    ferret_scenes::Category::Bed,
    ferret_scenes::Category::Toilet,
    ferret_scenes::Category::TvMonitor,
    ferret_scenes::Category::Bathtub,
    ferret_scenes::Category::Shower,
    ferret_scenes::Category::Fireplace,
    ferret_scenes::Category::Refrigerator,
    ferret_scenes::Category::Oven,
    ferret_scenes::Category::Microwave,
    ferret_scenes::Category::Washer,
    ferret_scenes::Category::Towel,
    ferret_scenes::Category::Sink,
    ferret_scenes::Category::ChestOfDrawers,
    ferret_scenes::Category::Table,
];

/// An agent whose value map is fed by a view-score request every step: the rules, and the
/// pose the question in flight was asked from (the question itself waits in the agent's
/// view-score slot).
#[derive(Component, Clone, Debug, Default)]
pub struct ViewScoring {
    /// Confidence across the view.
    pub confidence: ConeConfidence,
    /// Fusion into the layers.
    pub fusion: ValueFusion,
    /// The agent's pose when it asked the question in flight.
    pub asked_from: Option<crate::agent::AgentPose>,
}

/// One frontier cluster (docs/METHODS.md §1.4).
#[derive(Clone, Debug, PartialEq)]
pub struct FrontierCluster {
    /// Frontier cells in the cluster.
    pub cells: u32,
    /// Mean of its cell centres, world `(x, z)` (m).
    pub centroid: glam::Vec2,
    /// The cluster's cell nearest to its centroid (the centroid itself may be off-frontier).
    pub waypoint: Cell,
    /// The arc-length midpoint: the cell halfway along the cluster between its two ends.
    pub midpoint: Cell,
    /// Its cells, row-major.
    pub members: Vec<Cell>,
}

/// The agent's current frontier clusters, largest first, and the frontier cells they come
/// from (kept so that a change re-derives only the clusters near it).
#[derive(Component, Clone, Default)]
pub struct Frontiers {
    /// Clusters of at least `FrontierConfig::min_cells` cells.
    pub clusters: Vec<FrontierCluster>,
    /// Every frontier cell, clustered or not.
    pub layer: TiledGrid<bool>,
    /// Times the clusters were updated (they are only when the maps changed).
    pub recomputed: u32,
    /// Waypoints the planner reached while their frontier stayed (behind furniture, say):
    /// going there again would only turn the agent on the spot.
    pub reached: Vec<Cell>,
}

/// Frontier extraction settings (docs/METHODS.md §1.4, ferret default).
#[derive(Component, Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct FrontierConfig {
    /// Closing of the explored layer before outlining (cells, odd).
    pub close_explored: i32,
    /// Obstacle dilation removed from free space (cells, odd).
    pub dilate_obstacle: i32,
    /// Smallest cluster kept (cells).
    pub min_cells: u32,
}

impl Default for FrontierConfig {
    fn default() -> Self {
        FrontierConfig {
            close_explored: 5,
            dilate_obstacle: 3,
            min_cells: 5,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tile_row_marks_grow_the_bounds_and_counts_like_single_cells() {
        let (mut by_row, mut by_cell) = (ExploredMap::default(), ExploredMap::default());
        let (mut rows, mut cells) = (MapChanges::default(), MapChanges::default());
        by_cell.mark(Cell::new(7, -60));
        by_row.mark(Cell::new(7, -60));
        // Tile column −1 is columns −64..−1: bits 3, 4 and 40 are columns −61, −60 and −24.
        let new = by_row.mark_tile_row(7, -1, 1 << 3 | 1 << 4 | 1 << 40);
        assert_eq!(new, 1 << 3 | 1 << 40, "column −60 was already explored");
        rows.add_obstacle_tile_row(7, -1, new);
        for c in [-61, -24] {
            assert!(by_cell.mark(Cell::new(7, c)));
            cells.add_obstacle(Cell::new(7, c));
        }
        assert_eq!(rows, cells);
        assert_eq!(by_row.bounds(), by_cell.bounds());
        assert_eq!(
            rows.bounds,
            CellBounds {
                r0: 7,
                r1: 7,
                c0: -61,
                c1: -24
            }
        );
        assert_eq!((rows.cells, rows.obstacle_cells), (2, 2));
        assert!(by_row.0.get(Cell::new(7, -24)) && !by_row.0.get(Cell::new(7, -25)));
        assert_eq!(tile_row_span(0, 0, 0), None);
    }
}
