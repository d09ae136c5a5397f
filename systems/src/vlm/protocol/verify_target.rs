//! [`VerifyTarget`]: "is there a <target> in this image (region)?", yes or no with a confidence.

use ferret_components::vlm::{Verdict, VerifyTarget, VlmAnswer};
use ferret_scenes::Category;
use serde::{Deserialize, Serialize};

use super::{Image, PromptFields, Question, Schema, round4, view_image};

/// `"yes"` or `"no"`.
#[derive(Clone, Copy, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum YesNo {
    /// The target is there.
    Yes,
    /// It is not.
    No,
}

/// `{"answer": "yes" | "no", "confidence": number}`.
#[derive(Serialize, Deserialize)]
pub struct Wire {
    /// The verdict.
    pub answer: YesNo,
    /// The confidence in it, in [0, 1].
    pub confidence: f64,
}

impl Question for VerifyTarget {
    type Answer = Verdict;
    type Wire = Wire;
    const KIND: &'static str = "verify_target";

    fn target(&self) -> Category {
        self.target
    }

    fn images(&self) -> Vec<Image<'_>> {
        vec![view_image(&self.view)]
    }

    fn prompt_fields(&self, fields: &mut PromptFields) {
        let region = match self.region {
            Some([u0, v0, u1, v1]) => {
                format!("the region x {u0}..{u1}, y {v0}..{v1} (pixels) of the image")
            }
            None => "the image".to_string(),
        };
        fields.insert("region", region);
    }

    fn schema(&self) -> Schema {
        Schema::object([
            ("answer", Schema::string_of(&["yes", "no"])),
            ("confidence", Schema::number_in(0.0, 1.0)),
        ])
    }

    fn read(&self, wire: Wire) -> Result<Verdict, String> {
        Ok(Verdict {
            yes: matches!(wire.answer, YesNo::Yes),
            confidence: (wire.confidence as f32).clamp(0.0, 1.0),
        })
    }

    fn write(answer: &Verdict) -> Wire {
        Wire {
            answer: if answer.yes { YesNo::Yes } else { YesNo::No },
            confidence: round4(answer.confidence),
        }
    }

    fn answer_of(answer: VlmAnswer) -> Option<Verdict> {
        match answer {
            VlmAnswer::VerifyTarget(a) => Some(a),
            _ => None,
        }
    }

    fn into_answer(answer: Verdict) -> VlmAnswer {
        VlmAnswer::VerifyTarget(answer)
    }
}
