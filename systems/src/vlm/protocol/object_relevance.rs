//! [`ObjectRelevance`]: how relevant each category is to finding the target, in [−1, 1].

use std::collections::BTreeMap;

use ferret_components::vlm::{ObjectRelevance, VlmAnswer};
use ferret_scenes::Category;
use serde::{Deserialize, Serialize};

use super::{PromptFields, Question, Schema, round4};

/// `{"scores": {"<category>": number, …}}`, one score per category asked.
#[derive(Serialize, Deserialize)]
pub struct Wire {
    /// Per category name, the relevance.
    pub scores: BTreeMap<String, f64>,
}

impl Question for ObjectRelevance {
    type Answer = BTreeMap<Category, f32>;
    type Wire = Wire;
    const KIND: &'static str = "object_relevance";

    fn target(&self) -> Category {
        self.target
    }

    fn prompt_fields(&self, fields: &mut PromptFields) {
        let names: Vec<&str> = self.categories.iter().map(|c| c.name()).collect();
        fields.insert("categories", names.join(", "));
    }

    fn schema(&self) -> Schema {
        let scores = self
            .categories
            .iter()
            .map(|c| (c.name(), Schema::number_in(-1.0, 1.0)));
        Schema::object([("scores", Schema::object(scores))])
    }

    fn read(&self, wire: Wire) -> Result<Self::Answer, String> {
        self.categories
            .iter()
            .map(|&c| match wire.scores.get(c.name()) {
                Some(&s) => Ok((c, (s as f32).clamp(-1.0, 1.0))),
                None => Err(format!("scores: no {}", c.name())),
            })
            .collect()
    }

    fn write(answer: &Self::Answer) -> Wire {
        let scores = answer
            .iter()
            .map(|(c, &s)| (c.name().to_string(), round4(s)))
            .collect();
        Wire { scores }
    }

    fn answer_of(answer: VlmAnswer) -> Option<Self::Answer> {
        match answer {
            VlmAnswer::ObjectRelevance(a) => Some(a),
            _ => None,
        }
    }

    fn into_answer(answer: Self::Answer) -> VlmAnswer {
        VlmAnswer::ObjectRelevance(answer)
    }
}
