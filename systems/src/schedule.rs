//! The step schedule: one run advances every live episode by one action (ARCHITECTURE.md).

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleLabel;
use ferret_components::strategy::StrategyRegistry;

/// The schedule the runner drives, once per simulation step (no `FixedUpdate`, no time).
#[derive(ScheduleLabel, Clone, Debug, PartialEq, Eq, Hash)]
pub struct Step;

/// The eight phases of a step, run in this order.
#[derive(SystemSet, Clone, Debug, PartialEq, Eq, Hash)]
pub enum StepSet {
    /// Ray-cast frames (and the GT probe) at the current pose.
    Sense,
    /// Detections from ground truth.
    Perceive,
    /// Map layers and frontiers.
    Map,
    /// Strategy scoring and model requests.
    Reason,
    /// Long-term goals, stop decisions, next actions of simple strategies.
    Decide,
    /// Local planning into the next action.
    Plan,
    /// Physics applies the action.
    Act,
    /// Episode end, metrics.
    Measure,
}

/// Adds the [`Step`] schedule and orders its sets.
pub struct StepPlugin;

impl Plugin for StepPlugin {
    fn build(&self, app: &mut App) {
        // With bevy_ecs's `multi_threaded` feature the default executor runs systems in parallel.
        app.add_schedule(Schedule::new(Step));
        app.configure_sets(
            Step,
            (
                StepSet::Sense,
                StepSet::Perceive,
                StepSet::Map,
                StepSet::Reason,
                StepSet::Decide,
                StepSet::Plan,
                StepSet::Act,
                StepSet::Measure,
            )
                .chain(),
        );
        app.init_resource::<StrategyRegistry>();
    }
}
