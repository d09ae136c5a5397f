//! [`ViewScore`]: how likely the target lies ahead of a view, in [0, 1].

use ferret_components::vlm::{ViewScore, VlmAnswer};
use ferret_scenes::Category;
use serde::{Deserialize, Serialize};

use super::{Image, Question, Schema, round4, view_image};

/// `{"score": number}`.
#[derive(Serialize, Deserialize)]
pub struct Wire {
    /// The likelihood.
    pub score: f64,
}

impl Question for ViewScore {
    type Answer = f32;
    type Wire = Wire;
    const KIND: &'static str = "view_score";

    fn target(&self) -> Category {
        self.target
    }

    fn images(&self) -> Vec<Image<'_>> {
        vec![view_image(&self.view)]
    }

    fn schema(&self) -> Schema {
        Schema::object([("score", Schema::number_in(0.0, 1.0))])
    }

    fn read(&self, wire: Wire) -> Result<f32, String> {
        Ok((wire.score as f32).clamp(0.0, 1.0))
    }

    fn write(answer: &f32) -> Wire {
        Wire {
            score: round4(*answer),
        }
    }

    fn answer_of(answer: VlmAnswer) -> Option<f32> {
        match answer {
            VlmAnswer::ViewScore(a) => Some(a),
            _ => None,
        }
    }

    fn into_answer(answer: f32) -> VlmAnswer {
        VlmAnswer::ViewScore(answer)
    }
}
