//! The agent's body and motion state (docs/TASK.md §1).

use bevy_ecs::prelude::*;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// The discrete actions of Habitat's ObjectNav (ids as docs/TASK.md §1).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Action {
    /// End the episode here.
    Stop,
    /// Move 0.25 m forward without sliding.
    MoveForward,
    /// Turn 30° counter-clockwise seen from above.
    TurnLeft,
    /// Turn 30° clockwise seen from above.
    TurnRight,
    /// Tilt the camera up 30°.
    LookUp,
    /// Tilt the camera down 30°.
    LookDown,
}

/// The body the physics moves (docs/TASK.md §1: cylinder r 0.18 m, h 0.88 m).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// Cylinder radius (m).
    pub radius_m: f32,
    /// Cylinder height (m).
    pub height_m: f32,
}

impl Default for Body {
    fn default() -> Self {
        Body {
            radius_m: 0.18,
            height_m: 0.88,
        }
    }
}

/// Base point on the floor and heading (world frame; yaw in rad, Habitat convention:
/// forward = (−sin ψ, 0, −cos ψ)).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct AgentPose {
    /// Base point (m).
    pub position: Vec3,
    /// Heading (rad).
    pub yaw: f32,
}

impl AgentPose {
    /// Unit forward vector on the floor plane.
    pub fn forward(&self) -> Vec3 {
        Vec3::new(-self.yaw.sin(), 0.0, -self.yaw.cos())
    }
}

/// Camera tilt (rad, positive up); LOOK_UP/LOOK_DOWN change only this.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct CameraPitch(pub f32);

/// The action the agent will take this step; strategies write it, physics consumes it.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct NextAction(pub Option<Action>);

/// What the agent did so far.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct Odometry {
    /// Actions taken, STOP included.
    pub steps: u32,
    /// Σ of 3-D displacements (m).
    pub path_length_m: f32,
    /// Forward moves cut short.
    pub collisions: u32,
    /// Whether the last action was a forward move cut short.
    pub collided: bool,
    /// Whether STOP was called.
    pub stopped: bool,
    /// The last action applied.
    pub last_action: Option<Action>,
    /// How far the last action moved the base point (m).
    pub last_moved_m: f32,
}

/// Base point after every step, the start first (world, m).
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct Trajectory(pub Vec<Vec3>);

/// The agent waits for a model's answer: planning and physics skip it, steps do not advance.
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct AwaitingVlm;

/// Query filter of the agents that take part in this step: live and not waiting for a model.
pub type Stepping = (
    bevy_ecs::query::Without<AwaitingVlm>,
    bevy_ecs::query::Without<crate::episode::EpisodeEnded>,
);
