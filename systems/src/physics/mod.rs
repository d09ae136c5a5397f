//! Act: physics applies each agent's action (docs/TASK.md §1.2): forward 0.25 m without sliding,
//! turns and tilts, the collision flag, step and path accounting.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::Stepping;
use ferret_components::agent::{
    Action, AgentPose, Body, CameraPitch, NextAction, Odometry, Trajectory,
};
use ferret_components::episode::{Episode, TaskConfig};
use ferret_components::scene_library::SceneLibrary;
use ferret_scenes::SceneGeometry;
use glam::Vec3;

use crate::schedule::{Step, StepSet, agent_batches};
use crate::sense::wrap_angle;

/// Adds the Act system.
pub struct PhysicsPlugin;

impl Plugin for PhysicsPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Step, apply_actions.in_set(StepSet::Act));
    }
}

/// Sampling step of the grid walk along a forward move before bisection (m).
const WALK_STEP_M: f32 = 0.01;
/// Back-off from the first non-navigable point (m), docs/TASK.md §1.2.
const BACK_OFF_M: f32 = 1e-3;

/// Where a forward move of `distance_m` along the unit floor-plane `dir` ends: at the first
/// point the segment leaves the navigable region or the body touches a collider, backed off;
/// height follows the floor under the end. Returns the end and whether the move was cut short.
pub fn forward_motion(
    geometry: &SceneGeometry,
    body: &Body,
    from: Vec3,
    dir: Vec3,
    distance_m: f32,
) -> (Vec3, bool) {
    let nav = &geometry.nav;
    let ok = |t: f32| nav.is_navigable(from + dir * t);
    // Grid: walk in small steps, then bisect the first crossing.
    let mut allowed = distance_m;
    let steps = (distance_m / WALK_STEP_M).ceil() as usize;
    for k in 1..=steps {
        let t = (k as f32 * WALK_STEP_M).min(distance_m);
        if !ok(t) {
            let (mut good, mut bad) = ((k - 1) as f32 * WALK_STEP_M, t);
            for _ in 0..12 {
                let mid = 0.5 * (good + bad);
                if ok(mid) { good = mid } else { bad = mid }
            }
            allowed = (bad - BACK_OFF_M).max(0.0);
            break;
        }
    }
    // Body: rapier's cylinder sweep against the static colliders, lifted by the step height.
    if let Some(colliders) = &geometry.colliders {
        let toi = colliders.sweep_cylinder(
            from,
            body.radius_m,
            body.height_m,
            geometry.body.max_step_m,
            dir * distance_m,
        );
        if toi < 1.0 {
            allowed = allowed.min((toi * distance_m - BACK_OFF_M).max(0.0));
        }
    }
    let mut end = from + dir * allowed;
    if let Some((i, j)) = nav.cell_of(end) {
        let y = nav.floor_y[nav.index(i, j)];
        if y.is_finite() {
            end.y = y;
        }
    }
    let wanted = distance_m * distance_m;
    let collided = (end - from).length_squared() + 1e-5 < wanted;
    (end, collided)
}

/// What `apply_actions` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct ApplyActionsQuery {
    episode: &'static Episode,
    body: &'static Body,
    pose: &'static mut AgentPose,
    pitch: &'static mut CameraPitch,
    next: &'static mut NextAction,
    odo: &'static mut Odometry,
    trajectory: &'static mut Trajectory,
}

/// Applies every ready agent's action; waiting agents and ended episodes are skipped.
pub fn apply_actions(
    library: Res<SceneLibrary>,
    task: Res<TaskConfig>,
    mut agents: Query<ApplyActionsQuery, Stepping>,
) {
    agents
        .par_iter_mut()
        .batching_strategy(agent_batches())
        .for_each(
            |ApplyActionsQueryItem {
                 episode,
                 body,
                 mut pose,
                 mut pitch,
                 mut next,
                 mut odo,
                 mut trajectory,
             }| {
                let Some(action) = next.0.take() else { return };
                odo.steps += 1;
                odo.collided = false;
                odo.last_action = Some(action);
                odo.last_moved_m = 0.0;
                match action {
                    Action::Stop => odo.stopped = true,
                    Action::MoveForward => {
                        let geometry = &library.get(episode.spec.scene).geometry;
                        let (end, collided) = forward_motion(
                            geometry,
                            body,
                            pose.position,
                            pose.forward(),
                            task.forward_m,
                        );
                        odo.last_moved_m = (end - pose.position).length();
                        odo.path_length_m += odo.last_moved_m;
                        odo.collided = collided;
                        odo.collisions += collided as u32;
                        pose.position = end;
                    }
                    Action::TurnLeft => {
                        pose.yaw = wrap_angle(pose.yaw + task.turn_deg.to_radians())
                    }
                    Action::TurnRight => {
                        pose.yaw = wrap_angle(pose.yaw - task.turn_deg.to_radians())
                    }
                    Action::LookUp => pitch.0 += task.tilt_deg.to_radians(),
                    Action::LookDown => pitch.0 -= task.tilt_deg.to_radians(),
                }
                trajectory.0.push(pose.position);
            },
        );
}
