//! An agent's own maps, built from its depth, pose and detections (METHODS.md §1.1–1.3).

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::grid::{Cell, GridFrame, TiledGrid};

/// How the explored layer is grown (METHODS.md §1.3).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ExploredMode {
    /// Projected points in the explored band, plus a disk around the agent (SemExp/PEANUT).
    #[default]
    PointSplat,
    /// VLFM's visibility cone: 2-D rays per depth column, cut at the measured depth.
    FogOfWar,
}

/// Mapping constants (METHODS.md §1.1, ferret defaults).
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
        }
    }
}

/// The agent's map frame: world ↔ cells, centred on its start.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct MapFrame(pub GridFrame);

/// Obstacle layer: cells where depth points fell in the obstacle band.
#[derive(Component, Clone, Default)]
pub struct ObstacleMap(pub TiledGrid<bool>);

/// Explored layer.
#[derive(Component, Clone, Default)]
pub struct ExploredMap(pub TiledGrid<bool>);

/// Per-frame point counts, kept between frames so no step allocates.
#[derive(Component, Clone, Default)]
pub struct MapScratch {
    /// (cell, obstacle points, explored points) of this frame.
    pub counts: Vec<(Cell, u16, u16)>,
}

/// Whether the maps changed in the last Map phase, and where (cell bounds), so frontier and
/// planning work can be skipped when nothing near them changed.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct MapChanges {
    /// Cells newly set this step.
    pub cells: u32,
    /// Bounding box of the change: (r0, r1, c0, c1) inclusive, when `cells > 0`.
    pub bounds: (i32, i32, i32, i32),
}

impl MapChanges {
    /// Records a changed cell.
    pub fn add(&mut self, cell: Cell) {
        self.bounds = if self.cells == 0 {
            (cell.r, cell.r, cell.c, cell.c)
        } else {
            let b = self.bounds;
            (
                b.0.min(cell.r),
                b.1.max(cell.r),
                b.2.min(cell.c),
                b.3.max(cell.c),
            )
        };
        self.cells += 1;
    }
}
