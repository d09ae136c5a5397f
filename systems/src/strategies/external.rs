//! `external`: agents acted for from outside the schedule. Every step, each label's
//! [`ExternalPolicy`] gets the views of all its live agents in one call (sorted by episode id,
//! so a deterministic policy gives the same results whatever the batch) and returns their
//! actions; a policy that fails, or a label with no policy, ends only its own agents'
//! episodes as `failed_run`, with the message.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::{AgentPose, CameraPitch, NextAction, Stepping};
use ferret_components::episode::Episode;
use ferret_components::external::{
    AgentView, ExternalAgent, ExternalParams, ExternalPolicies, RunFailure, Sensor,
};
use ferret_components::sensors::{
    CameraRig, DepthFrame, GpsCompass, RgbFrame, RgbRequest, SemanticFrame, SuiteCamera,
};

use crate::measure::{Outcome, end_episodes};
use crate::schedule::{Step, StepSet};

/// Registers `external` and its systems.
pub struct ExternalPlugin;

impl Plugin for ExternalPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<ExternalPolicies>();
        app.world_mut()
            .resource_mut::<ferret_components::strategy::StrategyRegistry>()
            .register_params::<ExternalParams>("external", |agent, params| {
                let rig = agent.world().resource::<SuiteCamera>().0;
                agent.insert((
                    ExternalAgent {
                        sensors: params.sensors.clone(),
                    },
                    rig,
                ));
                for s in &params.sensors {
                    match s {
                        Sensor::Rgb => agent.insert((RgbFrame::default(), RgbRequest)),
                        Sensor::Depth => agent.insert(DepthFrame::default()),
                        Sensor::Semantic => agent.insert(SemanticFrame::default()),
                    };
                }
                Ok(())
            });
        app.add_systems(Step, decide_external.in_set(StepSet::Decide));
        app.add_systems(
            Step,
            report_external_outcomes
                .in_set(StepSet::Measure)
                .after(end_episodes),
        );
    }
}

/// What `decide_external` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct DecideExternalQuery {
    entity: Entity,
    episode: &'static Episode,
    gps: &'static GpsCompass,
    pose: &'static AgentPose,
    pitch: &'static CameraPitch,
    rig: &'static CameraRig,
    depth: Option<&'static DepthFrame>,
    semantic: Option<&'static SemanticFrame>,
    rgb: Option<&'static RgbFrame>,
    next: &'static mut NextAction,
}

/// Calls each label's policy once with the views of its live agents and sets their actions.
pub fn decide_external(
    mut commands: Commands,
    mut policies: ResMut<ExternalPolicies>,
    mut agents: Query<DecideExternalQuery, (With<ExternalAgent>, Stepping, Without<RunFailure>)>,
) {
    let mut by_label: std::collections::BTreeMap<String, Vec<DecideExternalQueryItem>> =
        Default::default();
    for a in agents.iter_mut() {
        by_label
            .entry(a.episode.strategy_label.clone())
            .or_default()
            .push(a);
    }
    for (label, mut group) in by_label {
        group.sort_by(|a, b| {
            (a.episode.spec.key.id(), a.entity).cmp(&(b.episode.spec.key.id(), b.entity))
        });
        let ids: Vec<String> = group.iter().map(|a| a.episode.spec.key.id()).collect();
        let views: Vec<AgentView> = group
            .iter()
            .zip(&ids)
            .map(|(a, id)| AgentView {
                entity: a.entity,
                episode_id: id,
                goal: a.episode.spec.category.goal_id().unwrap_or(u32::MAX),
                gps: a.gps.gps,
                compass: a.gps.compass,
                pose: (a.pose.position, a.pose.yaw, a.pitch.0),
                size: (a.rig.width, a.rig.height),
                rgb: a.rgb.map(|f| f.0.as_slice()),
                depth: a.depth.map(|f| f.0.as_slice()),
                semantic: a.semantic.map(|f| f.0.as_slice()),
            })
            .collect();
        let answer = match policies.0.get_mut(&label) {
            None => Err(format!(
                "no policy is registered for strategy label `{label}`"
            )),
            Some(policy) => policy.act(&views).and_then(|actions| {
                if actions.len() == views.len() {
                    Ok(actions)
                } else {
                    Err(format!(
                        "policy `{label}` returned {} actions for {} agents",
                        actions.len(),
                        views.len()
                    ))
                }
            }),
        };
        drop(views);
        match answer {
            Ok(actions) => {
                for (a, action) in group.iter_mut().zip(actions) {
                    a.next.0 = Some(action);
                }
            }
            Err(why) => {
                for a in &group {
                    commands.entity(a.entity).insert(RunFailure(why.clone()));
                }
            }
        }
    }
}

/// Tells each label's policy of its agents' episodes that ended this step.
pub fn report_external_outcomes(
    mut policies: ResMut<ExternalPolicies>,
    ended: Query<(Entity, &Outcome), (With<ExternalAgent>, Added<Outcome>)>,
) {
    let mut finished: Vec<(Entity, &Outcome)> = ended.iter().collect();
    finished.sort_by(|a, b| a.1.0.episode_id.cmp(&b.1.0.episode_id));
    for (entity, outcome) in finished {
        if let Some(policy) = policies.0.get_mut(&outcome.0.strategy) {
            policy.episode_ended(entity, &outcome.0);
        }
    }
}
