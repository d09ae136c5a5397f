//! [`DirectionScores`]: which view of a circular scan the target is most likely in (Σ = 1).

use ferret_components::vlm::{DirectionScores, VlmAnswer};
use ferret_scenes::Category;
use serde::{Deserialize, Serialize};

use super::{Image, PromptFields, Question, Schema, round4, view_image};

/// `{"probs": [number, …]}`, one probability per view in scan order.
#[derive(Serialize, Deserialize)]
pub struct Wire {
    /// Per view, the probability.
    pub probs: Vec<f64>,
}

impl Question for DirectionScores {
    type Answer = Vec<f32>;
    type Wire = Wire;
    const KIND: &'static str = "direction_scores";

    fn target(&self) -> Category {
        self.target
    }

    fn images(&self) -> Vec<Image<'_>> {
        self.views.iter().map(view_image).collect()
    }

    fn prompt_fields(&self, fields: &mut PromptFields) {
        fields.insert("views", self.views.len().to_string());
    }

    fn schema(&self) -> Schema {
        let n = self.views.len();
        Schema::object([("probs", Schema::array(Schema::number_in(0.0, 1.0), (n, n)))])
    }

    /// Renormalised to Σ = 1 (a model's probabilities rarely sum to exactly one).
    fn read(&self, wire: Wire) -> Result<Vec<f32>, String> {
        if wire.probs.len() != self.views.len() {
            return Err(format!(
                "probs: {} values for {} views",
                wire.probs.len(),
                self.views.len()
            ));
        }
        let p: Vec<f32> = wire.probs.iter().map(|&x| (x as f32).max(0.0)).collect();
        let sum: f32 = p.iter().sum();
        if sum <= 0.0 {
            return Err("probs: all zero".into());
        }
        Ok(p.iter().map(|x| x / sum).collect())
    }

    fn write(answer: &Vec<f32>) -> Wire {
        Wire {
            probs: answer.iter().map(|&x| round4(x)).collect(),
        }
    }

    fn answer_of(answer: VlmAnswer) -> Option<Vec<f32>> {
        match answer {
            VlmAnswer::DirectionScores(a) => Some(a),
            _ => None,
        }
    }

    fn into_answer(answer: Vec<f32>) -> VlmAnswer {
        VlmAnswer::DirectionScores(answer)
    }
}
