//! The questions the seed methods ask (docs/METHODS.md §3) and their typed answers, as data.
//! What each one looks like on the wire (kind, prompt fields, images, JSON schema, parsing)
//! is the VLM protocol's business (`ferret_systems::vlm::protocol`, one module per question).

use std::collections::BTreeMap;

use ferret_scenes::Category;

use super::pictures::{PixelBox, TopViewMap, VlmView};
use crate::agent::Action;

/// Relevance of each category to finding the target, in [−1, 1] (HuLE-Nav, TopV-Nav, L3MVN).
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectRelevance {
    /// The goal category.
    pub target: Category,
    /// Categories to score.
    pub categories: Vec<Category>,
}

/// Which of several views (a circular scan) the target is most likely in; Σ = 1 (HuLE-Nav).
#[derive(Clone, Debug, PartialEq)]
pub struct DirectionScores {
    /// The goal category.
    pub target: Category,
    /// The views, in scan order.
    pub views: Vec<VlmView>,
}

/// "Is there a <target> in this image (region)?" (HuLE-Nav, CoS verifier, PEANUT-LLM).
#[derive(Clone, Debug, PartialEq)]
pub struct VerifyTarget {
    /// The goal category.
    pub target: Category,
    /// The picture.
    pub view: VlmView,
    /// The detection's box, when there is one.
    pub region: Option<PixelBox>,
}

/// Up to 10 actions to get unstuck from the current view (HuLE-Nav).
#[derive(Clone, Debug, PartialEq)]
pub struct EscapePlan {
    /// The goal category.
    pub target: Category,
    /// The current view (its depth is what the simulated backend reads).
    pub view: VlmView,
    /// The last actions and whether each collided, oldest first.
    pub recent: Vec<(Action, bool)>,
}

/// The zoom ratio of a top-view map (TopV-Nav's dynamic map scaling).
#[derive(Clone, Debug, PartialEq)]
pub struct TopViewZoom {
    /// The goal category.
    pub target: Category,
    /// The map picture.
    pub map: TopViewMap,
    /// The ratios to choose from.
    pub ratios: Vec<f32>,
}

/// A target location and per-marker layout scores on a top-view map (TopV-Nav).
#[derive(Clone, Debug, PartialEq)]
pub struct TopViewLayout {
    /// The goal category.
    pub target: Category,
    /// The map picture.
    pub map: TopViewMap,
}

/// "Is the target likely ahead?" in [0, 1] (VLFM, Chain-of-Search's view scorer).
#[derive(Clone, Debug, PartialEq)]
pub struct ViewScore {
    /// The goal category.
    pub target: Category,
    /// The picture.
    pub view: VlmView,
}

/// The answer to a [`VerifyTarget`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verdict {
    /// Whether the target is there.
    pub yes: bool,
    /// The model's confidence in the answer, in [0, 1].
    pub confidence: f32,
}

/// The answer to a [`TopViewLayout`].
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Target location in picture pixels `(x, y)`, possibly in unknown space.
    pub target_xy: [f32; 2],
    /// Per marker id, a score in [0, 1].
    pub layout_scores: BTreeMap<u32, f32>,
    /// The model's stated reason.
    pub reason: String,
}

/// Declares the question and answer enums, one variant per question, and the conversions.
macro_rules! questions {
    ($($(#[$doc:meta])* $name:ident => $answer:ty),* $(,)?) => {
        /// Any question, as a request carries it.
        #[derive(Clone, Debug, PartialEq)]
        pub enum VlmQuery {
            $($(#[$doc])* $name($name),)*
        }

        /// Any typed answer; the variant names the question it answers.
        #[derive(Clone, Debug, PartialEq)]
        pub enum VlmAnswer {
            $($(#[$doc])* $name($answer),)*
        }

        $(impl From<$name> for VlmQuery {
            fn from(q: $name) -> VlmQuery {
                VlmQuery::$name(q)
            }
        })*
    };
}

questions! {
    /// Per category relevance in [−1, 1].
    ObjectRelevance => BTreeMap<Category, f32>,
    /// Per view probability, Σ = 1.
    DirectionScores => Vec<f32>,
    /// Yes or no, with a confidence.
    VerifyTarget => Verdict,
    /// Actions to run open-loop (MOVE_FORWARD, TURN_LEFT or TURN_RIGHT).
    EscapePlan => Vec<Action>,
    /// The chosen zoom ratio.
    TopViewZoom => f32,
    /// Target location, marker scores and reason.
    TopViewLayout => Layout,
    /// Likelihood that the target lies ahead, in [0, 1].
    ViewScore => f32,
}
