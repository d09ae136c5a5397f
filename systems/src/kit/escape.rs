//! Escape: an agent stuck for long — its long-term goal unchanged and little net displacement —
//! asks the VLM for a short open-loop action plan from its current view and its last actions
//! (HuLE-Nav's collision escape), and replays it one action a step. The trigger's numbers are
//! our choice (docs/METHODS.md §2.6).

use std::collections::VecDeque;

use bevy_ecs::prelude::*;
use ferret_components::agent::{Action, Odometry, Trajectory};
use ferret_components::vlm::{EscapePlan, VlmView};
use glam::Vec2;

use super::requests::{Asker, Asking};

/// Stuck: net displacement over the last [`STUCK_WINDOW_STEPS`] below this (m).
const STUCK_DISPLACEMENT_M: f32 = 0.5;
/// Steps over which the displacement is measured.
const STUCK_WINDOW_STEPS: usize = 20;
/// Steps after an escape request before another.
const ESCAPE_COOLDOWN_STEPS: u32 = 20;
/// Actions and collision flags the request carries.
const ESCAPE_HISTORY: usize = 10;

/// An agent's escape state (a component, beside an `Asking<EscapePlan>` slot).
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct Escape {
    /// The last actions and whether each collided, oldest first.
    pub recent: VecDeque<(Action, bool)>,
    /// Plan actions still to run, in order.
    pub plan: VecDeque<Action>,
    /// No request before this step.
    pub ready_at: u32,
}

/// What an agent that can escape carries.
pub fn escape_components() -> (Escape, Asking<EscapePlan>) {
    Default::default()
}

impl Escape {
    /// Records the step's last action and whether it collided (once a step, before deciding).
    pub fn record(&mut self, odometry: &Odometry) {
        if let Some(last) = odometry.last_action {
            self.recent.push_back((last, odometry.collided));
            if self.recent.len() > ESCAPE_HISTORY {
                self.recent.pop_front();
            }
        }
    }

    /// Whether the agent is stuck at step `steps`: out of the cool-down, its goal unchanged
    /// since step `since` for at least `after` steps, and less than 0.5 m moved in the last 20.
    pub fn stuck(
        &self,
        steps: u32,
        since: Option<u32>,
        after: u32,
        trajectory: &Trajectory,
    ) -> bool {
        let path = &trajectory.0;
        let moved = if path.len() > STUCK_WINDOW_STEPS {
            let (a, b) = (
                path[path.len() - 1 - STUCK_WINDOW_STEPS],
                path[path.len() - 1],
            );
            Vec2::new(a.x, a.z).distance(Vec2::new(b.x, b.z))
        } else {
            f32::INFINITY
        };
        steps >= self.ready_at
            && since.is_some_and(|s| steps >= s + after)
            && moved < STUCK_DISPLACEMENT_M
    }

    /// Asks for a plan from `view` with the recent actions, and starts the cool-down.
    pub fn ask(&mut self, slot: &mut Asking<EscapePlan>, by: Asker, view: VlmView) {
        let question = EscapePlan {
            target: by.episode.spec.category,
            view,
            recent: self.recent.iter().copied().collect(),
        };
        slot.ask(by, question);
        self.ready_at = by.step + ESCAPE_COOLDOWN_STEPS;
    }

    /// Books a landed plan; an unusable one leaves the planner's brute-force untrap to it
    /// (docs/METHODS.md §1.7).
    pub fn read(&mut self, slot: &mut Asking<EscapePlan>) {
        if let Some(a) = slot.take()
            && let Some(actions) = a.answer
        {
            self.plan = actions.into_iter().collect();
        }
    }

    /// The plan's next action, if any is left.
    pub fn next_action(&mut self) -> Option<Action> {
        self.plan.pop_front()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn stuck_needs_the_goal_unchanged_little_motion_and_no_cool_down() {
        let still = Trajectory(vec![Vec3::ZERO; 30]);
        let moving = Trajectory(
            (0..30)
                .map(|k| Vec3::new(0.1 * k as f32, 0.0, 0.0))
                .collect(),
        );
        let escape = Escape::default();
        assert!(escape.stuck(50, Some(5), 40, &still));
        assert!(
            !escape.stuck(50, Some(20), 40, &still),
            "goal changed 30 steps ago"
        );
        assert!(!escape.stuck(50, None, 40, &still), "no goal");
        assert!(
            !escape.stuck(50, Some(5), 40, &moving),
            "moved 2 m in 20 steps"
        );
        assert!(
            !escape.stuck(50, Some(5), 40, &Trajectory(vec![Vec3::ZERO; 20])),
            "too short"
        );
        let cooling = Escape {
            ready_at: 60,
            ..Escape::default()
        };
        assert!(!cooling.stuck(50, Some(5), 40, &still));
    }

    #[test]
    fn the_history_keeps_the_last_ten_actions() {
        let mut escape = Escape::default();
        for k in 0..15 {
            let odometry = Odometry {
                last_action: Some(Action::MoveForward),
                collided: k % 2 == 0,
                ..Odometry::default()
            };
            escape.record(&odometry);
        }
        assert_eq!(escape.recent.len(), 10);
        assert_eq!(escape.recent.back(), Some(&(Action::MoveForward, true)));
    }
}
