//! `random`: uniformly random MOVE_FORWARD / TURN_LEFT / TURN_RIGHT, never STOP.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::agent::{Action, NextAction, Stepping};
use ferret_components::episode::EpisodeRng;
use ferret_components::strategy::StrategyRegistry;
use rand::Rng;

use crate::schedule::{Step, StepSet, agent_batches};

/// Marks an agent driven by the random strategy.
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct RandomWalker;

/// Registers `random` and its system.
pub struct RandomPlugin;

impl Plugin for RandomPlugin {
    fn build(&self, app: &mut App) {
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register("random", |agent, params| {
                if *params != ron::Value::Unit {
                    return Err("takes no parameters".into());
                }
                agent.insert(RandomWalker);
                Ok(())
            });
        app.add_systems(Step, decide_random.in_set(StepSet::Decide));
    }
}

/// Draws the next action from the episode's RNG.
pub fn decide_random(
    mut agents: Query<(&mut NextAction, &mut EpisodeRng), (With<RandomWalker>, Stepping)>,
) {
    agents
        .par_iter_mut()
        .batching_strategy(agent_batches())
        .for_each(|(mut next, mut rng)| {
            let actions = [Action::MoveForward, Action::TurnLeft, Action::TurnRight];
            next.0 = Some(actions[rng.0.random_range(0..3)]);
        });
}
