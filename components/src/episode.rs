//! Episodes: what is asked, under which rules, and what came of it (docs/TASK.md §1–3).

use bevy_ecs::prelude::*;
use ferret_scenes::Category;
use ferret_scenes::limits;
use glam::Vec3;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::scene_library::SceneHandle;

/// How success is judged at STOP (docs/TASK.md §1.3).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub enum SuccessRule {
    /// Geodesic distance to the nearest view point < radius (m): Habitat's default.
    ViewPoints {
        /// Radius (m), 0.1 by default.
        #[serde(deserialize_with = "limits::length_m")]
        radius: f32,
    },
    /// XZ distance to the nearest target footprint ≤ radius (m), no visibility test
    /// (Stubborn, Chain-of-Search).
    ObjectDistance {
        /// Radius (m), 1.0 by default.
        #[serde(deserialize_with = "limits::length_m")]
        radius: f32,
    },
}

impl SuccessRule {
    /// Short name written in results.
    pub fn name(&self) -> String {
        match self {
            SuccessRule::ViewPoints { radius } => format!("view_points_{radius}"),
            SuccessRule::ObjectDistance { radius } => format!("object_distance_{radius}"),
        }
    }
}

/// Task rules shared by every episode of a run.
#[derive(Resource, Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct TaskConfig {
    /// Actions per episode, STOP included (Habitat: 500).
    #[serde(deserialize_with = "limits::steps")]
    pub step_limit: u32,
    /// Success test at STOP.
    pub success: SuccessRule,
    /// Forward step (m).
    #[serde(deserialize_with = "limits::length_m")]
    pub forward_m: f32,
    /// Turn step (degrees).
    #[serde(deserialize_with = "limits::angle_deg")]
    pub turn_deg: f32,
    /// Tilt step (degrees).
    #[serde(deserialize_with = "limits::angle_deg")]
    pub tilt_deg: f32,
    /// GT-exploration threshold: share of the GT semantic frame on target instances (Stubborn: 0.8 %).
    #[serde(deserialize_with = "limits::share")]
    pub gt_explored_fraction: f32,
    /// Resolution of the GT semantic probe that measures it, (width, height). Our choice:
    /// 80 × 60, a 4× coarser lattice over Habitat's 79° frame; the share is resolution-free.
    #[serde(deserialize_with = "limits::image_size")]
    pub gt_probe: (u32, u32),
    /// Plateau: no displacement beyond `plateau_radius_m` within this many steps (Stubborn).
    #[serde(deserialize_with = "limits::steps")]
    pub plateau_steps: u32,
    /// Plateau radius (m).
    #[serde(deserialize_with = "limits::length_m")]
    pub plateau_radius_m: f32,
}

impl Default for TaskConfig {
    fn default() -> Self {
        TaskConfig {
            step_limit: 500,
            success: SuccessRule::ViewPoints { radius: 0.1 },
            forward_m: 0.25,
            turn_deg: 30.0,
            tilt_deg: 30.0,
            gt_explored_fraction: 0.008,
            gt_probe: (80, 60),
            plateau_steps: 100,
            plateau_radius_m: 1.0,
        }
    }
}

/// Identity of an episode: its scene and its index there (Habitat's loader keys by index).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EpisodeKey {
    /// Scene id.
    pub scene_id: String,
    /// Index within the scene's episodes.
    pub index: u32,
}

impl EpisodeKey {
    /// `scene_id:index`, the `episode_id` of result lines.
    pub fn id(&self) -> String {
        format!("{}:{}", self.scene_id, self.index)
    }
}

/// What an episode asks: find `category` in `scene` starting from the start pose.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeSpec {
    /// Identity.
    pub key: EpisodeKey,
    /// The scene.
    pub scene: SceneHandle,
    /// Goal category.
    pub category: Category,
    /// Start base point (m).
    pub start_position: Vec3,
    /// Start yaw (rad).
    pub start_yaw: f32,
    /// Geodesic distance stored with the episode (m); metrics measure d0 again at reset.
    pub info_geodesic_m: f32,
}

/// The episode an agent is running, with its strategy (one agent per episode × strategy).
#[derive(Component, Clone, Debug)]
pub struct Episode {
    /// What is asked.
    pub spec: EpisodeSpec,
    /// Strategy name as registered.
    pub strategy: String,
    /// Strategy label in results (name, or name/variant for parameterised runs).
    pub strategy_label: String,
    /// Seed of the episode RNG (from suite seed, episode key and strategy).
    pub seed: u64,
    /// Geodesic distance from the start to the goal measured at reset (m).
    pub d0_m: f32,
}

/// The episode's own random stream; every random draw of an agent comes from here.
#[derive(Component, Clone, Debug)]
pub struct EpisodeRng(pub ChaCha8Rng);

/// Measurements accumulated while the episode runs.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct Measures {
    /// First step at which the target covered the GT-exploration share of the probe frame.
    pub gt_first_seen_step: Option<u32>,
    /// Schedule runs the episode has been alive (guards against strategies that never act).
    pub ticks: u32,
    /// VLM calls made so far.
    pub vlm: crate::vlm::VlmStats,
}

/// Marks an agent whose episode has ended; the runner collects and despawns it.
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct EpisodeEnded;

/// Automatic label of a failed episode (docs/TASK.md §3.1).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum FailureMode {
    /// All view points are on another storey.
    Stairs,
    /// Stopped within 2 m of a target, not where it is in view.
    Localization,
    /// Stopped far from any target: took something else for it.
    Misidentify,
    /// Trapped: no 1 m displacement within 100 steps.
    Plateau,
    /// The target was in view but the agent never stopped at it.
    Detection,
    /// Went round in circles.
    Loop,
    /// Ran out of steps without seeing the target.
    Explore,
}

impl FailureMode {
    /// Every label.
    pub const ALL: [FailureMode; 7] = [
        FailureMode::Stairs,
        FailureMode::Localization,
        FailureMode::Misidentify,
        FailureMode::Plateau,
        FailureMode::Detection,
        FailureMode::Loop,
        FailureMode::Explore,
    ];

    /// The label as `episodes.jsonl` writes it (its serde name).
    pub fn name(self) -> &'static str {
        match self {
            FailureMode::Stairs => "stairs",
            FailureMode::Localization => "localization",
            FailureMode::Misidentify => "misidentify",
            FailureMode::Plateau => "plateau",
            FailureMode::Detection => "detection",
            FailureMode::Loop => "loop",
            FailureMode::Explore => "explore",
        }
    }
}

/// One finished episode: a line of `episodes.jsonl` (docs/TASK.md §3, §5).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct EpisodeResult {
    /// `scene_id:index`.
    pub episode_id: String,
    /// Scene id.
    pub scene_id: String,
    /// Index within the scene.
    pub episode_index: u32,
    /// Goal category.
    pub object_category: String,
    /// Strategy label.
    pub strategy: String,
    /// `ok`, or `failed_run` when the episode could not be run to its end (excluded from means).
    pub status: String,
    /// Seed of the episode RNG.
    pub seed: u64,
    /// Success rule name.
    pub success_rule: String,
    /// 1 if successful.
    pub success: f64,
    /// Success weighted by path length.
    pub spl: f64,
    /// Soft SPL.
    pub soft_spl: f64,
    /// Geodesic distance to goal at the end (m); null when off the grid.
    pub distance_to_goal: Option<f64>,
    /// Actions taken.
    pub num_steps: u32,
    /// Σ 3-D displacement (m).
    pub path_length: f64,
    /// Geodesic start distance measured at reset (m).
    pub start_geodesic_distance: f64,
    /// Whether STOP was called.
    pub stop_called: bool,
    /// STOP called and failed (Chain-of-Search's NE).
    pub wrong_stop: bool,
    /// Forward moves cut short.
    pub collisions: u32,
    /// The target covered the GT-exploration share at some step.
    pub gt_explored: bool,
    /// First such step.
    pub gt_first_seen_step: Option<u32>,
    /// Trapped for 100 steps within 1 m.
    pub plateau: bool,
    /// Fraction of steps within 0.5 m of a position held ≥ 50 steps earlier.
    pub revisit: f64,
    /// XZ distance at the end to the nearest target footprint (m).
    pub distance_to_object: f64,
    /// Ever left the start storey.
    pub travel_stairs: bool,
    /// Failure label, null on success.
    pub failure_mode: Option<FailureMode>,
    /// VLM calls made.
    pub vlm_calls: u32,
    /// Of those, calls that failed for good (transport, timeout, invalid answer).
    #[serde(default)]
    pub vlm_failures: u32,
    /// Summed VLM latency (s, simulated for the simulated backend).
    pub vlm_latency_s: f64,
    /// Prompt tokens.
    pub vlm_tokens_in: u64,
    /// Completion tokens.
    pub vlm_tokens_out: u64,
    /// Why a `failed_run` failed, when something said (an external policy's error).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}
