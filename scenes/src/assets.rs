//! The hand-made scenes in `scenes/assets/`, embedded so tests and the CLI need no paths.

use std::path::Path;

use crate::io::{SceneError, parse_scene};
use crate::model::Scene;

/// Names and RON text of the hand-made scenes.
pub const HAND_MADE: [(&str, &str); 3] = [
    (
        "one_room_chair",
        include_str!("../assets/one_room_chair.ron"),
    ),
    (
        "two_room_apartment",
        include_str!("../assets/two_room_apartment.ron"),
    ),
    (
        "corridor_dead_ends",
        include_str!("../assets/corridor_dead_ends.ron"),
    ),
];

/// A hand-made scene by name (`one_room_chair`, `two_room_apartment`, `corridor_dead_ends`).
pub fn hand_made(name: &str) -> Option<Result<Scene, SceneError>> {
    HAND_MADE
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(n, text)| parse_scene(text, Path::new(&format!("scenes/assets/{n}.ron"))))
}
