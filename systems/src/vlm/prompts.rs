//! The prompt templates of `config/prompts/` (one per query kind plus a system prompt),
//! embedded in the binary; `{name}` placeholders are filled from the query.

use ferret_components::vlm::VlmQuery;

use super::protocol;

/// A rendered prompt.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Prompt {
    /// The system message.
    pub system: String,
    /// The user message's text (images go beside it).
    pub user: String,
}

/// The templates by query kind.
#[derive(Clone, Debug)]
pub struct Prompts {
    system: String,
    by_kind: Vec<(&'static str, String)>,
}

/// Templates shipped inside the binary.
const EMBEDDED: [(&str, &str); 7] = [
    (
        "object_relevance",
        include_str!("../../../config/prompts/object_relevance.txt"),
    ),
    (
        "direction_scores",
        include_str!("../../../config/prompts/direction_scores.txt"),
    ),
    (
        "verify_target",
        include_str!("../../../config/prompts/verify_target.txt"),
    ),
    (
        "escape_plan",
        include_str!("../../../config/prompts/escape_plan.txt"),
    ),
    (
        "top_view_zoom",
        include_str!("../../../config/prompts/top_view_zoom.txt"),
    ),
    (
        "top_view_layout",
        include_str!("../../../config/prompts/top_view_layout.txt"),
    ),
    (
        "view_score",
        include_str!("../../../config/prompts/view_score.txt"),
    ),
];

impl Prompts {
    /// The embedded templates.
    pub fn embedded() -> Prompts {
        Prompts {
            system: include_str!("../../../config/prompts/system.txt")
                .trim()
                .to_string(),
            by_kind: EMBEDDED
                .iter()
                .map(|(k, t)| (*k, t.trim().to_string()))
                .collect(),
        }
    }

    /// The prompt of a query: its template with the query's fields filled in.
    pub fn render(&self, query: &VlmQuery) -> Prompt {
        let template = self
            .by_kind
            .iter()
            .find(|(k, _)| *k == protocol::kind(query))
            .map_or("", |(_, t)| t.as_str());
        let mut user = template.to_string();
        for (name, value) in protocol::prompt_fields(query) {
            user = user.replace(&format!("{{{name}}}"), &value);
        }
        Prompt {
            system: self.system.clone(),
            user,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferret_components::vlm::ObjectRelevance;
    use ferret_scenes::Category;

    #[test]
    fn every_query_kind_has_a_template_and_all_its_fields_are_filled() {
        let p = Prompts::embedded();
        let q = ObjectRelevance {
            target: Category::TvMonitor,
            categories: vec![Category::Sofa, Category::Bed],
        };
        let r = p.render(&q.into());
        assert!(
            r.user.contains("tv monitor") && r.user.contains("sofa, bed"),
            "{}",
            r.user
        );
        assert!(!r.user.contains("{target}") && !r.user.contains("{categories}"));
        for (kind, text) in &p.by_kind {
            assert!(!text.is_empty(), "{kind}");
        }
        assert_eq!(p.by_kind.len(), 7);
    }
}
