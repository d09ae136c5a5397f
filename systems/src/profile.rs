//! Where a step's time goes: wall time per [`StepSet`], measured by marker systems between the
//! sets (`ferret run --profile`, `ferret bench run`). Off unless the plugin is added; it does
//! not change what any system does.

use std::time::Instant;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::episode::{EpisodeEnded, Measures};

use crate::schedule::{Step, StepSet};

/// The step sets in schedule order, as the profile reports them.
pub const PHASES: [(StepSet, &str); 8] = [
    (StepSet::Sense, "sense"),
    (StepSet::Perceive, "perceive"),
    (StepSet::Map, "map"),
    (StepSet::Reason, "reason"),
    (StepSet::Decide, "decide"),
    (StepSet::Plan, "plan"),
    (StepSet::Act, "act"),
    (StepSet::Measure, "measure"),
];

/// Wall time spent in each step set, summed over steps (a resource).
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct StepProfile {
    /// Seconds per phase, in [`PHASES`] order (sync points count to the set before them).
    pub seconds: [f64; 8],
    /// Steps profiled.
    pub steps: u64,
    /// Live agents summed over the profiled steps.
    pub agent_steps: u64,
    /// When the current phase began.
    last: Option<Instant>,
}

impl StepProfile {
    /// Milliseconds per agent-step of each phase.
    pub fn ms_per_agent_step(&self) -> [f64; 8] {
        let n = self.agent_steps.max(1) as f64;
        self.seconds.map(|s| 1e3 * s / n)
    }
}

/// Adds the markers that time the step sets.
pub struct StepProfilePlugin;

impl Plugin for StepProfilePlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<StepProfile>();
        app.add_systems(Step, start_step_profile.before(StepSet::Sense));
        app.add_systems(
            Step,
            end_phase::<0>
                .after(StepSet::Sense)
                .before(StepSet::Perceive),
        );
        app.add_systems(
            Step,
            end_phase::<1>.after(StepSet::Perceive).before(StepSet::Map),
        );
        app.add_systems(
            Step,
            end_phase::<2>.after(StepSet::Map).before(StepSet::Reason),
        );
        app.add_systems(
            Step,
            end_phase::<3>
                .after(StepSet::Reason)
                .before(StepSet::Decide),
        );
        app.add_systems(
            Step,
            end_phase::<4>.after(StepSet::Decide).before(StepSet::Plan),
        );
        app.add_systems(
            Step,
            end_phase::<5>.after(StepSet::Plan).before(StepSet::Act),
        );
        app.add_systems(
            Step,
            end_phase::<6>.after(StepSet::Act).before(StepSet::Measure),
        );
        app.add_systems(Step, end_phase::<7>.after(StepSet::Measure));
    }
}

/// Starts a step's clock and counts its live agents.
pub fn start_step_profile(
    mut profile: ResMut<StepProfile>,
    live: Query<(), (With<Measures>, Without<EpisodeEnded>)>,
) {
    profile.steps += 1;
    profile.agent_steps += live.iter().count() as u64;
    profile.last = Some(Instant::now());
}

/// Books the time since the last mark to phase `P`.
pub fn end_phase<const P: usize>(mut profile: ResMut<StepProfile>) {
    let now = Instant::now();
    if let Some(t) = profile.last {
        profile.seconds[P] += (now - t).as_secs_f64();
    }
    profile.last = Some(now);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schedule::StepPlugin;

    #[test]
    fn every_phase_is_timed_in_order() {
        let mut app = App::new();
        app.add_plugins((StepPlugin, StepProfilePlugin));
        // A slow Map and a slow Act: their buckets, and only theirs, hold the time.
        let sleep = || std::thread::sleep(std::time::Duration::from_millis(20));
        app.add_systems(Step, (move || sleep()).in_set(StepSet::Map));
        app.add_systems(Step, (move || sleep()).in_set(StepSet::Act));
        app.world_mut().spawn(Measures::default());
        for _ in 0..3 {
            app.world_mut().run_schedule(Step);
        }
        let p = app.world().resource::<StepProfile>();
        assert_eq!((p.steps, p.agent_steps), (3, 3));
        for (k, (_, name)) in PHASES.iter().enumerate() {
            let slow = *name == "map" || *name == "act";
            assert_eq!(p.seconds[k] >= 0.06, slow, "{name}: {} s", p.seconds[k]);
        }
    }
}
