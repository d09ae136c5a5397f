//! `oracle`: follows the ground-truth geodesic field to the nearest view point, turns to face
//! the object and STOPs. It sees what no agent may see; it checks the whole chain (scenes,
//! view points, fields, physics, metrics): SR and SPL near 1 mean the chain is sound.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::agent::Stepping;
use ferret_components::agent::{Action, AgentPose, Body, NextAction};
use ferret_components::episode::{Episode, SuccessRule, TaskConfig};
use ferret_components::scene_library::SceneLibrary;
use ferret_components::strategy::StrategyRegistry;
use ferret_scenes::viewpoints::yaw_towards;
use glam::Vec3;
use serde::Deserialize;

use crate::physics::forward_motion;
use crate::schedule::{Step, StepSet, agent_batches};
use crate::sense::wrap_angle;

/// Marks an oracle agent; its parameters.
#[derive(Component, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Oracle {
    /// Stop once the field is below this share of the success radius.
    #[serde(deserialize_with = "ferret_scenes::limits::probability")]
    pub stop_margin: f32,
    /// Heading error tolerated when facing the object before STOP (degrees).
    #[serde(deserialize_with = "ferret_scenes::limits::angle_deg")]
    pub face_tolerance_deg: f32,
}

impl Default for Oracle {
    fn default() -> Self {
        Oracle {
            stop_margin: 0.8,
            face_tolerance_deg: 15.0,
        }
    }
}

/// Registers `oracle` and its system.
pub struct OraclePlugin;

impl Plugin for OraclePlugin {
    fn build(&self, app: &mut App) {
        let mut registry = app.world_mut().resource_mut::<StrategyRegistry>();
        registry.register_params::<Oracle>("oracle", |agent, oracle| {
            agent.insert(oracle);
            Ok(())
        });
        registry.mark_privileged::<Oracle>("oracle", |_| {
            Some("it walks the ground-truth shortest path".to_string())
        });
        app.add_systems(Step, decide_oracle.in_set(StepSet::Decide));
    }
}

/// Turn counts in the order tried: straight on first, then ever larger turns.
const TURN_ORDER: [i32; 12] = [0, 1, -1, 2, -2, 3, -3, 4, -4, 5, -5, 6];

/// Picks the action that descends the goal field fastest.
pub fn decide_oracle(
    library: Res<SceneLibrary>,
    task: Res<TaskConfig>,
    mut agents: Query<(&Oracle, &Episode, &Body, &AgentPose, &mut NextAction), Stepping>,
) {
    let turn = task.turn_deg.to_radians();
    let radius = match task.success {
        SuccessRule::ViewPoints { radius } => radius,
        // View points lie within 1 m of the object, so reaching one satisfies this rule too.
        SuccessRule::ObjectDistance { .. } => 0.1,
    };
    agents
        .par_iter_mut()
        .batching_strategy(agent_batches())
        .for_each(|(oracle, episode, body, pose, mut next)| {
            let scene = library.get(episode.spec.scene);
            let geometry = &scene.geometry;
            let goals = scene.goals(episode.spec.category);
            let here = goals.distance_m(geometry, pose.position);
            if here < oracle.stop_margin * radius {
                let target = goals
                    .nearest_view_point(geometry, pose.position)
                    .and_then(|(g, _)| scene.scene.object(g.object))
                    .map(|o| o.bounds.centre);
                let error = target.map_or(0.0, |c| {
                    wrap_angle(yaw_towards(pose.position, c) - pose.yaw)
                });
                next.0 = Some(if error.abs() <= oracle.face_tolerance_deg.to_radians() {
                    Action::Stop
                } else if error > 0.0 {
                    Action::TurnLeft
                } else {
                    Action::TurnRight
                });
                return;
            }
            // One forward step along each of the headings a few turns away; take the best.
            let value_after = |turns: i32, from: Vec3| {
                let yaw = pose.yaw + turns as f32 * turn;
                let dir = Vec3::new(-yaw.sin(), 0.0, -yaw.cos());
                let (end, _) = forward_motion(geometry, body, from, dir, task.forward_m);
                (goals.distance_m(geometry, end), end)
            };
            let mut best = (f32::INFINITY, 0);
            for turns in TURN_ORDER {
                let (v, _) = value_after(turns, pose.position);
                if v < best.0 - 1e-4 {
                    best = (v, turns);
                }
            }
            if best.0 >= here - 1e-4 {
                // No single step helps (a corner): look two steps ahead.
                let mut two = (f32::INFINITY, 0);
                for first in TURN_ORDER {
                    let (_, mid) = value_after(first, pose.position);
                    for second in TURN_ORDER {
                        let (v, _) = value_after(first + second, mid);
                        if v < two.0 - 1e-4 {
                            two = (v, first);
                        }
                    }
                }
                best = two;
            }
            next.0 = Some(match best.1 {
                0 => Action::MoveForward,
                t if t > 0 => Action::TurnLeft,
                _ => Action::TurnRight,
            });
        });
}
