//! [`EscapePlan`]: up to 10 actions to run open-loop to get unstuck (HuLE-Nav).

use ferret_components::agent::Action;
use ferret_components::vlm::{EscapePlan, VlmAnswer};
use ferret_scenes::Category;
use serde::{Deserialize, Serialize};

use super::{Image, PromptFields, Question, Schema, view_image};

/// The most actions a plan may hold.
pub const MAX_ACTIONS: usize = 10;

/// Habitat's name of each action.
const HABITAT_NAMES: [(Action, &str); 6] = [
    (Action::Stop, "STOP"),
    (Action::MoveForward, "MOVE_FORWARD"),
    (Action::TurnLeft, "TURN_LEFT"),
    (Action::TurnRight, "TURN_RIGHT"),
    (Action::LookUp, "LOOK_UP"),
    (Action::LookDown, "LOOK_DOWN"),
];

/// The actions a plan may use: moving and turning.
const PLAN_ACTIONS: [Action; 3] = [Action::MoveForward, Action::TurnLeft, Action::TurnRight];

/// Habitat's name of an action.
pub fn habitat_name(action: Action) -> &'static str {
    HABITAT_NAMES
        .iter()
        .find(|(a, _)| *a == action)
        .map_or("STOP", |(_, name)| name)
}

/// The action Habitat names `name`.
pub fn habitat_action(name: &str) -> Option<Action> {
    HABITAT_NAMES
        .iter()
        .find(|(_, n)| *n == name)
        .map(|(a, _)| *a)
}

/// `{"actions": ["MOVE_FORWARD" | "TURN_LEFT" | "TURN_RIGHT", …]}`.
#[derive(Serialize, Deserialize)]
pub struct Wire {
    /// The plan, first action first, by Habitat name.
    pub actions: Vec<String>,
}

impl Question for EscapePlan {
    type Answer = Vec<Action>;
    type Wire = Wire;
    const KIND: &'static str = "escape_plan";

    fn target(&self) -> Category {
        self.target
    }

    fn images(&self) -> Vec<Image<'_>> {
        vec![view_image(&self.view)]
    }

    fn prompt_fields(&self, fields: &mut PromptFields) {
        let recent: Vec<String> = self
            .recent
            .iter()
            .map(|&(a, hit)| {
                let collided = if hit { " (collided)" } else { "" };
                format!("{}{collided}", habitat_name(a))
            })
            .collect();
        fields.insert("recent", recent.join(", "));
    }

    fn schema(&self) -> Schema {
        let names = PLAN_ACTIONS.map(habitat_name);
        let actions = Schema::array(Schema::string_of(&names), (1, MAX_ACTIONS));
        Schema::object([("actions", actions)])
    }

    fn read(&self, wire: Wire) -> Result<Vec<Action>, String> {
        wire.actions
            .iter()
            .take(MAX_ACTIONS)
            .map(|name| habitat_action(name).ok_or(format!("actions: {name} is not an action")))
            .collect()
    }

    fn write(answer: &Vec<Action>) -> Wire {
        let actions = answer.iter().map(|&a| habitat_name(a).to_string());
        Wire {
            actions: actions.collect(),
        }
    }

    fn answer_of(answer: VlmAnswer) -> Option<Vec<Action>> {
        match answer {
            VlmAnswer::EscapePlan(a) => Some(a),
            _ => None,
        }
    }

    fn into_answer(answer: Vec<Action>) -> VlmAnswer {
        VlmAnswer::EscapePlan(answer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_action_has_one_habitat_name() {
        for (a, name) in HABITAT_NAMES {
            assert_eq!(habitat_name(a), name);
            assert_eq!(habitat_action(name), Some(a));
        }
        assert_eq!(habitat_action("JUMP"), None);
    }
}
