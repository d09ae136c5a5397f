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

/// The parts of Map, in order: the depth projection, then what is derived from its layers.
#[derive(SystemSet, Clone, Debug, PartialEq, Eq, Hash)]
pub enum MapSet {
    /// Depth and detections into the obstacle, explored and semantic layers (`project_depth`).
    Project,
    /// Read the fresh layers: frontiers, object beliefs, visited and collision cells, goal
    /// evidence.
    Derive,
}

/// The parts of Reason, in order: the model traffic of a step.
///
/// A question a strategy decides in Decide of step t waits in its typed slot until Send of
/// step t + 1, is answered in Dispatch (at once by an inline backend, later by a blocking
/// one) and lands in the slot in Receive; Read books it before Decide of that step. So a
/// strategy's answer is never read in the step it decided to ask, and the agent acts once
/// without it. Per-step questions about the step's own frames (view scores) are asked in Ask
/// and read in the same step.
#[derive(SystemSet, Clone, Debug, PartialEq, Eq, Hash)]
pub enum ReasonSet {
    /// Per-step questions from this step's frames (view scores).
    Ask,
    /// Questions waiting in typed slots become request entities.
    Send,
    /// The backend answers: `dispatch_vlm_requests`, `collect_vlm_replies`.
    Dispatch,
    /// Replies move into their slots, typed.
    Receive,
    /// Blocks and strategies book the answers (value fusion, relevance tables, verdicts).
    Read,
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
        app.configure_sets(
            Step,
            (MapSet::Project, MapSet::Derive)
                .chain()
                .in_set(StepSet::Map),
        );
        app.configure_sets(
            Step,
            (
                ReasonSet::Ask,
                ReasonSet::Send,
                ReasonSet::Dispatch,
                ReasonSet::Receive,
                ReasonSet::Read,
            )
                .chain()
                .in_set(StepSet::Reason),
        );
        app.init_resource::<StrategyRegistry>();
    }
}

/// How the per-agent systems split their agents over the worker threads: several batches per
/// thread, so a thread that drew the agents with little to do this step takes over batches
/// from the other (bevy's default of one batch per thread left a core idle whenever one
/// agent's step cost far more than another's, as a goal choice does).
pub fn agent_batches() -> bevy_ecs::batching::BatchingStrategy {
    bevy_ecs::batching::BatchingStrategy::new().batches_per_thread(AGENT_BATCHES_PER_THREAD)
}

/// Batches per worker thread of [`agent_batches`].
const AGENT_BATCHES_PER_THREAD: usize = 8;
