//! Agents whose actions come from outside the schedule: a policy (a Python callable, a batched
//! environment) acts for every live agent of its strategy label with one call per step.

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::agent::Action;
use crate::episode::EpisodeResult;

/// A camera output an external policy observes (Habitat's sensor names).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[serde(rename_all = "snake_case")]
pub enum Sensor {
    /// Shaded colour, 8-bit RGB.
    Rgb,
    /// Planar depth (m), clipped to the rig's range.
    Depth,
    /// Ground-truth instance ids.
    Semantic,
}

/// Parameters of the `external` strategy.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ExternalParams {
    /// What the policy observes besides GPS, compass and the goal, by name
    /// (`sensors: ["rgb", "depth"]`).
    #[serde(deserialize_with = "sensors_by_name")]
    pub sensors: Vec<Sensor>,
}

/// Reads sensor names written as strings, as the suite's other parameter enums are.
fn sensors_by_name<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<Sensor>, D::Error> {
    use serde::de::Error;
    let names = Vec::<String>::deserialize(d)?;
    names
        .into_iter()
        .map(|n| {
            Sensor::deserialize(serde::de::value::StringDeserializer::<
                serde::de::value::Error,
            >::new(n))
            .map_err(D::Error::custom)
        })
        .collect()
}

impl ExternalParams {
    /// The parameters as a suite's `params` value.
    pub fn to_ron(&self) -> ron::Value {
        let names = self
            .sensors
            .iter()
            .map(|s| ron::Value::String(s.name().to_string()))
            .collect();
        let mut map = ron::Map::new();
        map.insert(ron::Value::String("sensors".into()), ron::Value::Seq(names));
        ron::Value::Map(map)
    }
}

impl Sensor {
    /// Habitat's name of the sensor (`rgb`, `depth`, `semantic`).
    pub fn name(self) -> &'static str {
        match self {
            Sensor::Rgb => "rgb",
            Sensor::Depth => "depth",
            Sensor::Semantic => "semantic",
        }
    }

    /// The sensor of a Habitat name.
    pub fn from_name(name: &str) -> Option<Sensor> {
        [Sensor::Rgb, Sensor::Depth, Sensor::Semantic]
            .into_iter()
            .find(|s| s.name() == name)
    }
}

impl Default for ExternalParams {
    fn default() -> Self {
        ExternalParams {
            sensors: vec![Sensor::Rgb, Sensor::Depth, Sensor::Semantic],
        }
    }
}

/// Marks an agent driven by an [`ExternalPolicy`], with the sensors it observes.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct ExternalAgent {
    /// Sensors rendered for it every step.
    pub sensors: Vec<Sensor>,
}

/// Why an agent's episode could not go on (its policy failed): the episode ends as
/// `failed_run` with this message in its result's `error`.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct RunFailure(pub String);

/// What one live agent observes this step, borrowed from its components.
#[derive(Clone, Copy, Debug)]
pub struct AgentView<'a> {
    /// The agent's entity (stable for the episode).
    pub entity: Entity,
    /// `scene_id:index` of its episode.
    pub episode_id: &'a str,
    /// Habitat ObjectNav task id of the goal category (0..6).
    pub goal: u32,
    /// Habitat's GPS: [forward, right] from the start (m).
    pub gps: [f32; 2],
    /// Habitat's compass: heading relative to the start (rad).
    pub compass: f32,
    /// Base point (world, m), yaw and camera pitch (rad): for checks against the simulator;
    /// a Habitat agent sees GPS and compass only.
    pub pose: (glam::Vec3, f32, f32),
    /// Frame width and height (px).
    pub size: (u32, u32),
    /// RGB, row-major, 3 bytes a pixel, when observed.
    pub rgb: Option<&'a [u8]>,
    /// Depth (m), row-major, when observed.
    pub depth: Option<&'a [f32]>,
    /// Instance ids, row-major, when observed.
    pub semantic: Option<&'a [u32]>,
}

/// A policy acting for all live agents of one strategy label, one batched call per step.
pub trait ExternalPolicy: Send + Sync {
    /// The actions of `views` (one per view, in order); an `Err` ends those agents' episodes
    /// as `failed_run` with the message.
    fn act(&mut self, views: &[AgentView<'_>]) -> Result<Vec<Action>, String>;

    /// Called once per finished episode of the label, with its result line.
    fn episode_ended(&mut self, _entity: Entity, _result: &EpisodeResult) {}
}

/// The policies of a run by strategy label.
#[derive(Resource, Default)]
pub struct ExternalPolicies(pub BTreeMap<String, Box<dyn ExternalPolicy>>);

impl Action {
    /// Actions in Habitat's id order: STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, LOOK_UP,
    /// LOOK_DOWN.
    pub const HABITAT_ORDER: [Action; 6] = [
        Action::Stop,
        Action::MoveForward,
        Action::TurnLeft,
        Action::TurnRight,
        Action::LookUp,
        Action::LookDown,
    ];

    /// The action of a Habitat action id, `None` past 5.
    pub fn from_habitat_id(id: i64) -> Option<Action> {
        usize::try_from(id)
            .ok()
            .and_then(|i| Action::HABITAT_ORDER.get(i).copied())
    }
}
