//! VLM requests and replies (ARCHITECTURE "VLM requests", docs/METHODS.md §3): the typed questions
//! strategies ask, the pictures they attach, the typed answers with their JSON schemas and
//! parsers, the backend profile and the per-episode accounting.

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use ferret_scenes::{Category, RoomType};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::agent::Action;

/// A picture attached to a request: the sensor's RGB as a model receives it, with the
/// ground truth of each pixel (what it shows). Only the simulated backend reads the ground
/// truth, and only for the pixels of this picture.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VlmView {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Camera heading, Habitat yaw (rad, counter-clockwise from −z).
    pub yaw: f32,
    /// Row-major sRGB, 3 bytes a pixel.
    pub rgb: Vec<u8>,
    /// Planar depth per pixel (m, 0 = no return).
    pub depth: Vec<f32>,
    /// The category of the object seen at each pixel.
    pub category: Vec<Option<Category>>,
    /// The room whose floor or walls each pixel shows.
    pub room: Vec<Option<RoomType>>,
}

impl VlmView {
    /// Pixels in the picture.
    pub fn pixels(&self) -> usize {
        (self.width * self.height) as usize
    }
}

/// A pixel box `[u0, v0, u1, v1)` of a view.
pub type PixelBox = [u32; 4];

/// A numbered key-area marker drawn on a top-view map (TopV-Nav).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapMarker {
    /// Its number on the picture.
    pub id: u32,
    /// Centre in picture pixels `(x, y)`.
    pub px: [f32; 2],
    /// Frontier cells in its area.
    pub frontier_cells: u32,
}

/// An object box drawn with its text label on a top-view map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapObject {
    /// The label drawn.
    pub category: Category,
    /// Centre in picture pixels `(x, y)`.
    pub px: [f32; 2],
}

/// A top-view map picture with its visual prompts, and the legend of what was drawn on it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TopViewMap {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Row-major sRGB, 3 bytes a pixel.
    pub rgb: Vec<u8>,
    /// Map scale (m per picture pixel).
    pub metres_per_px: f32,
    /// The agent in picture pixels `(x, y)`.
    pub agent_px: [f32; 2],
    /// Numbered key-area markers.
    pub markers: Vec<MapMarker>,
    /// Labelled object boxes.
    pub objects: Vec<MapObject>,
    /// Per pixel: whether it shows unexplored space (the colour the legend names "unknown").
    pub unknown: Vec<bool>,
}

/// The questions the seed methods ask (docs/METHODS.md §3).
#[derive(Clone, Debug, PartialEq)]
pub enum VlmQuery {
    /// Relevance of each category to finding the target, in [−1, 1] (HuLE-Nav, TopV-Nav).
    ObjectRelevance {
        /// The goal category.
        target: Category,
        /// Categories to score.
        categories: Vec<Category>,
    },
    /// Which of several views (a circular scan) the target is most likely in; Σ = 1 (HuLE-Nav).
    DirectionScores {
        /// The goal category.
        target: Category,
        /// The views, in scan order.
        views: Vec<VlmView>,
    },
    /// "Is there a <target> in this image (region)?" (HuLE-Nav, CoS verifier, PEANUT-LLM).
    VerifyTarget {
        /// The goal category.
        target: Category,
        /// The picture.
        view: VlmView,
        /// The detection's box, when there is one.
        region: Option<PixelBox>,
    },
    /// Up to 10 actions to get unstuck from the current view (HuLE-Nav).
    EscapePlan {
        /// The goal category.
        target: Category,
        /// The current view (its depth is what the simulated backend reads).
        view: VlmView,
        /// The last actions and whether each collided, oldest first.
        recent: Vec<(Action, bool)>,
    },
    /// The zoom ratio of a top-view map (TopV-Nav's dynamic map scaling).
    TopViewZoom {
        /// The goal category.
        target: Category,
        /// The map picture.
        map: TopViewMap,
        /// The ratios to choose from.
        ratios: Vec<f32>,
    },
    /// A target location and per-marker layout scores on a top-view map (TopV-Nav).
    TopViewLayout {
        /// The goal category.
        target: Category,
        /// The map picture.
        map: TopViewMap,
    },
    /// "Is the target likely ahead?" in [0, 1] (VLFM, Chain-of-Search's view scorer).
    ViewScore {
        /// The goal category.
        target: Category,
        /// The picture.
        view: VlmView,
    },
}

/// A typed answer; each query has one variant.
#[derive(Clone, Debug, PartialEq)]
pub enum VlmAnswer {
    /// Per category relevance in [−1, 1].
    Relevance(BTreeMap<Category, f32>),
    /// Per view probability, Σ = 1.
    Directions(Vec<f32>),
    /// Whether the target is there, with the model's confidence in [0, 1].
    Verify {
        /// Yes or no.
        yes: bool,
        /// Confidence in the answer.
        confidence: f32,
    },
    /// Actions to run open-loop (MOVE_FORWARD, TURN_LEFT or TURN_RIGHT).
    Escape(Vec<Action>),
    /// The chosen zoom ratio.
    Zoom(f32),
    /// Where the target probably is and how promising each marker's area looks.
    Layout {
        /// Target location in picture pixels `(x, y)`, possibly in unknown space.
        target_xy: [f32; 2],
        /// Per marker id, a score in [0, 1].
        layout_scores: BTreeMap<u32, f32>,
        /// The model's stated reason.
        reason: String,
    },
    /// Likelihood that the target lies ahead, in [0, 1].
    ViewScore(f32),
}

impl VlmQuery {
    /// The query's name: the prompt template's file stem and the JSON schema's name.
    pub fn kind(&self) -> &'static str {
        match self {
            VlmQuery::ObjectRelevance { .. } => "object_relevance",
            VlmQuery::DirectionScores { .. } => "direction_scores",
            VlmQuery::VerifyTarget { .. } => "verify_target",
            VlmQuery::EscapePlan { .. } => "escape_plan",
            VlmQuery::TopViewZoom { .. } => "top_view_zoom",
            VlmQuery::TopViewLayout { .. } => "top_view_layout",
            VlmQuery::ViewScore { .. } => "view_score",
        }
    }

    /// The goal category asked about.
    pub fn target(&self) -> Category {
        match self {
            VlmQuery::ObjectRelevance { target, .. }
            | VlmQuery::DirectionScores { target, .. }
            | VlmQuery::VerifyTarget { target, .. }
            | VlmQuery::EscapePlan { target, .. }
            | VlmQuery::TopViewZoom { target, .. }
            | VlmQuery::TopViewLayout { target, .. }
            | VlmQuery::ViewScore { target, .. } => *target,
        }
    }

    /// The pictures sent with the query, in order: `(width, height, rgb)`.
    pub fn images(&self) -> Vec<(u32, u32, &[u8])> {
        fn view(v: &VlmView) -> (u32, u32, &[u8]) {
            (v.width, v.height, v.rgb.as_slice())
        }
        match self {
            VlmQuery::ObjectRelevance { .. } => Vec::new(),
            VlmQuery::DirectionScores { views, .. } => views.iter().map(view).collect(),
            VlmQuery::VerifyTarget { view: v, .. }
            | VlmQuery::EscapePlan { view: v, .. }
            | VlmQuery::ViewScore { view: v, .. } => vec![view(v)],
            VlmQuery::TopViewZoom { map, .. } | VlmQuery::TopViewLayout { map, .. } => {
                vec![(map.width, map.height, map.rgb.as_slice())]
            }
        }
    }

    /// The values a prompt template may name, `{name}` → text.
    pub fn prompt_fields(&self) -> BTreeMap<&'static str, String> {
        let mut f = BTreeMap::from([("target", self.target().name().replace('_', " "))]);
        match self {
            VlmQuery::ObjectRelevance { categories, .. } => {
                let names: Vec<&str> = categories.iter().map(|c| c.name()).collect();
                f.insert("categories", names.join(", "));
            }
            VlmQuery::DirectionScores { views, .. } => {
                f.insert("views", views.len().to_string());
            }
            VlmQuery::VerifyTarget { region, .. } => {
                let r = match region {
                    Some([u0, v0, u1, v1]) => {
                        format!("the region x {u0}..{u1}, y {v0}..{v1} (pixels) of the image")
                    }
                    None => "the image".to_string(),
                };
                f.insert("region", r);
            }
            VlmQuery::EscapePlan { recent, .. } => {
                let text: Vec<String> = recent
                    .iter()
                    .map(|(a, hit)| {
                        format!(
                            "{}{}",
                            action_name(*a),
                            if *hit { " (collided)" } else { "" }
                        )
                    })
                    .collect();
                f.insert("recent", text.join(", "));
            }
            VlmQuery::TopViewZoom { map, ratios, .. } => {
                f.insert("legend", map_legend(map));
                let r: Vec<String> = ratios.iter().map(|r| format!("{r:.4}")).collect();
                f.insert("ratios", r.join(", "));
            }
            VlmQuery::TopViewLayout { map, .. } => {
                f.insert("legend", map_legend(map));
            }
            VlmQuery::ViewScore { .. } => {}
        }
        f
    }

    /// The JSON schema the answer must follow (sent as `response_format`).
    pub fn json_schema(&self) -> Value {
        let number = |lo: f64, hi: f64| json!({"type": "number", "minimum": lo, "maximum": hi});
        let object = |props: Value, required: &[&str]| {
            json!({"type": "object", "properties": props, "required": required,
                   "additionalProperties": false})
        };
        match self {
            VlmQuery::ObjectRelevance { categories, .. } => {
                let props: serde_json::Map<String, Value> = categories
                    .iter()
                    .map(|c| (c.name().to_string(), number(-1.0, 1.0)))
                    .collect();
                let names: Vec<&str> = categories.iter().map(|c| c.name()).collect();
                object(
                    json!({"scores": object(Value::Object(props), &names)}),
                    &["scores"],
                )
            }
            VlmQuery::DirectionScores { views, .. } => object(
                json!({"probs": {"type": "array", "items": number(0.0, 1.0),
                                  "minItems": views.len(), "maxItems": views.len()}}),
                &["probs"],
            ),
            VlmQuery::VerifyTarget { .. } => object(
                json!({"answer": {"type": "string", "enum": ["yes", "no"]},
                       "confidence": number(0.0, 1.0)}),
                &["answer", "confidence"],
            ),
            VlmQuery::EscapePlan { .. } => object(
                json!({"actions": {"type": "array", "minItems": 1, "maxItems": 10,
                    "items": {"type": "string",
                              "enum": ["MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT"]}}}),
                &["actions"],
            ),
            VlmQuery::TopViewZoom { ratios, .. } => {
                let r: Vec<f64> = ratios.iter().map(|&r| round4(r)).collect();
                object(json!({"ratio": {"type": "number", "enum": r}}), &["ratio"])
            }
            VlmQuery::TopViewLayout { map, .. } => {
                let props: serde_json::Map<String, Value> = map
                    .markers
                    .iter()
                    .map(|m| (m.id.to_string(), number(0.0, 1.0)))
                    .collect();
                let ids: Vec<String> = map.markers.iter().map(|m| m.id.to_string()).collect();
                let ids: Vec<&str> = ids.iter().map(String::as_str).collect();
                object(
                    json!({"target_xy": {"type": "array", "items": {"type": "number"},
                                         "minItems": 2, "maxItems": 2},
                           "layout_scores": object(Value::Object(props), &ids),
                           "reason": {"type": "string"}}),
                    &["target_xy", "layout_scores", "reason"],
                )
            }
            VlmQuery::ViewScore { .. } => object(json!({"score": number(0.0, 1.0)}), &["score"]),
        }
    }

    /// Reads a JSON answer that already follows [`VlmQuery::json_schema`] into the typed
    /// answer; checks what a schema cannot say (directions are renormalised to Σ = 1).
    pub fn parse_answer(&self, v: &Value) -> Result<VlmAnswer, String> {
        let num = |v: &Value, what: &str| {
            v.as_f64()
                .map(|x| x as f32)
                .ok_or_else(|| format!("{what}: not a number"))
        };
        match self {
            VlmQuery::ObjectRelevance { categories, .. } => {
                let scores = &v["scores"];
                let mut out = BTreeMap::new();
                for &c in categories {
                    out.insert(c, num(&scores[c.name()], c.name())?.clamp(-1.0, 1.0));
                }
                Ok(VlmAnswer::Relevance(out))
            }
            VlmQuery::DirectionScores { views, .. } => {
                let probs = v["probs"].as_array().ok_or("probs: not an array")?;
                if probs.len() != views.len() {
                    return Err(format!(
                        "probs: {} values for {} views",
                        probs.len(),
                        views.len()
                    ));
                }
                let p: Vec<f32> = probs
                    .iter()
                    .map(|x| num(x, "probs").map(|x| x.max(0.0)))
                    .collect::<Result<_, _>>()?;
                let sum: f32 = p.iter().sum();
                if sum <= 0.0 {
                    return Err("probs: all zero".into());
                }
                Ok(VlmAnswer::Directions(p.iter().map(|x| x / sum).collect()))
            }
            VlmQuery::VerifyTarget { .. } => {
                let yes = match v["answer"].as_str() {
                    Some("yes") => true,
                    Some("no") => false,
                    _ => return Err("answer: not \"yes\" or \"no\"".into()),
                };
                let confidence = num(&v["confidence"], "confidence")?.clamp(0.0, 1.0);
                Ok(VlmAnswer::Verify { yes, confidence })
            }
            VlmQuery::EscapePlan { .. } => {
                let list = v["actions"].as_array().ok_or("actions: not an array")?;
                let actions = list
                    .iter()
                    .take(10)
                    .map(|a| match a.as_str() {
                        Some("MOVE_FORWARD") => Ok(Action::MoveForward),
                        Some("TURN_LEFT") => Ok(Action::TurnLeft),
                        Some("TURN_RIGHT") => Ok(Action::TurnRight),
                        _ => Err(format!("actions: {a} is not an action")),
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                Ok(VlmAnswer::Escape(actions))
            }
            VlmQuery::TopViewZoom { ratios, .. } => {
                let r = num(&v["ratio"], "ratio")?;
                ratios
                    .iter()
                    .copied()
                    .find(|&x| (x - r).abs() < 1e-3)
                    .map(VlmAnswer::Zoom)
                    .ok_or_else(|| format!("ratio: {r} is not offered"))
            }
            VlmQuery::TopViewLayout { map, .. } => {
                let xy = v["target_xy"].as_array().ok_or("target_xy: not an array")?;
                if xy.len() != 2 {
                    return Err("target_xy: not two numbers".into());
                }
                let target_xy = [num(&xy[0], "target_xy")?, num(&xy[1], "target_xy")?];
                let mut layout_scores = BTreeMap::new();
                for m in &map.markers {
                    let s = num(&v["layout_scores"][m.id.to_string()], "layout_scores")?;
                    layout_scores.insert(m.id, s.clamp(0.0, 1.0));
                }
                let reason = v["reason"].as_str().unwrap_or_default().to_string();
                Ok(VlmAnswer::Layout {
                    target_xy,
                    layout_scores,
                    reason,
                })
            }
            VlmQuery::ViewScore { .. } => Ok(VlmAnswer::ViewScore(
                num(&v["score"], "score")?.clamp(0.0, 1.0),
            )),
        }
    }
}

impl VlmAnswer {
    /// The answer as the JSON a model would send (the inverse of [`VlmQuery::parse_answer`]).
    pub fn to_json(&self) -> Value {
        match self {
            VlmAnswer::Relevance(scores) => {
                let m: serde_json::Map<String, Value> = scores
                    .iter()
                    .map(|(c, s)| (c.name().to_string(), json!(round4(*s))))
                    .collect();
                json!({ "scores": m })
            }
            VlmAnswer::Directions(p) => {
                json!({"probs": p.iter().map(|&x| round4(x)).collect::<Vec<_>>()})
            }
            VlmAnswer::Verify { yes, confidence } => {
                json!({"answer": if *yes { "yes" } else { "no" }, "confidence": round4(*confidence)})
            }
            VlmAnswer::Escape(actions) => {
                json!({"actions": actions.iter().map(|&a| action_name(a)).collect::<Vec<_>>()})
            }
            VlmAnswer::Zoom(r) => json!({ "ratio": round4(*r) }),
            VlmAnswer::Layout {
                target_xy,
                layout_scores,
                reason,
            } => {
                let m: serde_json::Map<String, Value> = layout_scores
                    .iter()
                    .map(|(id, s)| (id.to_string(), json!(round4(*s))))
                    .collect();
                json!({"target_xy": [round4(target_xy[0]), round4(target_xy[1])],
                       "layout_scores": m, "reason": reason})
            }
            VlmAnswer::ViewScore(s) => json!({ "score": round4(*s) }),
        }
    }
}

/// Four decimals: answers written by the simulated backend read back to the same value.
fn round4(x: f32) -> f64 {
    (x as f64 * 1e4).round() / 1e4
}

/// Habitat's name of an action.
pub fn action_name(a: Action) -> &'static str {
    match a {
        Action::Stop => "STOP",
        Action::MoveForward => "MOVE_FORWARD",
        Action::TurnLeft => "TURN_LEFT",
        Action::TurnRight => "TURN_RIGHT",
        Action::LookUp => "LOOK_UP",
        Action::LookDown => "LOOK_DOWN",
    }
}

/// The text legend of a top-view map: scale, agent, markers and labelled objects.
fn map_legend(map: &TopViewMap) -> String {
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
            o.category.name().replace('_', " "),
            o.px[0],
            o.px[1]
        ));
    }
    s
}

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
        query: VlmQuery,
    ) -> Self {
        VlmRequest {
            agent,
            query,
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

/// Which backend answers, and how (`config/vlm/*.ron`). One profile holds the settings of
/// both kinds; each reads its own.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VlmProfile {
    /// `"simulated"` or `"openai"`.
    pub backend: String,
    /// Model name (sent to the server; part of the cache key).
    pub model: String,
    /// Simulated: probability a "yes" that should be is answered "no" (docs/METHODS.md §3).
    pub verify_fnr: f32,
    /// Simulated: probability a "no" that should be is answered "yes".
    pub verify_fpr: f32,
    /// Simulated: standard deviation of the noise added to scores.
    pub score_noise: f32,
    /// Simulated: probability that a score query answers as if the target were in view.
    pub hallucination_rate: f32,
    /// Simulated: latency reported per call (s; PEANUT-LLM: one GPT-4o call ≈ 2.6 s).
    pub latency_s: f64,
    /// Simulated: prompt tokens per call without images.
    pub tokens_text: u32,
    /// Simulated: prompt tokens per attached image (GPT-4o's 512 × 512 tile count for a
    /// 640 × 480 picture: 85 + 4 × 170).
    pub tokens_per_image: u32,
    /// Simulated: completion tokens per call.
    pub tokens_out: u32,
    /// OpenAI: base URL up to `/v1`.
    pub base_url: String,
    /// OpenAI: the environment variable holding the API key (never written anywhere).
    pub api_key_env: String,
    /// OpenAI: requests in flight at most.
    pub max_concurrency: usize,
    /// OpenAI: per-request timeout (s).
    pub timeout_s: f64,
    /// OpenAI: retries after a timeout, a 429 or a 5xx.
    pub retries: u32,
    /// OpenAI: first backoff (s), doubled on every retry.
    pub backoff_s: f64,
    /// OpenAI: sampling temperature.
    pub temperature: f32,
    /// OpenAI: completion token cap.
    pub max_tokens: u32,
}

impl Default for VlmProfile {
    fn default() -> Self {
        VlmProfile {
            backend: "simulated".into(),
            model: "ferret-simulated-1".into(),
            verify_fnr: 0.05,
            verify_fpr: 0.10,
            score_noise: 0.05,
            hallucination_rate: 0.02,
            latency_s: 2.6,
            tokens_text: 120,
            tokens_per_image: 765,
            tokens_out: 30,
            base_url: "http://localhost:8000/v1".into(),
            api_key_env: "OPENAI_API_KEY".into(),
            max_concurrency: 4,
            timeout_s: 60.0,
            retries: 3,
            backoff_s: 1.0,
            temperature: 0.0,
            max_tokens: 512,
        }
    }
}

/// Profiles shipped inside the binary (`config/vlm/`).
pub const EMBEDDED_VLM_PROFILES: [(&str, &str); 2] = [
    ("simulated", include_str!("../../config/vlm/simulated.ron")),
    ("openai", include_str!("../../config/vlm/openai.ron")),
];

impl VlmProfile {
    /// An embedded profile by name.
    pub fn builtin(name: &str) -> Option<VlmProfile> {
        let (_, text) = EMBEDDED_VLM_PROFILES.iter().find(|(n, _)| *n == name)?;
        ron::from_str(text).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view() -> VlmView {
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
        let cases = [
            (
                VlmQuery::ObjectRelevance {
                    target: Category::Bed,
                    categories: vec![Category::Chair, Category::Sofa],
                },
                VlmAnswer::Relevance(BTreeMap::from([
                    (Category::Chair, 0.4),
                    (Category::Sofa, -0.5),
                ])),
            ),
            (
                VlmQuery::DirectionScores {
                    target: Category::Bed,
                    views: vec![view(), view()],
                },
                VlmAnswer::Directions(vec![0.25, 0.75]),
            ),
            (
                VlmQuery::VerifyTarget {
                    target: Category::Bed,
                    view: view(),
                    region: Some([0, 0, 1, 1]),
                },
                VlmAnswer::Verify {
                    yes: true,
                    confidence: 0.9,
                },
            ),
            (
                VlmQuery::EscapePlan {
                    target: Category::Bed,
                    view: view(),
                    recent: vec![(Action::MoveForward, true)],
                },
                VlmAnswer::Escape(vec![Action::TurnLeft, Action::MoveForward]),
            ),
            (
                VlmQuery::TopViewZoom {
                    target: Category::Bed,
                    map: map.clone(),
                    ratios: vec![1.0, 0.5, 1.0 / 3.0, 0.2],
                },
                VlmAnswer::Zoom(0.5),
            ),
            (
                VlmQuery::TopViewLayout {
                    target: Category::Bed,
                    map,
                },
                VlmAnswer::Layout {
                    target_xy: [10.0, 20.5],
                    layout_scores: BTreeMap::from([(3, 0.75)]),
                    reason: "a bedroom".into(),
                },
            ),
            (
                VlmQuery::ViewScore {
                    target: Category::Bed,
                    view: view(),
                },
                VlmAnswer::ViewScore(0.125),
            ),
        ];
        for (query, answer) in cases {
            let back = query.parse_answer(&answer.to_json()).unwrap();
            assert_eq!(back, answer, "{}", query.kind());
            assert!(query.json_schema()["required"].is_array());
        }
    }

    #[test]
    fn embedded_profiles_parse() {
        assert_eq!(
            VlmProfile::builtin("simulated").unwrap().backend,
            "simulated"
        );
        assert_eq!(VlmProfile::builtin("openai").unwrap().backend, "openai");
    }

    #[test]
    fn answers_that_break_the_query_are_refused() {
        let q = VlmQuery::DirectionScores {
            target: Category::Bed,
            views: vec![view(); 3],
        };
        assert!(q.parse_answer(&json!({"probs": [0.5, 0.5]})).is_err());
        let v = VlmQuery::VerifyTarget {
            target: Category::Bed,
            view: view(),
            region: None,
        };
        assert!(
            v.parse_answer(&json!({"answer": "maybe", "confidence": 1}))
                .is_err()
        );
        let z = VlmQuery::TopViewZoom {
            target: Category::Bed,
            map: TopViewMap::default(),
            ratios: vec![1.0, 0.5],
        };
        assert!(z.parse_answer(&json!({"ratio": 0.25})).is_err());
    }
}
