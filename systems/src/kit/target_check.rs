//! Target check: what a strategy does once the target is on its map or in its view — the
//! target's cells away from rejected candidates, the VLM's verification of a candidate before
//! STOP (PEANUT-LLM's validation idea, HuLE-Nav, Chain-of-Search's RDV), the rejected
//! candidates, and the found-goal routine. A strategy decides *when* to ask; the block asks,
//! books the verdict and keeps the rejected centres.

use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::{AgentPose, CameraPitch};
use ferret_components::episode::Episode;
use ferret_components::grid::{Cell, GridFrame, GridWindow};
use ferret_components::maps::{MapFrame, MapScratch, SemanticMaps};
use ferret_components::objects::RejectedTargets;
use ferret_components::perception::Detections;
use ferret_components::scene_library::LoadedScene;
use ferret_components::sensors::CameraRig;
use ferret_components::vlm::{PixelBox, VerifyTarget};
use ferret_scenes::Category;
use glam::Vec2;

use super::cells::{components_of, largest};
use super::requests::{Asker, Asking};
use crate::vlm::views::capture_view;

/// Detections of COCO classes count from this confidence (docs/METHODS.md §1.8, YOLOv7).
pub const COCO_CONFIDENCE: f32 = 0.8;
/// Cells within this of a rejected candidate's centre are no longer the target (m; our
/// choice: a re-detection farther away may be verified again, docs/METHODS.md §2.6).
const REJECTED_RADIUS_M: f32 = 1.0;

/// The verification state of an agent's target candidate (a component, beside an
/// [`Asking<VerifyTarget>`] slot and [`RejectedTargets`]).
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct TargetCheck {
    /// The VLM said yes to the current candidate (or could not answer).
    pub confirmed: bool,
    /// The centre of the candidate asked about (world x, z), when the asker knew it.
    asked_centre: Option<Vec2>,
    /// The step the last verdict was booked at.
    answered_at: Option<u32>,
}

/// An agent's verification parts in one query: the check, its slot and the rejected centres.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct Verification {
    /// The verification state.
    pub check: &'static mut TargetCheck,
    /// The VerifyTarget slot.
    pub slot: &'static mut Asking<VerifyTarget>,
    /// The rejected candidates' centres.
    pub rejected: &'static mut RejectedTargets,
}

impl VerificationItem<'_, '_> {
    /// Whether to ask at step `steps`: not confirmed, nothing in flight, no verdict this step.
    pub fn may_ask(&self, steps: u32) -> bool {
        !self.check.confirmed && !self.slot.is_waiting() && !self.check.answered_at(steps)
    }

    /// [`TargetCheck::ask`] through this agent's slot.
    pub fn ask(&mut self, by: Asker, question: VerifyTarget, centre: Option<Vec2>) {
        self.check.ask(&mut self.slot, by, question, centre);
    }

    /// [`TargetCheck::read`] through this agent's slot and rejected list.
    pub fn read(&mut self, steps: u32, centre_now: impl FnOnce() -> Option<Vec2>) -> Option<bool> {
        self.check
            .read(&mut self.slot, &mut self.rejected, steps, centre_now)
    }
}

/// What an agent that verifies its target carries.
pub fn target_check_components() -> (TargetCheck, Asking<VerifyTarget>, RejectedTargets) {
    Default::default()
}

impl TargetCheck {
    /// Asks `question` (made by [`verify_question`]); `centre` is the candidate to reject on
    /// a "no" (else the reader names it then).
    pub fn ask(
        &mut self,
        slot: &mut Asking<VerifyTarget>,
        by: Asker,
        question: VerifyTarget,
        centre: Option<Vec2>,
    ) {
        self.asked_centre = centre;
        slot.ask(by, question);
    }

    /// Books a verdict that landed at step `steps`: on "no" the candidate's centre (the one
    /// given when asking, else `centre_now`) is rejected and the candidate unconfirmed; on
    /// "yes", or when the call failed (trust the detector), it is confirmed. Returns the
    /// verdict, `None` when nothing landed.
    pub fn read(
        &mut self,
        slot: &mut Asking<VerifyTarget>,
        rejected: &mut RejectedTargets,
        steps: u32,
        centre_now: impl FnOnce() -> Option<Vec2>,
    ) -> Option<bool> {
        let yes = slot.take()?.answer.is_none_or(|v| v.yes);
        if yes {
            self.confirmed = true;
        } else {
            if let Some(c) = self.asked_centre.take().or_else(centre_now) {
                rejected.0.push(c);
            }
            self.confirmed = false;
        }
        self.asked_centre = None;
        self.answered_at = Some(steps);
        Some(yes)
    }

    /// Whether a verdict was booked at step `steps` (strategies that act on a verdict before
    /// asking again).
    pub fn answered_at(&self, steps: u32) -> bool {
        self.answered_at == Some(steps)
    }
}

/// The VerifyTarget question about the agent's current view (and the detection's box).
pub fn verify_question(
    episode: &Episode,
    scene: &LoadedScene,
    (rig, pose, pitch): (&CameraRig, &AgentPose, &CameraPitch),
    region: Option<PixelBox>,
) -> VerifyTarget {
    VerifyTarget {
        target: episode.spec.category,
        view: capture_view(scene, rig, pose, pitch.0),
        region,
    }
}

/// The box of the largest detection of `target` with at least `min_confidence` (the last of
/// equals).
pub fn target_box(
    detections: &Detections,
    target: Category,
    min_confidence: f32,
) -> Option<PixelBox> {
    detections
        .list
        .iter()
        .filter(|d| d.category == target && d.confidence >= min_confidence)
        .max_by_key(|d| d.pixels)
        .map(|d| d.bbox)
}

/// Whether `p` (world x, z) is away from every rejected candidate.
fn not_rejected(rejected: &[Vec2], p: Vec2) -> bool {
    rejected.iter().all(|r| r.distance(p) > REJECTED_RADIUS_M)
}

/// The target's mapped cells in a window, away from rejected candidates (row-major).
pub fn target_cells(
    semantic: &SemanticMaps,
    target: Category,
    window: &GridWindow,
    frame: &GridFrame,
    rejected: &[Vec2],
) -> Vec<Cell> {
    let mut cells = Vec::new();
    if let Some(layer) = semantic.layer(target) {
        layer.for_each_in_window(window, |c, v| {
            if v > 0 && not_rejected(rejected, frame.centre_xz(c)) {
                cells.push(c);
            }
        });
    }
    cells
}

/// The found-goal routine on the map: the largest 8-connected component of the target's
/// cells (empty when none).
pub fn target_goal(cells: Vec<Cell>) -> Vec<Cell> {
    largest(components_of(cells))
}

/// The centre (world x, z) of some map cells; `None` for none.
pub fn centre_of(cells: &[Cell], frame: &GridFrame) -> Option<Vec2> {
    (!cells.is_empty())
        .then(|| cells.iter().map(|&c| frame.centre_xz(c)).sum::<Vec2>() / cells.len() as f32)
}

/// The target's points this frame: world (x, z) of the pixels of confident target detections,
/// away from rejected candidates.
pub fn detected_target_points(
    episode: &Episode,
    detections: &Detections,
    scratch: &MapScratch,
    frame: &GridFrame,
    rejected: &[Vec2],
) -> Vec<Vec2> {
    scratch
        .detected
        .iter()
        .filter(|(label, _)| {
            let d = detections.list[*label as usize - 1];
            d.category == episode.spec.category && d.confidence >= COCO_CONFIDENCE
        })
        .map(|(_, cell)| frame.centre_xz(*cell))
        .filter(|&p| not_rejected(rejected, p))
        .collect()
}

/// What the point-goal routine reads of the agent's view: this frame's detections, their
/// pixels' map cells, the map frame and the pose (VLFM, Chain-of-Search).
#[derive(QueryData)]
pub struct DetectionView {
    /// This frame's detections.
    pub detections: &'static Detections,
    /// This frame's detected pixels' cells.
    pub scratch: &'static MapScratch,
    /// The map frame.
    pub frame: &'static MapFrame,
    /// The agent's pose.
    pub pose: &'static AgentPose,
}

impl DetectionViewItem<'_, '_> {
    /// The agent in world (x, z).
    pub fn at(&self) -> Vec2 {
        Vec2::new(self.pose.position.x, self.pose.position.z)
    }

    /// The target's points this frame away from `rejected`, and the box of the largest
    /// confident target detection.
    pub fn target_points(
        &self,
        episode: &Episode,
        rejected: &[Vec2],
    ) -> (Vec<Vec2>, Option<PixelBox>) {
        let (detections, scratch) = (self.detections, self.scratch);
        let points = detected_target_points(episode, detections, scratch, &self.frame.0, rejected);
        (
            points,
            target_box(detections, episode.spec.category, COCO_CONFIDENCE),
        )
    }
}
