//! Local planning data (docs/METHODS.md §1.5–1.7): the goal a strategy hands the planner, collision
//! and visited layers, planner settings and state.

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::grid::{Cell, TiledGrid};

/// Cells the agent believed blocked after forward moves that did not get through (the only
/// collision layer under `CollisionRule::SemExp`, Stubborn's optimistic one under `TwoMaps`).
#[derive(Component, Clone, Default)]
pub struct CollisionMap(pub TiledGrid<bool>);

/// Stubborn's pessimistic collision layer: a wide block marked ahead on every collision
/// (docs/METHODS.md §1.6); present only under `CollisionRule::TwoMaps`.
#[derive(Component, Clone, Default)]
pub struct PessimisticCollisionMap(pub TiledGrid<bool>);

/// How collisions are marked (docs/METHODS.md §1.6).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum CollisionRule {
    /// One layer: width 1, +2 per stuck forward up to 5; from the 3rd stuck forward 5 × 4.
    #[default]
    SemExp,
    /// Stubborn: an optimistic layer (SemExp widths capped at 3, never the 5 × 4 block) and a
    /// pessimistic one (always 5 × 4 from 15 cm); plan on the pessimistic one, fall back to the
    /// optimistic one after a planning failure.
    TwoMaps,
}

/// When the visited path counts as traversable (docs/METHODS.md §1.7).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum VisitedRule {
    /// Always (SemExp, PEANUT).
    #[default]
    Always,
    /// The trajectory line, only while an obstacle or collision cell lies in the 5 × 5 cells
    /// around the agent (Stubborn; its window is offset by one cell, ours is centred).
    WhenHemmedIn,
    /// Never.
    Never,
}

/// Where the agent has been (docs/METHODS.md §1.2): the 5 × 5 cells around it each step, and the
/// trajectory line (Bresenham cells from each step's cell to the next).
#[derive(Component, Clone, Default)]
pub struct VisitedMap {
    /// 5 × 5 cells at every visited position (SemExp's visited layer).
    pub area: TiledGrid<bool>,
    /// The trajectory line through the visited cells (Stubborn's visited path).
    pub line: TiledGrid<bool>,
    /// The agent's cell at the last mark.
    pub last: Option<Cell>,
}

/// The long-term goal a strategy sets for the planner.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct NavGoal {
    /// Goal cells of the agent's map.
    pub cells: Vec<Cell>,
    /// STOP when the planner reaches them (an object goal); else just report arrival.
    pub stop_at_goal: bool,
    /// Bumped by the strategy whenever it changes the goal.
    pub version: u32,
}

impl NavGoal {
    /// Replaces the goal.
    pub fn set(&mut self, cells: Vec<Cell>, stop_at_goal: bool) {
        if cells != self.cells || stop_at_goal != self.stop_at_goal {
            self.cells = cells;
            self.stop_at_goal = stop_at_goal;
            self.version += 1;
        }
    }
}

/// Planner settings (docs/METHODS.md §1.5–1.7, SemExp defaults).
#[derive(Component, Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Side of the planning window around the agent (cells; SemExp 240).
    pub window_cells: i32,
    /// Obstacles are dilated by disk(k) before planning (SemExp 3, PEANUT 4).
    pub obstacle_disk: i32,
    /// Goal cells are dilated by disk(k) (SemExp 10 = 50 cm).
    pub goal_disk: i32,
    /// Look-ahead ring radius (cells; SemExp 5).
    pub step_cells: i32,
    /// The planner stops when the field at the agent is below this (cells; SemExp 5).
    pub stop_cells: f32,
    /// Turn when the short-term goal is further off the heading than this (degrees).
    pub turn_deg: f32,
    /// A forward that moved less than this counts as a collision (m; SemExp 0.20).
    pub collision_threshold_m: f32,
    /// When visited cells are traversable.
    pub visited: VisitedRule,
    /// Collision layers and how they are marked.
    pub collision: CollisionRule,
    /// Planning steps spent on the optimistic layer after the pessimistic one failed (Stubborn 20).
    pub optimistic_steps: u32,
    /// Brute-force untrap after this many consecutive blocked forwards (Stubborn 10, PEANUT 4).
    pub untrap_after: u32,
    /// Emit one extra MOVE_FORWARD before STOP (Stubborn, PEANUT).
    pub forward_before_stop: bool,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            window_cells: 240,
            obstacle_disk: 3,
            goal_disk: 10,
            step_cells: 5,
            stop_cells: 5.0,
            turn_deg: 15.0,
            collision_threshold_m: 0.20,
            visited: VisitedRule::Always,
            collision: CollisionRule::SemExp,
            optimistic_steps: 20,
            untrap_after: 10,
            forward_before_stop: false,
        }
    }
}

/// Planner state between steps: the cached distance field and the collision bookkeeping.
#[derive(Component, Clone, Debug, Default)]
pub struct PlannerState {
    /// The agent reached a goal that is not a stop goal (the strategy picks another).
    pub at_goal: bool,
    /// The goal is unreachable on the current map.
    pub unreachable: bool,
    /// Consecutive forwards that moved less than the collision threshold.
    pub stuck_forwards: u32,
    /// Current SemExp collision width (cells).
    pub collision_width: i32,
    /// Untrap episodes so far (their first turn alternates).
    pub untrap_episodes: u32,
    /// Whether the extra forward before STOP was taken.
    pub stop_armed: bool,
    /// Field distances from the goal over the window, cells (+∞ unreachable).
    pub field: Vec<f32>,
    /// (r0, c0) of the field's window.
    pub window_origin: (i32, i32),
    /// Goal version the field was computed for.
    pub field_goal_version: u32,
    /// Whether the field must be recomputed (maps changed in the window).
    pub dirty: bool,
    /// Fields marched afresh so far.
    pub replans: u32,
    /// Fields repaired (marched again only downstream of lost cells) so far.
    pub repairs: u32,
    /// The traversable window the field was last marched or repaired on.
    pub trav: Vec<bool>,
    /// (r0, c0) of that window.
    pub trav_origin: (i32, i32),
    /// The field's steepest-descent path from where the agent was when it was computed.
    pub path: Vec<Cell>,
    /// Planning steps left on the optimistic layer (`CollisionRule::TwoMaps`).
    pub optimistic_left: u32,
    /// Whether the field is on the optimistic layer.
    pub field_optimistic: bool,
    /// Distance up to which the field is complete (cells; +∞ when it was marched to the end).
    pub field_limit: f32,
    /// The last march on the pessimistic layer found the goal unreachable.
    pub pessimistic_failed: bool,
}
