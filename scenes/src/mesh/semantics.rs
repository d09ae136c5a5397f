//! HM3D-style semantic sidecars: `*.semantic.txt` lines `id,hex colour,"raw name",region`
//! naming the instance each per-vertex colour of a `*.semantic.glb` paints, and the table from
//! HM3D's raw names to ferret's categories (docs/SCENES.md §5).

use std::collections::HashMap;
use std::path::Path;

use crate::model::Category;

use super::MeshError;

/// One annotated instance of a sidecar.
#[derive(Clone, Debug, PartialEq)]
pub struct SemanticInstance {
    /// Instance id (the sidecar's first column).
    pub id: u32,
    /// Raw name as annotated, e.g. `"kitchen chair"`.
    pub raw_name: String,
    /// Region (room) index of the annotation.
    pub region: i64,
}

/// A sidecar read: the instance of each colour.
#[derive(Clone, Debug, Default)]
pub struct SemanticTable {
    /// Colour (8-bit RGB) → instance.
    pub by_colour: HashMap<[u8; 3], SemanticInstance>,
}

/// What a raw name is: part of the building, an object of a category, or neither.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RawKind {
    /// Floor surfaces (the navigable ground).
    Floor,
    /// Ceiling surfaces.
    Ceiling,
    /// Walls, doors, windows, stairs and other structure.
    Structure,
    /// An object of this category (`Other` when the name is not in the table).
    Object(Category),
}

/// HM3D raw names (lower case) and the category they map to: the six ObjectNav goals as the
/// HM3D ObjectNav challenge maps them (`couch` → sofa, `tv` → tv_monitor, …), then ferret's
/// other categories by their common HM3D names. Names not listed are objects of `Other`.
pub const HM3D_NAMES: &[(&str, Category)] = &[
    ("chair", Category::Chair),
    ("armchair", Category::Chair),
    ("office chair", Category::Chair),
    ("dining chair", Category::Chair),
    ("kitchen chair", Category::Chair),
    ("bed", Category::Bed),
    ("plant", Category::Plant),
    ("potted plant", Category::Plant),
    ("flower pot", Category::Plant),
    ("toilet", Category::Toilet),
    ("tv", Category::TvMonitor),
    ("tv_monitor", Category::TvMonitor),
    ("television", Category::TvMonitor),
    ("monitor", Category::TvMonitor),
    ("sofa", Category::Sofa),
    ("couch", Category::Sofa),
    ("table", Category::Table),
    ("dining table", Category::Table),
    ("coffee table", Category::Table),
    ("sink", Category::Sink),
    ("bathtub", Category::Bathtub),
    ("shower", Category::Shower),
    ("fireplace", Category::Fireplace),
    ("chest of drawers", Category::ChestOfDrawers),
    ("dresser", Category::ChestOfDrawers),
    ("refrigerator", Category::Refrigerator),
    ("fridge", Category::Refrigerator),
    ("oven", Category::Oven),
    ("stove", Category::Oven),
    ("microwave", Category::Microwave),
    ("washing machine", Category::Washer),
    ("towel", Category::Towel),
    ("cabinet", Category::Cabinet),
    ("kitchen cabinet", Category::Cabinet),
    ("counter", Category::Counter),
    ("kitchen counter", Category::Counter),
    ("tv stand", Category::TvStand),
    ("picture", Category::Picture),
    ("mirror", Category::Mirror),
    ("book", Category::Book),
    ("vase", Category::Vase),
    ("box", Category::Box),
    ("lamp", Category::Lamp),
    ("shelf", Category::Shelf),
];

/// Raw names that are the building rather than objects.
const STRUCTURE: &[&str] = &[
    "wall",
    "door",
    "door frame",
    "window",
    "window frame",
    "stairs",
    "stair",
    "railing",
    "beam",
    "column",
    "pillar",
    "unknown",
];

/// What a raw name is (case-insensitive).
pub fn raw_kind(raw: &str) -> RawKind {
    let name = raw.trim().to_lowercase();
    match name.as_str() {
        "floor" | "rug" | "carpet" | "floor mat" => return RawKind::Floor,
        "ceiling" => return RawKind::Ceiling,
        _ => {}
    }
    if STRUCTURE.contains(&name.as_str()) {
        return RawKind::Structure;
    }
    let category = HM3D_NAMES
        .iter()
        .find(|(n, _)| *n == name)
        .map_or(Category::Other, |&(_, c)| c);
    RawKind::Object(category)
}

/// Reads a sidecar; the first line may be a title (`HM3D Semantic Annotations`).
pub fn read_sidecar(path: &Path) -> Result<SemanticTable, MeshError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| MeshError::new(path, format!("cannot read the semantic sidecar: {e}")))?;
    parse_sidecar(&text, path)
}

/// Parses a sidecar's text (`path` names it in errors).
pub fn parse_sidecar(text: &str, path: &Path) -> Result<SemanticTable, MeshError> {
    let mut table = SemanticTable::default();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || (n == 0 && !line.starts_with(|c: char| c.is_ascii_digit())) {
            continue;
        }
        let bad = |why: &str| MeshError::new(path, format!("line {}: {why}: `{line}`", n + 1));
        let (id, rest) = line
            .split_once(',')
            .ok_or_else(|| bad("expected id,colour,\"name\",region"))?;
        let (hex, rest) = rest
            .split_once(',')
            .ok_or_else(|| bad("expected a colour after the id"))?;
        let (name, region) = rest
            .rsplit_once(',')
            .ok_or_else(|| bad("expected a region after the name"))?;
        let id: u32 = id
            .trim()
            .parse()
            .map_err(|_| bad("the id is not a whole number"))?;
        let hex = hex.trim();
        let colour = (hex.len() == 6)
            .then(|| u32::from_str_radix(hex, 16).ok())
            .flatten()
            .map(|v| [(v >> 16) as u8, (v >> 8) as u8, v as u8])
            .ok_or_else(|| bad("the colour is not six hex digits"))?;
        let region: i64 = region
            .trim()
            .parse()
            .map_err(|_| bad("the region is not a number"))?;
        let raw_name = name.trim().trim_matches('"').to_string();
        table.by_colour.insert(
            colour,
            SemanticInstance {
                id,
                raw_name,
                region,
            },
        );
    }
    if table.by_colour.is_empty() {
        return Err(MeshError::new(
            path,
            "the semantic sidecar names no instance".into(),
        ));
    }
    Ok(table)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sidecar_lines_parse_and_raw_names_map_to_categories() {
        let text = "HM3D Semantic Annotations\n1,FF0000,\"couch\",0\n2,00ff00,\"wall\",0\n3,0000FF,\"Kitchen Chair\",1\n4,123456,\"ottoman\",1\n";
        let t = parse_sidecar(text, Path::new("x.semantic.txt")).unwrap();
        assert_eq!(t.by_colour.len(), 4);
        let couch = &t.by_colour[&[255, 0, 0]];
        assert_eq!(
            (couch.id, couch.raw_name.as_str(), couch.region),
            (1, "couch", 0)
        );
        assert_eq!(raw_kind(&couch.raw_name), RawKind::Object(Category::Sofa));
        assert_eq!(raw_kind("wall"), RawKind::Structure);
        assert_eq!(raw_kind("Kitchen Chair"), RawKind::Object(Category::Chair));
        assert_eq!(raw_kind("ottoman"), RawKind::Object(Category::Other));
        assert_eq!(raw_kind("floor"), RawKind::Floor);
    }

    #[test]
    fn a_bad_sidecar_line_is_an_error_naming_the_line() {
        let e = parse_sidecar(
            "HM3D\n1,FF0000,\"bed\",0\n2,GG0000,\"sofa\",0\n",
            Path::new("s.txt"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("s.txt: line 3: the colour"), "{e}");
    }
}
