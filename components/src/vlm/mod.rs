//! VLM requests and replies (ARCHITECTURE "VLM requests", docs/METHODS.md §3): the request and
//! reply components, the questions and answers they carry, the pictures attached, the backend
//! profile and the per-episode accounting. The wire protocol lives in `ferret_systems::vlm`.
//!
//! - [`questions`]: the seven questions and their typed answers.
//! - [`pictures`]: sensor views and top-view maps.
//! - [`profile`]: backend profiles.

pub mod pictures;
pub mod profile;
pub mod questions;

use bevy_ecs::prelude::*;

pub use pictures::{MapMarker, MapObject, PixelBox, TopViewMap, VlmView};
pub use profile::{EMBEDDED_VLM_PROFILES, VlmProfile};
pub use questions::{
    DirectionScores, EscapePlan, Layout, ObjectRelevance, TopViewLayout, TopViewZoom, Verdict,
    VerifyTarget, ViewScore, VlmAnswer, VlmQuery,
};

/// A question in flight: an entity of its own, answered by a [`VlmReply`] on the same entity.
#[derive(Component, Clone, Debug)]
pub struct VlmRequest {
    /// The asking agent.
    pub agent: Entity,
    /// The question.
    pub query: VlmQuery,
    /// The agent's step when it asked.
    pub issued_at_step: u32,
    /// The episode's seed: the simulated backend draws its noise from a hash of the request
    /// and this seed.
    pub seed: u64,
}

impl VlmRequest {
    /// `agent`'s question at its step `step` of `episode` (whose seed it carries).
    pub fn new(
        agent: Entity,
        episode: &crate::episode::Episode,
        step: u32,
        query: impl Into<VlmQuery>,
    ) -> Self {
        VlmRequest {
            agent,
            query: query.into(),
            issued_at_step: step,
            seed: episode.seed,
        }
    }
}

/// The answer to a [`VlmRequest`], inserted on the request's entity.
#[derive(Component, Clone, Debug)]
pub struct VlmReply {
    /// The typed answer; `None` when the request failed for good (see `error`).
    pub answer: Option<VlmAnswer>,
    /// Time the call took (s; simulated for the simulated backend).
    pub latency_s: f64,
    /// Prompt tokens.
    pub tokens_in: u32,
    /// Completion tokens.
    pub tokens_out: u32,
    /// Served from the on-disk cache.
    pub cached: bool,
    /// Why there is no answer: transport failure, timeout or an answer that did not parse.
    pub error: Option<String>,
}

/// Per-episode VLM accounting on the agent, copied into its result.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct VlmStats {
    /// Replies received (answered or failed).
    pub calls: u32,
    /// Of those, failures (no answer).
    pub failures: u32,
    /// Summed latency (s).
    pub latency_s: f64,
    /// Prompt tokens.
    pub tokens_in: u64,
    /// Completion tokens.
    pub tokens_out: u64,
}
