//! [`TopViewLayout`]: where on a top-view map the target probably is, and how promising each
//! numbered marker's area looks (TopV-Nav).

use std::collections::BTreeMap;

use ferret_components::vlm::{Layout, TopViewLayout, VlmAnswer};
use ferret_scenes::Category;
use serde::{Deserialize, Serialize};

use super::{Image, PromptFields, Question, Schema, map_image, map_legend, round4};

/// `{"target_xy": [x, y], "layout_scores": {"<marker id>": number, …}, "reason": string}`.
#[derive(Serialize, Deserialize)]
pub struct Wire {
    /// Target location in picture pixels.
    pub target_xy: [f64; 2],
    /// Per marker id (as text), the score.
    pub layout_scores: BTreeMap<String, f64>,
    /// The model's stated reason.
    pub reason: String,
}

impl Question for TopViewLayout {
    type Answer = Layout;
    type Wire = Wire;
    const KIND: &'static str = "top_view_layout";

    fn target(&self) -> Category {
        self.target
    }

    fn images(&self) -> Vec<Image<'_>> {
        vec![map_image(&self.map)]
    }

    fn prompt_fields(&self, fields: &mut PromptFields) {
        fields.insert("legend", map_legend(&self.map));
    }

    fn schema(&self) -> Schema {
        let scores = self
            .map
            .markers
            .iter()
            .map(|m| (m.id.to_string(), Schema::number_in(0.0, 1.0)));
        Schema::object([
            ("target_xy", Schema::array(Schema::number(), (2, 2))),
            ("layout_scores", Schema::object(scores)),
            ("reason", Schema::string()),
        ])
    }

    fn read(&self, wire: Wire) -> Result<Layout, String> {
        let layout_scores = self
            .map
            .markers
            .iter()
            .map(|m| match wire.layout_scores.get(&m.id.to_string()) {
                Some(&s) => Ok((m.id, (s as f32).clamp(0.0, 1.0))),
                None => Err(format!("layout_scores: no marker {}", m.id)),
            })
            .collect::<Result<_, String>>()?;
        Ok(Layout {
            target_xy: wire.target_xy.map(|x| x as f32),
            layout_scores,
            reason: wire.reason,
        })
    }

    fn write(answer: &Layout) -> Wire {
        Wire {
            target_xy: answer.target_xy.map(round4),
            layout_scores: answer
                .layout_scores
                .iter()
                .map(|(id, &s)| (id.to_string(), round4(s)))
                .collect(),
            reason: answer.reason.clone(),
        }
    }

    fn answer_of(answer: VlmAnswer) -> Option<Layout> {
        match answer {
            VlmAnswer::TopViewLayout(a) => Some(a),
            _ => None,
        }
    }

    fn into_answer(answer: Layout) -> VlmAnswer {
        VlmAnswer::TopViewLayout(answer)
    }
}
