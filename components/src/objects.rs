//! What an agent believes are objects: connected map cells of one category, with Stubborn's
//! evidence (docs/METHODS.md §2.3). Each belief is an entity, a child of its agent.

use bevy_ecs::prelude::*;
use ferret_scenes::Category;

use crate::grid::Cell;

/// One believed object instance.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct ObjectBelief {
    /// The agent whose detections made it.
    pub agent: Entity,
    /// Category it was detected as.
    pub category: Category,
    /// Map cells its detections landed on, sorted.
    pub cells: Vec<Cell>,
    /// Frames in which it was detected (Stubborn's total views).
    pub views: u32,
    /// Σ of its detections' confidences (Stubborn's cumulative confidence).
    pub cumulative_confidence: f32,
    /// Highest confidence seen.
    pub max_confidence: f32,
    /// Highest confidence (≥ 0.9) of a different category detected on its cells.
    pub conflict: f32,
}

/// Targets a verifier rejected: their centres (world `(x, z)`, m). Target cells within 1 m of
/// one are no longer the target; a re-detection farther away may be verified again
/// (docs/METHODS.md §2.6, our choice; fbe_verify, Chain-of-Search and HuLE-Nav).
#[derive(Component, Clone, Debug, Default)]
pub struct RejectedTargets(pub Vec<glam::Vec2>);

/// The agent's object beliefs, by entity.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct KnownObjects(pub Vec<Entity>);
