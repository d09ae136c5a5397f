//! Plan: the local planner (METHODS.md §1.5–1.7). A fast-marching field from the strategy's
//! goal over the traversable part of a window of the agent's map, SemExp's ring look-ahead with
//! the 1.5× rule and the 15° turn rule, collision marking, the visited path and the untrap mode.
//! Fields are recomputed only when the goal, the window or the maps inside it changed.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::agent::{Action, AgentPose, AwaitingVlm, NextAction, Odometry};
use ferret_components::episode::EpisodeEnded;
use ferret_components::grid::{Cell, GridFrame, GridWindow, TiledGrid};
use ferret_components::maps::{MapChanges, MapFrame, ObstacleMap};
use ferret_components::planning::{CollisionMap, NavGoal, PlannerConfig, PlannerState, VisitedMap};
use ferret_scenes::geodesic::march_from;
use glam::{Vec2, Vec3};

use crate::mapping::project_depth;
use crate::schedule::{Step, StepSet};

/// Adds collision/visited marking (Map) and the local planner (Plan).
pub struct PlannerPlugin;

impl Plugin for PlannerPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(
            Step,
            mark_visited_and_collisions
                .in_set(StepSet::Map)
                .after(project_depth),
        );
        app.add_systems(Step, plan_local_path.in_set(StepSet::Plan));
    }
}

/// The components a planning strategy inserts on its agent.
pub fn planner_components(config: PlannerConfig) -> impl Bundle {
    (
        config,
        CollisionMap::default(),
        VisitedMap::default(),
        NavGoal::default(),
        PlannerState::default(),
    )
}

/// Offsets of disk(k): Δr² + Δc² ≤ k² (METHODS.md §0).
pub fn disk(k: i32) -> Vec<(i32, i32)> {
    (-k..=k)
        .flat_map(|dr| (-k..=k).map(move |dc| (dr, dc)))
        .filter(|(dr, dc)| dr * dr + dc * dc <= k * k)
        .collect()
}

/// Traversable cells of a window: ¬dilate(obstacle, disk(k)) minus collision cells, visited
/// cells free when the config says so, and the 3 × 3 cells at the agent always free.
pub fn traversable(
    window: GridWindow,
    obstacle: &TiledGrid<bool>,
    collision: &TiledGrid<bool>,
    visited: &TiledGrid<bool>,
    config: &PlannerConfig,
    agent: Cell,
) -> Vec<bool> {
    let mut trav = vec![true; window.area()];
    let k = config.obstacle_disk;
    let stamp = disk(k);
    // Obstacles just outside the window still block cells inside it once dilated.
    let grown = GridWindow {
        r0: window.r0 - k,
        c0: window.c0 - k,
        rows: window.rows + 2 * k,
        cols: window.cols + 2 * k,
    };
    obstacle.for_each_in_window(&grown, |cell, v| {
        if v {
            for &(dr, dc) in &stamp {
                if let Some(i) = window.index(Cell::new(cell.r + dr, cell.c + dc)) {
                    trav[i] = false;
                }
            }
        }
    });
    collision.for_each_in_window(&window, |cell, v| {
        if v && let Some(i) = window.index(cell) {
            trav[i] = false;
        }
    });
    if config.visited_free {
        visited.for_each_in_window(&window, |cell, v| {
            if v && let Some(i) = window.index(cell) {
                trav[i] = true;
            }
        });
    }
    for dr in -1..=1 {
        for dc in -1..=1 {
            if let Some(i) = window.index(Cell::new(agent.r + dr, agent.c + dc)) {
                trav[i] = true;
            }
        }
    }
    trav
}

/// Distance in cells from the goal (dilated by disk(k)) over the traversable window; with
/// `until = (cell, margin)` only out to `margin` cells beyond `cell`'s distance.
pub fn goal_field(
    window: GridWindow,
    trav: &[bool],
    goal: &[Cell],
    goal_disk: i32,
    until: Option<(Cell, f32)>,
) -> Vec<f32> {
    let stamp = disk(goal_disk);
    let mut seeds = Vec::new();
    for g in goal {
        for &(dr, dc) in &stamp {
            if let Some(i) = window.index(Cell::new(g.r + dr, g.c + dc))
                && trav[i]
            {
                seeds.push((i, 0.0));
            }
        }
    }
    seeds.sort_unstable_by_key(|s| s.0);
    seeds.dedup_by_key(|s| s.0);
    let until = until.and_then(|(c, m)| window.index(c).map(|k| (k, m)));
    march_from(
        window.cols as usize,
        window.rows as usize,
        1.0,
        trav,
        &seeds,
        until,
    )
}

/// Recomputes the planner's field for the goal, out to a few look-ahead rings past the agent.
#[allow(clippy::too_many_arguments)]
fn march_field(
    window: GridWindow,
    obstacle: &ObstacleMap,
    collision: &CollisionMap,
    visited: &VisitedMap,
    config: &PlannerConfig,
    goal: &NavGoal,
    agent: Cell,
    state: &mut PlannerState,
) {
    let trav = traversable(window, &obstacle.0, &collision.0, &visited.0, config, agent);
    let margin = 4.0 * config.step_cells as f32;
    state.field = goal_field(
        window,
        &trav,
        &goal.cells,
        config.goal_disk,
        Some((agent, margin)),
    );
    state.field_goal_version = goal.version;
    state.dirty = false;
    state.replans += 1;
}

/// Signed angle from heading `yaw` to the floor-plane vector `d`, left positive (METHODS.md §0).
pub fn signed_angle(yaw: f32, d: Vec2) -> f32 {
    let f = Vec2::new(-yaw.sin(), -yaw.cos());
    (f.y * d.x - f.x * d.y).atan2(f.dot(d))
}

/// Marks the visited 5 × 5 and, after a forward that moved less than the threshold, the
/// SemExp collision cells ahead of the agent (METHODS.md §1.6).
#[allow(clippy::type_complexity)]
pub fn mark_visited_and_collisions(
    mut agents: Query<
        (
            &MapFrame,
            &AgentPose,
            &Odometry,
            &PlannerConfig,
            &mut VisitedMap,
            &mut CollisionMap,
            &mut PlannerState,
        ),
        Without<EpisodeEnded>,
    >,
) {
    agents.par_iter_mut().for_each(
        |(frame, pose, odometry, config, mut visited, mut collision, mut state)| {
            let at = frame.0.cell_of(pose.position);
            for dr in -2..=2 {
                for dc in -2..=2 {
                    visited.0.set(Cell::new(at.r + dr, at.c + dc), true);
                }
            }
            if odometry.last_action != Some(Action::MoveForward) || odometry.steps == 0 {
                return;
            }
            if odometry.last_moved_m >= config.collision_threshold_m {
                if state.stuck_forwards >= config.untrap_after {
                    // An untrap episode ended: the next one starts turning the other way.
                    state.untrap_episodes += 1;
                }
                state.stuck_forwards = 0;
                state.collision_width = 1;
                return;
            }
            state.stuck_forwards += 1;
            let (width, length, buffer) = if state.stuck_forwards >= 3 {
                (5, 4, 3)
            } else {
                state.collision_width = if state.stuck_forwards == 1 {
                    1
                } else {
                    (state.collision_width + 2).min(5)
                };
                (state.collision_width, 2, 4)
            };
            let f = pose.forward();
            let right = Vec3::new(-f.z, 0.0, f.x);
            for i in 0..length {
                for j in 0..width {
                    let p = pose.position
                        + (f * (i + buffer) as f32 + right * (j - width / 2) as f32)
                            * frame.0.cell_m;
                    collision.0.set(frame.0.cell_of(p), true);
                }
            }
            state.dirty = true;
        },
    );
}

/// Cells from the window border at which the window is re-centred.
const RECENTRE_MARGIN: i32 = 40;

/// Turns the strategy's goal into the next action, for agents whose strategy left it open.
#[allow(clippy::type_complexity)]
pub fn plan_local_path(
    mut agents: Query<
        (
            &MapFrame,
            &AgentPose,
            &ObstacleMap,
            &CollisionMap,
            &VisitedMap,
            &MapChanges,
            &PlannerConfig,
            &NavGoal,
            &Odometry,
            &mut PlannerState,
            &mut NextAction,
        ),
        (Without<AwaitingVlm>, Without<EpisodeEnded>),
    >,
) {
    agents.par_iter_mut().for_each(
        |(
            frame,
            pose,
            obstacle,
            collision,
            visited,
            changes,
            config,
            goal,
            odometry,
            mut state,
            mut next,
        )| {
            if next.0.is_some() || goal.cells.is_empty() {
                return;
            }
            next.0 = Some(plan_step(
                &frame.0, pose, obstacle, collision, visited, changes, config, goal, odometry,
                &mut state,
            ));
        },
    );
}

/// One planner decision (also used directly by strategies that plan to several goals).
#[allow(clippy::too_many_arguments)]
pub fn plan_step(
    frame: &GridFrame,
    pose: &AgentPose,
    obstacle: &ObstacleMap,
    collision: &CollisionMap,
    visited: &VisitedMap,
    changes: &MapChanges,
    config: &PlannerConfig,
    goal: &NavGoal,
    odometry: &Odometry,
    state: &mut PlannerState,
) -> Action {
    // Brute-force untrap (§1.7): alternate forward and turns while stuck.
    if state.stuck_forwards >= config.untrap_after {
        if odometry.last_action == Some(Action::MoveForward) {
            let left = (state.untrap_episodes + state.stuck_forwards).is_multiple_of(2);
            return if left {
                Action::TurnLeft
            } else {
                Action::TurnRight
            };
        }
        return Action::MoveForward;
    }
    let agent = frame.cell_of(pose.position);
    let mut window = GridWindow {
        r0: state.window_origin.0,
        c0: state.window_origin.1,
        rows: config.window_cells,
        cols: config.window_cells,
    };
    let near_border = |w: &GridWindow| {
        agent.r - w.r0 < RECENTRE_MARGIN
            || agent.c - w.c0 < RECENTRE_MARGIN
            || w.r0 + w.rows - agent.r < RECENTRE_MARGIN
            || w.c0 + w.cols - agent.c < RECENTRE_MARGIN
    };
    if state.field.is_empty() || near_border(&window) {
        window = GridWindow::centred(agent, config.window_cells);
        state.window_origin = (window.r0, window.c0);
        state.dirty = true;
    }
    // Only obstacles change what is traversable (collisions set `dirty` where they are marked).
    if changes.obstacle_cells > 0 {
        if window.overlaps(changes.obstacle_bounds) {
            state.dirty = true;
        }
    }
    let marched = state.dirty || state.field_goal_version != goal.version;
    if marched {
        march_field(
            window, obstacle, collision, visited, config, goal, agent, state,
        );
    }
    let Some(here_k) = window.index(agent) else {
        return Action::TurnLeft;
    };
    if !state.field[here_k].is_finite() && !marched {
        // The cached field stops a few rings past where the agent was: march again before
        // calling the goal unreachable.
        march_field(
            window, obstacle, collision, visited, config, goal, agent, state,
        );
    }
    let here = state.field[here_k];
    state.unreachable = !here.is_finite();
    state.at_goal = false;
    if here < config.stop_cells {
        if !goal.stop_at_goal {
            state.at_goal = true;
            return Action::TurnLeft;
        }
        if config.forward_before_stop && !state.stop_armed {
            state.stop_armed = true;
            return Action::MoveForward;
        }
        return Action::Stop;
    }
    if state.unreachable {
        return Action::TurnLeft;
    }
    // Ring look-ahead at radius s around the agent's sub-cell position.
    let s = config.step_cells as f32;
    let pos = (Vec2::new(pose.position.x, pose.position.z) - frame.origin) / frame.cell_m;
    let mut best: Option<(f32, Cell)> = None;
    for dr in -config.step_cells..=config.step_cells {
        for dc in -config.step_cells..=config.step_cells {
            let q = Cell::new(agent.r + dr, agent.c + dc);
            let rho = (Vec2::new(q.c as f32 + 0.5, q.r as f32 + 0.5) - pos).length();
            if !((s - 1.0) * (s - 1.0) < rho * rho && rho * rho <= s * s) {
                continue;
            }
            let Some(k) = window.index(q) else { continue };
            let mut delta = state.field[k] - here;
            if !delta.is_finite() {
                continue;
            }
            // The 1.5× rule: a drop faster than 1.5 cells per cell travelled is a shortcut
            // through something the field does not know about.
            if delta / rho.max(5.0) < -1.5 {
                delta = 1.0;
            }
            if best.is_none_or(|b| delta < b.0) {
                best = Some((delta, q));
            }
        }
    }
    let Some((_, stg)) = best else {
        return Action::TurnLeft;
    };
    let d = frame.centre_xz(stg) - Vec2::new(pose.position.x, pose.position.z);
    let phi = signed_angle(pose.yaw, d).to_degrees();
    if phi > config.turn_deg {
        Action::TurnLeft
    } else if phi < -config.turn_deg {
        Action::TurnRight
    } else {
        Action::MoveForward
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_field_goes_around_a_wall() {
        // A wall across the middle of a 60 × 60 window with a gap at its right end.
        let window = GridWindow {
            r0: 0,
            c0: 0,
            rows: 60,
            cols: 60,
        };
        let mut obstacle = TiledGrid::new();
        for c in 0..50 {
            obstacle.set(Cell::new(30, c), true);
        }
        let config = PlannerConfig {
            obstacle_disk: 1,
            ..PlannerConfig::default()
        };
        let empty = TiledGrid::new();
        let trav = traversable(
            window,
            &obstacle,
            &empty,
            &empty,
            &config,
            Cell::new(45, 10),
        );
        let field = goal_field(window, &trav, &[Cell::new(10, 10)], 0, None);
        let d = field[window.index(Cell::new(45, 10)).unwrap()];
        // Around the wall's end at column 51: ≈ |(45,10)→(30,51)| + |(30,51)→(10,10)| cells.
        let around =
            ((15f32).powi(2) + 41f32.powi(2)).sqrt() + (20f32.powi(2) + 41f32.powi(2)).sqrt();
        assert!(
            d > 80.0 && (d - around).abs() / around < 0.06,
            "{d} vs {around}"
        );
        assert!(
            !field[window.index(Cell::new(30, 20)).unwrap()].is_finite(),
            "the wall itself"
        );
    }

    #[test]
    fn signed_angle_is_left_positive() {
        // Facing −Z (yaw 0): −X is 90° to the left, +X 90° to the right.
        assert!((signed_angle(0.0, Vec2::new(-1.0, 0.0)).to_degrees() - 90.0).abs() < 1e-4);
        assert!((signed_angle(0.0, Vec2::new(1.0, 0.0)).to_degrees() + 90.0).abs() < 1e-4);
        assert!(signed_angle(0.0, Vec2::new(0.0, -1.0)).abs() < 1e-6);
    }
}
