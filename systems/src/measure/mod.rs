//! Measure: episode end (STOP or the step limit), Habitat's metrics, Stubborn's GT exploration
//! and plateau, and the failure taxonomy of docs/TASK.md §3.1.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::AwaitingVlm;
use ferret_components::agent::{AgentPose, Odometry, Trajectory};
use ferret_components::episode::{
    Episode, EpisodeEnded, EpisodeResult, FailureMode, Measures, SuccessRule, TaskConfig,
};
use ferret_components::external::RunFailure;
use ferret_components::scene_library::{LoadedScene, SceneLibrary};
use glam::{Vec2, Vec3};

use crate::schedule::{Step, StepSet};

/// Adds the Measure system.
pub struct MeasurePlugin;

impl Plugin for MeasurePlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Step, end_episodes.in_set(StepSet::Measure));
    }
}

/// The finished episode's result, attached when it ends.
#[derive(Component, Clone, Debug)]
pub struct Outcome(pub EpisodeResult);

/// Stubborn's plateau: some window of `window` steps stays within `radius_m` (XZ) of its start.
pub fn plateau(trajectory: &[Vec3], window: usize, radius_m: f32) -> bool {
    let xz = |p: &Vec3| Vec2::new(p.x, p.z);
    (0..trajectory.len().saturating_sub(window)).any(|t| {
        trajectory[t..=t + window]
            .iter()
            .all(|p| (xz(p) - xz(&trajectory[t])).length() <= radius_m)
    })
}

/// Fraction of steps within 0.5 m (XZ) of a position held at least 50 steps earlier.
pub fn revisit_fraction(trajectory: &[Vec3]) -> f64 {
    let xz = |p: &Vec3| Vec2::new(p.x, p.z);
    let n = trajectory.len();
    if n <= 1 {
        return 0.0;
    }
    let hits = (50..n)
        .filter(|&t| {
            (0..=t - 50).any(|s| (xz(&trajectory[t]) - xz(&trajectory[s])).length() <= 0.5)
        })
        .count();
    hits as f64 / (n - 1) as f64
}

/// XZ distance from a point to the nearest footprint of the episode's target category (m).
pub fn distance_to_object(scene: &LoadedScene, episode: &Episode, p: Vec3) -> f32 {
    scene
        .scene
        .objects_of(episode.spec.category)
        .map(|o| {
            let l = o
                .bounds
                .world_to_local(Vec3::new(p.x, o.bounds.centre.y, p.z));
            let h = o.bounds.half_extents;
            Vec2::new((l.x.abs() - h.x).max(0.0), (l.z.abs() - h.z).max(0.0)).length()
        })
        .fold(f32::INFINITY, f32::min)
}

/// The metrics of a finished episode (docs/TASK.md §3).
pub fn episode_result(
    scene: &LoadedScene,
    task: &TaskConfig,
    episode: &Episode,
    pose: &AgentPose,
    odometry: &Odometry,
    trajectory: &Trajectory,
    measures: &Measures,
    status: &str,
) -> EpisodeResult {
    let goals = scene.goals(episode.spec.category);
    let d0 = episode.d0_m as f64;
    let dt = goals.distance_m(&scene.geometry, pose.position) as f64;
    let d_obj = distance_to_object(scene, episode, pose.position);
    let success = odometry.stopped
        && match task.success {
            SuccessRule::ViewPoints { radius } => dt < radius as f64,
            SuccessRule::ObjectDistance { radius } => d_obj <= radius,
        };
    let path = odometry.path_length_m as f64;
    let s = if success { 1.0 } else { 0.0 };
    let efficiency = d0 / d0.max(path);
    let soft = if dt.is_finite() {
        (1.0 - dt / d0).max(0.0) * efficiency
    } else {
        0.0
    };
    let plateau = plateau(
        &trajectory.0,
        task.plateau_steps as usize,
        task.plateau_radius_m,
    );
    let revisit = revisit_fraction(&trajectory.0);
    let seen = measures.gt_first_seen_step.is_some();
    let failure_mode = (!success).then(|| {
        if odometry.stopped && d_obj <= 2.0 {
            FailureMode::Localization
        } else if odometry.stopped {
            FailureMode::Misidentify
        } else if plateau {
            FailureMode::Plateau
        } else if seen {
            FailureMode::Detection
        } else if revisit >= 0.5 {
            FailureMode::Loop
        } else {
            FailureMode::Explore
        }
    });
    EpisodeResult {
        episode_id: episode.spec.key.id(),
        scene_id: episode.spec.key.scene_id.clone(),
        episode_index: episode.spec.key.index,
        object_category: episode.spec.category.name().to_string(),
        strategy: episode.strategy_label.clone(),
        status: status.to_string(),
        seed: episode.seed,
        success_rule: task.success.name(),
        success: s,
        spl: s * efficiency,
        soft_spl: soft,
        distance_to_goal: dt.is_finite().then_some(dt),
        num_steps: odometry.steps,
        path_length: path,
        start_geodesic_distance: d0,
        stop_called: odometry.stopped,
        wrong_stop: odometry.stopped && !success,
        collisions: odometry.collisions,
        gt_explored: seen,
        gt_first_seen_step: measures.gt_first_seen_step,
        plateau,
        revisit,
        distance_to_object: d_obj as f64,
        travel_stairs: false,
        failure_mode,
        vlm_calls: measures.vlm.calls,
        vlm_failures: measures.vlm.failures,
        vlm_latency_s: measures.vlm.latency_s,
        vlm_tokens_in: measures.vlm.tokens_in,
        vlm_tokens_out: measures.vlm.tokens_out,
        error: None,
    }
}

/// Schedule runs after which an episode whose strategy never acts is ended as `failed_run`,
/// in multiples of the step limit.
const STALL_FACTOR: u32 = 20;

/// What `end_episodes` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct EndEpisodesQuery {
    entity: Entity,
    episode: &'static Episode,
    pose: &'static AgentPose,
    odometry: &'static Odometry,
    trajectory: &'static Trajectory,
    measures: &'static mut Measures,
    waiting: Has<AwaitingVlm>,
    failure: Option<&'static RunFailure>,
}

/// Ends episodes that stopped or used up their steps, attaching their [`Outcome`].
pub fn end_episodes(
    mut commands: Commands,
    library: Res<SceneLibrary>,
    task: Res<TaskConfig>,
    mut agents: Query<EndEpisodesQuery, Without<EpisodeEnded>>,
) {
    for EndEpisodesQueryItem {
        entity,
        episode,
        pose,
        odometry,
        trajectory,
        mut measures,
        waiting,
        failure,
    } in &mut agents
    {
        let scene = library.get(episode.spec.scene);
        if let Some(RunFailure(why)) = failure {
            let mut result = episode_result(
                scene,
                &task,
                episode,
                pose,
                odometry,
                trajectory,
                &measures,
                "failed_run",
            );
            result.error = Some(why.clone());
            commands
                .entity(entity)
                .insert((EpisodeEnded, Outcome(result)));
            continue;
        }
        // Waiting for a model is not stalling: a slow server must not end the episode.
        measures.ticks += !waiting as u32;
        let stalled = measures.ticks >= STALL_FACTOR * task.step_limit;
        if !(odometry.stopped || odometry.steps >= task.step_limit || stalled) {
            continue;
        }
        let status = if stalled && !odometry.stopped && odometry.steps < task.step_limit {
            "failed_run"
        } else {
            "ok"
        };
        let result = episode_result(
            scene, &task, episode, pose, odometry, trajectory, &measures, status,
        );
        commands
            .entity(entity)
            .insert((EpisodeEnded, Outcome(result)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plateau_and_revisit_follow_their_definitions() {
        let still: Vec<Vec3> = (0..150)
            .map(|k| Vec3::new(0.001 * k as f32, 0.0, 0.0))
            .collect();
        assert!(plateau(&still, 100, 1.0));
        let walking: Vec<Vec3> = (0..150)
            .map(|k| Vec3::new(0.25 * k as f32, 0.0, 0.0))
            .collect();
        assert!(!plateau(&walking, 100, 1.0));
        assert_eq!(revisit_fraction(&walking), 0.0);
        assert!(revisit_fraction(&still) > 0.6);
    }
}
