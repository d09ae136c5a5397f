//! A frontier strategy built from ferret's strategy kit, outside ferret's crates: go to the
//! nearest frontier; once the target is on the map, go there and ask the VLM "is there a
//! <target> in this image?" before STOP; on a "no", reject it and explore on. Run it with
//! `cargo run --release --example verified_frontier` (docs/WRITING_A_STRATEGY.md walks
//! through it).

use std::path::Path;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret::components::agent::{AgentPose, CameraPitch, Odometry, Stepping};
use ferret::components::episode::{Episode, EpisodeEnded};
use ferret::components::maps::{Frontiers, MapFrame, MappingConfig, SemanticMaps};
use ferret::components::objects::RejectedTargets;
use ferret::components::perception::{Detections, Detector};
use ferret::components::planning::{NavGoal, PlannerConfig};
use ferret::components::scene_library::SceneLibrary;
use ferret::components::sensors::CameraRig;
use ferret::components::strategy::{StrategyRegistry, by_name};
use ferret::runner::{RunOptions, RunReport, run_suite};
use ferret::suite::Suite;
use ferret::systems::kit::frontier_choice::*;
use ferret::systems::kit::perception::insert_perception;
use ferret::systems::kit::requests::{Asking, VerifyTarget};
use ferret::systems::kit::target_check::*;
use ferret::systems::planning::planner_components;
use ferret::systems::{ReasonSet, Step, StepSet};
use serde::Deserialize;

/// The strategy's parameters (a typo in a suite is an error naming file, line and field).
#[derive(Component, Deserialize, Clone, Debug)]
#[serde(default, deny_unknown_fields)]
pub struct VerifiedFrontier {
    /// Detector profile: `"noisy"` or `"ground_truth"`.
    #[serde(deserialize_with = "by_name")]
    pub detector: Detector,
    /// Steps between frontier choices.
    pub reselect_every: u32,
}

impl Default for VerifiedFrontier {
    fn default() -> Self {
        VerifiedFrontier {
            detector: Detector::Noisy,
            reselect_every: 25,
        }
    }
}

/// Registers `verified_frontier` and its two systems.
pub struct VerifiedFrontierPlugin;

impl Plugin for VerifiedFrontierPlugin {
    fn build(&self, app: &mut App) {
        let mut registry = app.world_mut().resource_mut::<StrategyRegistry>();
        registry.register_params::<VerifiedFrontier>("verified_frontier", |agent, params| {
            insert_perception(
                agent,
                params.detector,
                None,
                MappingConfig::default(),
                false,
            )?;
            let every = params.reselect_every;
            let choice = FrontierChoice::new(Keep::GoalNearFrontier, every, MIN_FRONTIER_CELLS);
            agent.insert((params, choice, target_check_components()));
            agent.insert(planner_components(PlannerConfig::default()));
            Ok(())
        });
        app.add_systems(Step, read_verdict.in_set(ReasonSet::Read));
        app.add_systems(Step, decide_verified_frontier.in_set(StepSet::Decide));
    }
}

/// Books the VLM's verdict: a "no" rejects the goal cells' centre.
fn read_verdict(
    mut agents: Query<
        (
            &mut TargetCheck,
            &mut Asking<VerifyTarget>,
            &mut RejectedTargets,
            &NavGoal,
            &MapFrame,
            &Odometry,
        ),
        (With<VerifiedFrontier>, Without<EpisodeEnded>),
    >,
) {
    for (mut check, mut slot, mut rejected, goal, frame, odometry) in &mut agents {
        check.read(&mut slot, &mut rejected, odometry.steps, || {
            centre_of(&goal.cells, &frame.0)
        });
    }
}

/// The target (asking before STOP), else the nearest reachable frontier.
#[allow(clippy::type_complexity)]
fn decide_verified_frontier(
    library: Res<SceneLibrary>,
    mut agents: Query<
        (
            (
                Entity,
                &Episode,
                &Odometry,
                &SemanticMaps,
                &Detections,
                &RejectedTargets,
            ),
            (&mut TargetCheck, &mut Asking<VerifyTarget>),
            (&mut Frontiers, &mut FrontierChoice, &mut NavGoal),
            (&CameraRig, &AgentPose, &CameraPitch),
            PlanView,
        ),
        (With<VerifiedFrontier>, Stepping),
    >,
) {
    for (
        (agent, episode, odometry, semantic, detections, rejected),
        (mut check, mut slot),
        (mut frontiers, mut choice, mut goal),
        camera,
        plan,
    ) in &mut agents
    {
        let (target, steps) = (episode.spec.category, odometry.steps);
        let cells = target_cells(semantic, target, &plan.window(), &plan.frame.0, &rejected.0);
        if !cells.is_empty() {
            goal.set(target_goal(cells), check.confirmed);
            let asked = slot.is_waiting() || check.answered_at(steps);
            if plan.state.at_goal && !check.confirmed && !asked {
                let region = target_box(detections, target, 0.0);
                let scene = library.get(episode.spec.scene);
                check.ask(
                    &mut slot,
                    verify_request(agent, episode, steps, scene, camera, region),
                    None,
                );
            }
            continue;
        }
        check.confirmed = false;
        if choice.should_choose(&goal, &frontiers, plan.state, steps) {
            let candidates = choice.candidates(&mut frontiers, &goal, &plan, Reach::Nearest);
            let spin = spin_goal(plan.agent(), plan.config);
            choice.commit(&mut goal, steps, nearest(&candidates), || spin);
        }
    }
}

/// Runs `verified_frontier` on `suite` (whose strategies name it) into `out`.
pub fn run_example(suite: &Suite, out: &Path) -> anyhow::Result<RunReport> {
    run_suite(suite, out, &RunOptions::default(), |app| {
        app.add_plugins(VerifiedFrontierPlugin);
    })
}

#[allow(dead_code)]
fn main() -> anyhow::Result<()> {
    ferret::runner::init_thread_pools(None);
    let mut suite = Suite::load("smoke")?;
    suite.strategies = vec![ferret::suite::StrategySpec {
        name: "verified_frontier".into(),
        label: None,
        params: ron::Value::Unit,
    }];
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "runs/verified_frontier".into());
    println!("{}", run_example(&suite, Path::new(&out))?.table);
    Ok(())
}
