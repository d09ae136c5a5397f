//! [`TopViewZoom`]: the zoom ratio of a top-view map (TopV-Nav's dynamic map scaling).

use ferret_components::vlm::{TopViewZoom, VlmAnswer};
use ferret_scenes::Category;
use serde::{Deserialize, Serialize};

use super::{Image, PromptFields, Question, Schema, map_image, map_legend, round4};

/// How close a ratio read back must be to an offered one.
const RATIO_TOLERANCE: f32 = 1e-3;

/// `{"ratio": number}`, one of the offered ratios.
#[derive(Serialize, Deserialize)]
pub struct Wire {
    /// The chosen ratio.
    pub ratio: f64,
}

impl Question for TopViewZoom {
    type Answer = f32;
    type Wire = Wire;
    const KIND: &'static str = "top_view_zoom";

    fn target(&self) -> Category {
        self.target
    }

    fn images(&self) -> Vec<Image<'_>> {
        vec![map_image(&self.map)]
    }

    fn prompt_fields(&self, fields: &mut PromptFields) {
        fields.insert("legend", map_legend(&self.map));
        let r: Vec<String> = self.ratios.iter().map(|r| format!("{r:.4}")).collect();
        fields.insert("ratios", r.join(", "));
    }

    fn schema(&self) -> Schema {
        let ratios = self.ratios.iter().map(|&r| round4(r));
        Schema::object([("ratio", Schema::number_of(ratios))])
    }

    /// The offered ratio the answer names (answers carry four decimals).
    fn read(&self, wire: Wire) -> Result<f32, String> {
        let r = wire.ratio as f32;
        self.ratios
            .iter()
            .copied()
            .find(|&x| (x - r).abs() < RATIO_TOLERANCE)
            .ok_or_else(|| format!("ratio: {r} is not offered"))
    }

    fn write(answer: &f32) -> Wire {
        Wire {
            ratio: round4(*answer),
        }
    }

    fn answer_of(answer: VlmAnswer) -> Option<f32> {
        match answer {
            VlmAnswer::TopViewZoom(a) => Some(a),
            _ => None,
        }
    }

    fn into_answer(answer: f32) -> VlmAnswer {
        VlmAnswer::TopViewZoom(answer)
    }
}
