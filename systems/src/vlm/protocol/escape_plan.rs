//! [`EscapePlan`]: up to 10 actions to run open-loop to get unstuck (HuLE-Nav).

use ferret_components::agent::Action;
use ferret_components::vlm::{EscapePlan, VlmAnswer};
use ferret_scenes::Category;
use serde::{Deserialize, Serialize};

use super::{Image, PromptFields, Question, Schema, view_image};

/// The most actions a plan may hold.
pub const MAX_ACTIONS: usize = 10;

/// An action as Habitat names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum HabitatAction {
    /// `STOP`.
    Stop,
    /// `MOVE_FORWARD`.
    MoveForward,
    /// `TURN_LEFT`.
    TurnLeft,
    /// `TURN_RIGHT`.
    TurnRight,
    /// `LOOK_UP`.
    LookUp,
    /// `LOOK_DOWN`.
    LookDown,
}

impl HabitatAction {
    /// Habitat's name (as serialised).
    pub fn name(self) -> &'static str {
        match self {
            HabitatAction::Stop => "STOP",
            HabitatAction::MoveForward => "MOVE_FORWARD",
            HabitatAction::TurnLeft => "TURN_LEFT",
            HabitatAction::TurnRight => "TURN_RIGHT",
            HabitatAction::LookUp => "LOOK_UP",
            HabitatAction::LookDown => "LOOK_DOWN",
        }
    }
}

impl From<Action> for HabitatAction {
    fn from(a: Action) -> HabitatAction {
        match a {
            Action::Stop => HabitatAction::Stop,
            Action::MoveForward => HabitatAction::MoveForward,
            Action::TurnLeft => HabitatAction::TurnLeft,
            Action::TurnRight => HabitatAction::TurnRight,
            Action::LookUp => HabitatAction::LookUp,
            Action::LookDown => HabitatAction::LookDown,
        }
    }
}

impl From<HabitatAction> for Action {
    fn from(a: HabitatAction) -> Action {
        match a {
            HabitatAction::Stop => Action::Stop,
            HabitatAction::MoveForward => Action::MoveForward,
            HabitatAction::TurnLeft => Action::TurnLeft,
            HabitatAction::TurnRight => Action::TurnRight,
            HabitatAction::LookUp => Action::LookUp,
            HabitatAction::LookDown => Action::LookDown,
        }
    }
}

/// The actions a plan may use: moving and turning.
const PLAN_ACTIONS: [HabitatAction; 3] = [
    HabitatAction::MoveForward,
    HabitatAction::TurnLeft,
    HabitatAction::TurnRight,
];

/// `{"actions": ["MOVE_FORWARD" | "TURN_LEFT" | "TURN_RIGHT", …]}`.
#[derive(Serialize, Deserialize)]
pub struct Wire {
    /// The plan, first action first.
    pub actions: Vec<HabitatAction>,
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
                format!("{}{collided}", HabitatAction::from(a).name())
            })
            .collect();
        fields.insert("recent", recent.join(", "));
    }

    fn schema(&self) -> Schema {
        let names = PLAN_ACTIONS.map(HabitatAction::name);
        let actions = Schema::array(Schema::string_of(&names), (1, MAX_ACTIONS));
        Schema::object([("actions", actions)])
    }

    fn read(&self, wire: Wire) -> Result<Vec<Action>, String> {
        Ok(wire
            .actions
            .into_iter()
            .take(MAX_ACTIONS)
            .map(Action::from)
            .collect())
    }

    fn write(answer: &Vec<Action>) -> Wire {
        Wire {
            actions: answer.iter().map(|&a| a.into()).collect(),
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
    fn habitat_names_are_the_serialised_names() {
        use HabitatAction::*;
        for a in [Stop, MoveForward, TurnLeft, TurnRight, LookUp, LookDown] {
            assert_eq!(serde_json::to_value(a).unwrap(), a.name());
            assert_eq!(HabitatAction::from(Action::from(a)), a);
        }
    }
}
