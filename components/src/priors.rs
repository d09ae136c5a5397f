//! Commonsense prior tables (`config/priors/`): the HuLE-Nav object co-occurrence table and
//! the room–object presence probabilities of docs/SCENES.md §2.2.

use std::collections::BTreeMap;

use ferret_scenes::{Category, RoomType};
use serde::Deserialize;

/// The co-occurrence table as written in its file.
#[derive(Deserialize)]
struct CooccurrenceFile {
    columns: Vec<String>,
    aliases: BTreeMap<String, Vec<String>>,
    rows: BTreeMap<String, Vec<f32>>,
}

/// The prior tables, read once.
#[derive(Clone, Debug, PartialEq)]
pub struct Priors {
    /// R(target, other) in [−1, 1] by (target, other) category.
    relevance: BTreeMap<(Category, Category), f32>,
    /// P(room holds category).
    room: BTreeMap<(RoomType, Category), f32>,
}

/// The co-occurrence table shipped inside the binary.
pub const EMBEDDED_COOCCURRENCE: &str = include_str!("../../config/priors/hule_cooccurrence.ron");
/// The room–object table shipped inside the binary.
pub const EMBEDDED_ROOM_OBJECTS: &str = include_str!("../../config/priors/room_objects.ron");

/// Every ferret category a table name stands for.
fn categories_named(name: &str, aliases: &BTreeMap<String, Vec<String>>) -> Vec<Category> {
    let names = aliases
        .get(name)
        .cloned()
        .unwrap_or_else(|| vec![name.to_string()]);
    names
        .iter()
        .filter_map(|n| Category::ALL.iter().copied().find(|c| c.name() == n))
        .collect()
}

impl Priors {
    /// Reads both tables from their RON texts; errors name the table and the bad entry.
    pub fn parse(cooccurrence: &str, room_objects: &str) -> Result<Priors, String> {
        let file: CooccurrenceFile =
            ron::from_str(cooccurrence).map_err(|e| format!("hule_cooccurrence.ron: {e}"))?;
        let mut relevance = BTreeMap::new();
        for (row, values) in &file.rows {
            if values.len() != file.columns.len() {
                return Err(format!(
                    "hule_cooccurrence.ron: row \"{row}\" has {} values for {} columns",
                    values.len(),
                    file.columns.len()
                ));
            }
            for target in categories_named(row, &file.aliases) {
                for (col, &v) in file.columns.iter().zip(values) {
                    for other in categories_named(col, &file.aliases) {
                        relevance.insert((target, other), v);
                    }
                }
            }
        }
        let rooms: BTreeMap<String, BTreeMap<String, f32>> =
            ron::from_str(room_objects).map_err(|e| format!("room_objects.ron: {e}"))?;
        let mut room = BTreeMap::new();
        for (name, probs) in &rooms {
            let t = RoomType::ALL
                .iter()
                .copied()
                .find(|t| t.name() == name)
                .ok_or_else(|| format!("room_objects.ron: unknown room type \"{name}\""))?;
            for (cat, &p) in probs {
                let c = Category::ALL
                    .iter()
                    .copied()
                    .find(|c| c.name() == cat)
                    .ok_or_else(|| format!("room_objects.ron: unknown category \"{cat}\""))?;
                room.insert((t, c), p);
            }
        }
        Ok(Priors { relevance, room })
    }

    /// The embedded tables.
    pub fn embedded() -> Priors {
        Priors::parse(EMBEDDED_COOCCURRENCE, EMBEDDED_ROOM_OBJECTS)
            .expect("the embedded prior tables parse")
    }

    /// R(k): how strongly seeing `other` suggests `target` is near, in [−1, 1] (HuLE-Nav
    /// Table 2); 1 for the target itself, 0 for categories the table does not name.
    pub fn relevance(&self, target: Category, other: Category) -> f32 {
        if target == other {
            return 1.0;
        }
        self.relevance.get(&(target, other)).copied().unwrap_or(0.0)
    }

    /// P(a room of type `room` holds `category`) (docs/SCENES.md §2.2); 0 where not listed.
    pub fn room_prior(&self, room: RoomType, category: Category) -> f32 {
        self.room.get(&(room, category)).copied().unwrap_or(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tables_read_as_the_papers_print_them() {
        let p = Priors::embedded();
        assert_eq!(p.relevance(Category::Chair, Category::Sofa), 0.75);
        assert_eq!(p.relevance(Category::Toilet, Category::Shower), 0.7);
        assert_eq!(p.relevance(Category::Bed, Category::Refrigerator), 0.1);
        assert_eq!(p.relevance(Category::Bed, Category::Mirror), 0.0);
        assert_eq!(p.room_prior(RoomType::Bedroom, Category::Bed), 0.97);
        assert_eq!(p.room_prior(RoomType::Bathroom, Category::Toilet), 1.0);
        assert!(
            Priors::parse("(columns: [], aliases: {}, rows: {\"chair\": [1.0]})", "{}")
                .unwrap_err()
                .contains("row \"chair\"")
        );
    }
}
