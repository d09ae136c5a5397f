//! The VLM wire protocol (docs/METHODS.md §3): for each question, its kind, the values its
//! prompt template names, the pictures it sends, the JSON schema of its answer and how the
//! answer reads into the typed one — one module per question behind [`Question`].
//!
//! Answers go over the wire as serde-derived structs (each module's `Wire`); numbers are
//! written with four decimals, so an answer read back is the answer written.
//!
//! - [`object_relevance`], [`direction_scores`], [`verify_target`], [`escape_plan`],
//!   [`top_view_zoom`], [`top_view_layout`], [`view_score`]: the questions.

pub mod direction_scores;
pub mod escape_plan;
pub mod object_relevance;
pub mod top_view_layout;
pub mod top_view_zoom;
pub mod verify_target;
pub mod view_score;

use std::collections::BTreeMap;

use ferret_components::vlm::{
    DirectionScores, EscapePlan, ObjectRelevance, TopViewLayout, TopViewMap, TopViewZoom,
    VerifyTarget, ViewScore, VlmAnswer, VlmQuery, VlmView,
};
use ferret_scenes::Category;
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

use super::schema::Schema;

/// A picture as sent: `(width, height, rgb)` (px, px, row-major sRGB).
pub type Image<'a> = (u32, u32, &'a [u8]);

/// The values a prompt template names, `{name}` → text.
pub type PromptFields = BTreeMap<&'static str, String>;

/// One question of the protocol.
pub trait Question: Clone + Into<VlmQuery> + Send + Sync + 'static {
    /// The typed answer strategies read.
    type Answer: Clone + std::fmt::Debug + PartialEq + Send + Sync + 'static;
    /// The answer as JSON on the wire.
    type Wire: Serialize + DeserializeOwned;
    /// The question's name: its prompt template's file stem and its JSON schema's name.
    const KIND: &'static str;

    /// The goal category asked about.
    fn target(&self) -> Category;
    /// The pictures sent with the question, in order.
    fn images(&self) -> Vec<Image<'_>> {
        Vec::new()
    }
    /// Adds the values the question's template names beyond `{target}`.
    fn prompt_fields(&self, _fields: &mut PromptFields) {}
    /// The JSON schema the answer must follow.
    fn schema(&self) -> Schema;
    /// Reads a wire answer that follows the schema into the typed answer, checking what the
    /// schema cannot say.
    fn read(&self, wire: Self::Wire) -> Result<Self::Answer, String>;
    /// The wire answer of a typed answer (the inverse of [`Question::read`]).
    fn write(answer: &Self::Answer) -> Self::Wire;
    /// The typed answer inside any answer; `None` for an answer to another question.
    fn answer_of(answer: VlmAnswer) -> Option<Self::Answer>;
    /// The typed answer as any answer.
    fn into_answer(answer: Self::Answer) -> VlmAnswer;
}

/// Calls `$body` with `$q` bound to the question inside a [`VlmQuery`] and `$Q` to its type.
macro_rules! with_question {
    ($query:expr, $q:ident: $Q:ident => $body:expr) => {
        match $query {
            VlmQuery::ObjectRelevance($q) => {
                type $Q = ObjectRelevance;
                $body
            }
            VlmQuery::DirectionScores($q) => {
                type $Q = DirectionScores;
                $body
            }
            VlmQuery::VerifyTarget($q) => {
                type $Q = VerifyTarget;
                $body
            }
            VlmQuery::EscapePlan($q) => {
                type $Q = EscapePlan;
                $body
            }
            VlmQuery::TopViewZoom($q) => {
                type $Q = TopViewZoom;
                $body
            }
            VlmQuery::TopViewLayout($q) => {
                type $Q = TopViewLayout;
                $body
            }
            VlmQuery::ViewScore($q) => {
                type $Q = ViewScore;
                $body
            }
        }
    };
}

/// The kind of any question ([`Question::KIND`]).
pub fn kind(query: &VlmQuery) -> &'static str {
    with_question!(query, _q: Q => Q::KIND)
}

/// The target of any question.
pub fn target(query: &VlmQuery) -> Category {
    with_question!(query, q: Q => Q::target(q))
}

/// The pictures of any question.
pub fn images(query: &VlmQuery) -> Vec<Image<'_>> {
    with_question!(query, q: Q => Q::images(q))
}

/// The prompt fields of any question: `{target}` (words, not identifiers) and its own.
pub fn prompt_fields(query: &VlmQuery) -> PromptFields {
    let mut fields = BTreeMap::from([("target", words(target(query)))]);
    with_question!(query, q: Q => Q::prompt_fields(q, &mut fields));
    fields
}

/// The answer schema of any question.
pub fn schema(query: &VlmQuery) -> Schema {
    with_question!(query, q: Q => Q::schema(q))
}

/// Checks a JSON answer against the question's schema and reads it into the typed answer.
pub fn parse_answer(query: &VlmQuery, value: &Value) -> Result<VlmAnswer, String> {
    with_question!(query, q: Q => {
        Q::schema(q).validate(value)?;
        let wire: <Q as Question>::Wire =
            serde_json::from_value(value.clone()).map_err(|e| e.to_string())?;
        Q::read(q, wire).map(Q::into_answer)
    })
}

/// An answer as the JSON a model would send, for the question it answers; `None` when the
/// answer is to another question.
pub fn answer_json(query: &VlmQuery, answer: VlmAnswer) -> Option<Value> {
    with_question!(query, _q: Q => {
        let typed = Q::answer_of(answer)?;
        Some(serde_json::to_value(Q::write(&typed)).expect("a wire answer is plain data"))
    })
}

/// A category as prompt text ("tv monitor", not "tv_monitor").
pub fn words(category: Category) -> String {
    category.name().replace('_', " ")
}

/// A view as sent.
pub fn view_image(view: &VlmView) -> Image<'_> {
    (view.width, view.height, view.rgb.as_slice())
}

/// A top-view map as sent.
pub fn map_image(map: &TopViewMap) -> Image<'_> {
    (map.width, map.height, map.rgb.as_slice())
}

/// The text legend of a top-view map: scale, agent, markers and labelled objects (pixels).
pub fn map_legend(map: &TopViewMap) -> String {
    let mut s = format!(
        "The image is {} x {} pixels, {:.3} m per pixel, x to the right and y down. The agent is at ({:.0}, {:.0}).",
        map.width, map.height, map.metres_per_px, map.agent_px[0], map.agent_px[1]
    );
    for m in &map.markers {
        s.push_str(&format!(
            " Marker {} at ({:.0}, {:.0}).",
            m.id, m.px[0], m.px[1]
        ));
    }
    for o in &map.objects {
        s.push_str(&format!(
            " A {} at ({:.0}, {:.0}).",
            words(o.category),
            o.px[0],
            o.px[1]
        ));
    }
    s
}

/// Four decimals: answers written by the simulated backend read back to the same value.
pub fn round4(x: f32) -> f64 {
    (x as f64 * 1e4).round() / 1e4
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferret_components::agent::Action;
    use ferret_components::vlm::{Layout, MapMarker, Verdict};
    use serde_json::json;

    pub(super) fn view() -> VlmView {
        VlmView {
            width: 2,
            height: 1,
            rgb: vec![0; 6],
            depth: vec![1.0; 2],
            category: vec![None; 2],
            room: vec![None; 2],
            ..Default::default()
        }
    }

    #[test]
    fn every_answer_reads_back_from_its_own_json() {
        let map = TopViewMap {
            markers: vec![MapMarker {
                id: 3,
                px: [1.0, 2.0],
                frontier_cells: 5,
            }],
            ..Default::default()
        };
        let target = Category::Bed;
        let cases: [(VlmQuery, VlmAnswer); 7] = [
            (
                ObjectRelevance {
                    target,
                    categories: vec![Category::Chair, Category::Sofa],
                }
                .into(),
                VlmAnswer::ObjectRelevance(BTreeMap::from([
                    (Category::Chair, 0.4),
                    (Category::Sofa, -0.5),
                ])),
            ),
            (
                DirectionScores {
                    target,
                    views: vec![view(), view()],
                }
                .into(),
                VlmAnswer::DirectionScores(vec![0.25, 0.75]),
            ),
            (
                VerifyTarget {
                    target,
                    view: view(),
                    region: Some([0, 0, 1, 1]),
                }
                .into(),
                VlmAnswer::VerifyTarget(Verdict {
                    yes: true,
                    confidence: 0.9,
                }),
            ),
            (
                EscapePlan {
                    target,
                    view: view(),
                    recent: vec![(Action::MoveForward, true)],
                }
                .into(),
                VlmAnswer::EscapePlan(vec![Action::TurnLeft, Action::MoveForward]),
            ),
            (
                TopViewZoom {
                    target,
                    map: map.clone(),
                    ratios: vec![1.0, 0.5, 1.0 / 3.0, 0.2],
                }
                .into(),
                VlmAnswer::TopViewZoom(0.5),
            ),
            (
                TopViewLayout { target, map }.into(),
                VlmAnswer::TopViewLayout(Layout {
                    target_xy: [10.0, 20.5],
                    layout_scores: BTreeMap::from([(3, 0.75)]),
                    reason: "a bedroom".into(),
                }),
            ),
            (
                ViewScore {
                    target,
                    view: view(),
                }
                .into(),
                VlmAnswer::ViewScore(0.125),
            ),
        ];
        for (query, answer) in cases {
            let json = answer_json(&query, answer.clone()).unwrap();
            let back = parse_answer(&query, &json).unwrap();
            assert_eq!(back, answer, "{}", kind(&query));
            assert!(schema(&query).to_json()["required"].is_array());
        }
        let q: VlmQuery = ViewScore {
            target,
            view: view(),
        }
        .into();
        assert_eq!(answer_json(&q, VlmAnswer::TopViewZoom(0.5)), None);
    }

    #[test]
    fn answers_that_break_the_question_are_refused() {
        let q: VlmQuery = DirectionScores {
            target: Category::Bed,
            views: vec![view(); 3],
        }
        .into();
        assert!(parse_answer(&q, &json!({"probs": [0.5, 0.5]})).is_err());
        let v: VlmQuery = VerifyTarget {
            target: Category::Bed,
            view: view(),
            region: None,
        }
        .into();
        let e = parse_answer(&v, &json!({"answer": "maybe", "confidence": 1})).unwrap_err();
        assert!(e.contains("$.answer"), "{e}");
        let z: VlmQuery = TopViewZoom {
            target: Category::Bed,
            map: TopViewMap::default(),
            ratios: vec![1.0, 0.5],
        }
        .into();
        assert!(parse_answer(&z, &json!({"ratio": 0.25})).is_err());
    }

    #[test]
    fn every_question_names_its_own_fields() {
        let q: VlmQuery = ObjectRelevance {
            target: Category::TvMonitor,
            categories: vec![Category::Sofa, Category::Bed],
        }
        .into();
        let f = prompt_fields(&q);
        assert_eq!(f["target"], "tv monitor");
        assert_eq!(f["categories"], "sofa, bed");
        let e: VlmQuery = EscapePlan {
            target: Category::Bed,
            view: view(),
            recent: vec![(Action::MoveForward, true), (Action::TurnLeft, false)],
        }
        .into();
        assert_eq!(
            prompt_fields(&e)["recent"],
            "MOVE_FORWARD (collided), TURN_LEFT"
        );
        assert_eq!(images(&e).len(), 1);
        assert!(images(&q).is_empty());
    }
}
