//! A strategy written outside ferret's crates, as a plugin: a right-hand wall follower that
//! reads its own depth frame. Run it with `cargo run --release --example custom_strategy`.
//!
//! A strategy plugin does two things: it registers a name and a spawn function in the
//! `StrategyRegistry` (the spawn function reads its RON parameters and inserts its marker and
//! the capability components it needs: here a camera and a depth frame), and it adds its
//! systems to a step set, filtered by its marker.

use std::path::Path;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret::components::agent::{Action, AwaitingVlm, NextAction, Odometry};
use ferret::components::episode::EpisodeEnded;
use ferret::components::sensors::{CameraRig, DepthFrame, SuiteCamera};
use ferret::components::strategy::{StrategyRegistry, parse_params};
use ferret::runner::{RunOptions, RunReport, run_suite};
use ferret::suite::{StrategySpec, Suite};
use ferret::systems::{Step, StepSet};
use serde::Deserialize;

/// The wall follower's parameters and state.
#[derive(Component, Deserialize, Clone, Copy, Debug)]
#[serde(default)]
pub struct WallFollower {
    /// Turn away when the wall ahead is closer than this (m).
    pub keep_off_m: f32,
    /// A right-hand gap wider than this means the wall turned right (m).
    pub gap_m: f32,
    /// Forward moves since the last right turn, so it does not spin in open space.
    #[serde(skip)]
    pub since_right: u32,
}

impl Default for WallFollower {
    fn default() -> Self {
        WallFollower {
            keep_off_m: 0.7,
            gap_m: 1.5,
            since_right: 0,
        }
    }
}

/// Registers `wall_follower` and adds its decision system.
pub struct WallFollowerPlugin;

impl Plugin for WallFollowerPlugin {
    fn build(&self, app: &mut App) {
        app.world_mut().resource_mut::<StrategyRegistry>().register(
            "wall_follower",
            |agent, params| {
                let follower = parse_params::<WallFollower>(params)?;
                let rig = agent.world().resource::<SuiteCamera>().0;
                agent.insert((follower, rig, DepthFrame::default()));
                Ok(())
            },
        );
        app.add_systems(Step, follow_wall.in_set(StepSet::Decide));
    }
}

/// Median of valid depth readings (m) in a column band `[c0, c1)` of the middle rows.
fn band_depth(rig: &CameraRig, depth: &[f32], c0: u32, c1: u32) -> f32 {
    let (w, h) = (rig.width, rig.height);
    let mut v: Vec<f32> = (h * 2 / 5..h * 3 / 5)
        .flat_map(|r| (c0..c1).map(move |c| depth[(r * w + c) as usize]))
        .filter(|&d| d > 0.0)
        .collect();
    if v.is_empty() {
        return f32::INFINITY;
    }
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

/// Keep the wall on the right: turn left when blocked (seen, or bumped into something below
/// the camera's view), right when the wall falls away.
pub fn follow_wall(
    mut agents: Query<
        (
            &mut WallFollower,
            &CameraRig,
            &DepthFrame,
            &Odometry,
            &mut NextAction,
        ),
        (Without<AwaitingVlm>, Without<EpisodeEnded>),
    >,
) {
    agents
        .par_iter_mut()
        .for_each(|(mut follower, rig, depth, odometry, mut next)| {
            if depth.0.is_empty() {
                return;
            }
            let w = rig.width;
            let ahead = band_depth(rig, &depth.0, w * 2 / 5, w * 3 / 5);
            let right = band_depth(rig, &depth.0, w * 4 / 5, w);
            next.0 = Some(if ahead < follower.keep_off_m || odometry.collided {
                Action::TurnLeft
            } else if right > follower.gap_m && follower.since_right > 3 {
                follower.since_right = 0;
                Action::TurnRight
            } else {
                follower.since_right += 1;
                Action::MoveForward
            });
        });
}

/// Runs the wall follower beside the built-in random walker on the `smoke` suite.
pub fn run_example(out: &Path) -> anyhow::Result<RunReport> {
    let mut suite = Suite::load("smoke")?;
    suite.strategies.push(StrategySpec {
        name: "wall_follower".into(),
        label: None,
        params: ron::Value::Unit,
    });
    run_suite(&suite, out, &RunOptions::default(), |app| {
        app.add_plugins(WallFollowerPlugin);
    })
}

#[allow(dead_code)]
fn main() -> anyhow::Result<()> {
    ferret::runner::init_thread_pools(None);
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "runs/custom_strategy".into());
    let report = run_example(Path::new(&out))?;
    println!("{}", report.table);
    Ok(())
}
