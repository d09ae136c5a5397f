//! ProcTHOR houses (Deitke et al. 2022, "ProcTHOR: Large-Scale Embodied AI Using Procedural
//! Generation") as ferret scenes (docs/SCENES.md §3).
//!
//! ProcTHOR writes Unity's frame: metres, +Y up, floor plans in x–z. ferret keeps every
//! coordinate as written and reads it in its right-handed frame, so positions, wall segments
//! and object yaws are the file's numbers (a Unity yaw of θ° turns local +Z to
//! (sin θ, 0, cos θ), as ferret's yaw θ does); the house is the mirror image of what Unity
//! draws, which changes no distance, view or path length.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use glam::{Mat3, Vec2, Vec3};
use serde::Deserialize;

use crate::geometry::SceneGeometry;
use crate::model::{
    Category, Frame, InstanceId, Obb, ObjectInstance, Opening, OpeningKind, Room, RoomType, Scene,
    Storey, Wall, default_wall_thickness, polygon_contains,
};
use crate::navgrid::AgentBody;
use crate::solid::CompileOptions;
use crate::validate::{check_imported_house, check_model};

/// Why a ProcTHOR house (or asset database) could not be imported: one line naming the file,
/// the field and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {field}: {message}")]
pub struct ImportError {
    /// The house JSON (or asset database).
    pub file: PathBuf,
    /// Path of the offending field, e.g. `objects[3].children[1].assetId`.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

/// ProcTHOR `objectType` → ferret category (docs/SCENES.md §3.3); types not listed import as
/// [`Category::Other`] with their type name kept in `source_type`.
pub const PROCTHOR_TYPES: [(&str, Category); 29] = [
    ("Television", Category::TvMonitor),
    ("HousePlant", Category::Plant),
    ("ArmChair", Category::Chair),
    ("Chair", Category::Chair),
    ("Sofa", Category::Sofa),
    ("Bed", Category::Bed),
    ("Toilet", Category::Toilet),
    ("DiningTable", Category::Table),
    ("CoffeeTable", Category::Table),
    ("SideTable", Category::Table),
    ("Desk", Category::Table),
    ("Sink", Category::Sink),
    ("Bathtub", Category::Bathtub),
    ("ShowerHead", Category::Shower),
    ("Dresser", Category::ChestOfDrawers),
    ("Fridge", Category::Refrigerator),
    ("Stove", Category::Oven),
    ("Microwave", Category::Microwave),
    ("WashingMachine", Category::Washer),
    ("Towel", Category::Towel),
    ("HandTowel", Category::Towel),
    ("CounterTop", Category::Counter),
    ("TVStand", Category::TvStand),
    ("Painting", Category::Picture),
    ("Mirror", Category::Mirror),
    ("Book", Category::Book),
    ("Vase", Category::Vase),
    ("Box", Category::Box),
    ("ShelvingUnit", Category::Shelf),
];

/// ProcTHOR lamp types, both read as [`Category::Lamp`] (kept apart from the table so the
/// table reads one type per line of docs/SCENES.md §3.3).
const LAMP_TYPES: [&str; 2] = ["DeskLamp", "FloorLamp"];

/// The ferret category of a ProcTHOR object type.
pub fn category_of_procthor_type(object_type: &str) -> Category {
    if LAMP_TYPES.contains(&object_type) {
        return Category::Lamp;
    }
    PROCTHOR_TYPES
        .iter()
        .find(|(t, _)| *t == object_type)
        .map_or(Category::Other, |&(_, c)| c)
}

/// ProcTHOR room types and ferret's.
const ROOM_TYPES: [(&str, RoomType); 4] = [
    ("Kitchen", RoomType::Kitchen),
    ("LivingRoom", RoomType::LivingRoom),
    ("Bedroom", RoomType::Bedroom),
    ("Bathroom", RoomType::Bathroom),
];

/// A turn about x or z within this of a multiple of 90° is one (degrees; ProcTHOR writes
/// 270.0 or −2.4e−5 where it means a quarter turn or none).
const RIGHT_ANGLE_TOLERANCE_DEG: f32 = 0.5;

/// Points closer than this are one (m): ProcTHOR's coordinates carry float noise.
const SAME_POINT_M: f32 = 1e-3;

/// A wall must cover its room's edge up to gaps of this (m), or the exterior is open.
const EDGE_GAP_M: f32 = 0.01;

/// Smallest half extent an imported box keeps (m): flat assets (a credit card) stay solid.
const MIN_HALF_EXTENT_M: f32 = 0.0025;

/// One asset of the database: what it is and its size.
#[derive(Clone, Debug, PartialEq)]
pub struct Asset {
    /// ProcTHOR object type, e.g. `HousePlant`.
    pub object_type: String,
    /// Bounding-box size in the asset's own frame (x width, y height, z depth), m.
    pub size_m: Vec3,
}

/// ProcTHOR's asset database, by `assetId`.
#[derive(Clone, Debug, Default)]
pub struct AssetDatabase {
    assets: HashMap<String, Asset>,
}

/// The asset database shipped in `scenes/assets/procthor/` (Apache-2.0, its `LICENSE`).
const SHIPPED_DATABASE: &str = include_str!("../../assets/procthor/asset-database.json");

#[derive(Deserialize)]
struct P3 {
    x: f32,
    #[serde(default)]
    y: f32,
    z: f32,
}

impl P3 {
    fn xz(&self) -> Vec2 {
        Vec2::new(self.x, self.z)
    }

    fn vec3(&self) -> Vec3 {
        Vec3::new(self.x, self.y, self.z)
    }
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct DbAsset {
    asset_id: String,
    bounding_box: P3,
    object_type: String,
}

impl AssetDatabase {
    /// The database shipped with ferret, parsed once.
    pub fn shipped() -> &'static AssetDatabase {
        static DB: OnceLock<AssetDatabase> = OnceLock::new();
        DB.get_or_init(|| {
            AssetDatabase::parse(
                SHIPPED_DATABASE,
                Path::new("scenes/assets/procthor/asset-database.json"),
            )
            .expect("the shipped asset database parses")
        })
    }

    /// Reads a database file (`{objectType: [{assetId, boundingBox, objectType, …}]}`).
    pub fn load(path: &Path) -> Result<AssetDatabase, ImportError> {
        AssetDatabase::parse(&read_file(path)?, path)
    }

    /// Parses database text; `path` only names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<AssetDatabase, ImportError> {
        let by_type: HashMap<String, Vec<DbAsset>> = parse_json(text, path)?;
        let mut assets = HashMap::new();
        for a in by_type.into_values().flatten() {
            let size_m = a.bounding_box.vec3();
            assets.insert(
                a.asset_id,
                Asset {
                    object_type: a.object_type,
                    size_m,
                },
            );
        }
        Ok(AssetDatabase { assets })
    }

    /// The asset with this id.
    pub fn get(&self, asset_id: &str) -> Option<&Asset> {
        self.assets.get(asset_id)
    }

    /// The asset with this id, or the error naming `field` of `file` that asks for it.
    fn require(&self, asset_id: &str, file: &Path, field: String) -> Result<&Asset, ImportError> {
        self.get(asset_id).ok_or_else(|| ImportError {
            file: file.to_owned(),
            field,
            message: format!("unknown asset id `{asset_id}` (not in the asset database)"),
        })
    }
}

/// A file's text, or the error naming it.
fn read_file(path: &Path) -> Result<String, ImportError> {
    std::fs::read_to_string(path).map_err(|e| ImportError {
        file: path.to_owned(),
        field: "(file)".into(),
        message: e.to_string(),
    })
}

/// Parses JSON with the failing field's path and the line and column in the error.
fn parse_json<T: serde::de::DeserializeOwned>(text: &str, path: &Path) -> Result<T, ImportError> {
    let mut de = serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner();
        ImportError {
            file: path.to_owned(),
            field: if field == "." {
                "(top level)".into()
            } else {
                field
            },
            // serde_json's message ends with "at line L column C".
            message: inner.to_string(),
        }
    })
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct House {
    rooms: Vec<HouseRoom>,
    walls: Vec<HouseWall>,
    #[serde(default)]
    doors: Vec<Hole>,
    #[serde(default)]
    windows: Vec<Hole>,
    #[serde(default)]
    objects: Vec<HouseObject>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct HouseRoom {
    id: String,
    room_type: String,
    floor_polygon: Vec<P3>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct HouseWall {
    id: String,
    polygon: Vec<P3>,
    /// An open connection between two rooms: no slab.
    #[serde(default)]
    empty: bool,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct Hole {
    id: String,
    asset_id: String,
    hole_polygon: Vec<P3>,
    wall0: String,
    #[serde(default)]
    openness: Option<f32>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct HouseObject {
    id: String,
    asset_id: String,
    position: P3,
    rotation: P3,
    #[serde(default)]
    children: Vec<HouseObject>,
}

/// An imported house and what the import has to say about it.
#[derive(Clone, Debug)]
pub struct ImportedHouse {
    /// The scene (id: the file's stem).
    pub scene: Scene,
    /// Objects left out and findings that do not stop the import, one line each.
    pub warnings: Vec<String>,
}

/// A wall segment shared by the ProcTHOR walls drawn on it (one per side).
struct Segment<'a> {
    /// The first ProcTHOR wall drawn on it, to name it in errors.
    id: &'a str,
    start: Vec2,
    end: Vec2,
    height: f32,
    /// Sides drawn: 2 for a wall between two rooms, 1 for the exterior.
    sides: usize,
    exterior: bool,
    /// Every side drawn is `empty`: an open connection, no slab.
    empty: bool,
    openings: Vec<Opening>,
}

/// Reads a ProcTHOR house JSON into a scene (model rules checked; reachability is
/// [`import_procthor_checked`]'s).
pub fn import_procthor(path: &Path, db: &AssetDatabase) -> Result<ImportedHouse, ImportError> {
    let text = read_file(path)?;
    let id = path.file_stem().map_or("procthor_house".into(), |s| {
        s.to_string_lossy().into_owned()
    });
    house_from_json(&text, &id, path, db)
}

/// [`import_procthor`], then the house compiled and checked as generated houses are: an error
/// when no goal object is reachable; unreachable rooms and goals become warnings.
pub fn import_procthor_checked(
    path: &Path,
    db: &AssetDatabase,
    body: AgentBody,
) -> Result<ImportedHouse, ImportError> {
    let mut house = import_procthor(path, db)?;
    let geometry =
        SceneGeometry::build_for_validation(&house.scene, CompileOptions::default(), body);
    let findings = check_imported_house(&house.scene, &geometry).map_err(|e| ImportError {
        file: path.to_owned(),
        field: "(house)".into(),
        message: format!("cannot be used: {e}"),
    })?;
    house.warnings.extend(findings.unreachable_rooms);
    for g in findings.unreachable_goals {
        house.warnings.push(format!(
            "{g} is seen from no reachable view point: not a goal"
        ));
    }
    Ok(house)
}

/// Converts house JSON text; `path` names it in errors, `scene_id` becomes the scene's id.
pub fn house_from_json(
    text: &str,
    scene_id: &str,
    path: &Path,
    db: &AssetDatabase,
) -> Result<ImportedHouse, ImportError> {
    let house: House = parse_json(text, path)?;
    let fail = |field: String, message: String| ImportError {
        file: path.to_owned(),
        field,
        message,
    };
    let mut next_id = 1u32;
    let mut take_id = || {
        let id = InstanceId(next_id);
        next_id += 1;
        id
    };

    let mut rooms = Vec::with_capacity(house.rooms.len());
    for (i, r) in house.rooms.iter().enumerate() {
        let Some(&(_, room_type)) = ROOM_TYPES.iter().find(|(t, _)| *t == r.room_type) else {
            let known: Vec<&str> = ROOM_TYPES.iter().map(|(t, _)| *t).collect();
            return Err(fail(
                format!("rooms[{i}].roomType"),
                format!(
                    "unknown room type `{}` (known: {})",
                    r.room_type,
                    known.join(", ")
                ),
            ));
        };
        let id = take_id();
        rooms.push(Room {
            id,
            room_type,
            storey: 0,
            polygon: r.floor_polygon.iter().map(P3::xz).collect(),
        });
    }

    // One segment per wall line: ProcTHOR draws a wall once per room side (and once more
    // for the exterior), ferret one slab.
    let mut segments: Vec<Segment<'_>> = Vec::new();
    let mut wall_of: HashMap<&str, (usize, bool)> = HashMap::new();
    for (i, w) in house.walls.iter().enumerate() {
        let field = format!("walls[{i}].polygon");
        let (a, b, height) = wall_line(&w.polygon).map_err(|m| fail(field.clone(), m))?;
        let found = segments.iter().position(|s| {
            (s.start.distance(a) < SAME_POINT_M && s.end.distance(b) < SAME_POINT_M)
                || (s.start.distance(b) < SAME_POINT_M && s.end.distance(a) < SAME_POINT_M)
        });
        let k = found.unwrap_or_else(|| {
            segments.push(Segment {
                id: &w.id,
                start: a,
                end: b,
                height,
                sides: 0,
                exterior: false,
                empty: true,
                openings: Vec::new(),
            });
            segments.len() - 1
        });
        let s = &mut segments[k];
        s.height = s.height.max(height);
        s.sides += 1;
        s.exterior |= w.id.contains("|exterior|");
        s.empty &= w.empty;
        wall_of.insert(&w.id, (k, s.start.distance(a) >= SAME_POINT_M));
    }
    for s in &mut segments {
        // A segment only one room draws has the outside behind it.
        s.exterior |= s.sides < 2;
        if s.empty && s.exterior {
            return Err(fail(
                "walls".into(),
                format!(
                    "open exterior: wall `{}` on the outside is `empty` (no slab)",
                    s.id
                ),
            ));
        }
    }

    for (list, holes) in [("doors", &house.doors), ("windows", &house.windows)] {
        for (i, h) in holes.iter().enumerate() {
            let f = |name: &str| format!("{list}[{i}].{name}");
            let asset = db.require(&h.asset_id, path, f("assetId"))?;
            let Some(&(k, reversed)) = wall_of.get(h.wall0.as_str()) else {
                return Err(fail(f("wall0"), format!("no wall `{}`", h.wall0)));
            };
            if h.hole_polygon.len() < 2 {
                return Err(fail(f("holePolygon"), "needs two corners".into()));
            }
            let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
            for p in &h.hole_polygon {
                lo = lo.min(Vec2::new(p.x, p.y));
                hi = hi.max(Vec2::new(p.x, p.y));
            }
            let s = &mut segments[k];
            let len = s.start.distance(s.end);
            // The hole's x runs along `wall0` from its first corner.
            let (x0, x1) = if reversed {
                (len - hi.x, len - lo.x)
            } else {
                (lo.x, hi.x)
            };
            let (x0, x1) = (x0.max(0.0), x1.min(len));
            let sill = lo.y.max(0.0);
            let height = hi.y.min(s.height) - sill;
            if x1 - x0 <= 0.0 || height <= 0.0 {
                return Err(fail(
                    f("holePolygon"),
                    format!(
                        "the hole does not lie on the {len:.2} m × {:.2} m wall",
                        s.height
                    ),
                ));
            }
            let kind = if list == "windows" {
                OpeningKind::Window
            } else if h.openness.is_some_and(|o| o <= 0.0) {
                OpeningKind::ClosedDoor
            } else {
                OpeningKind::Doorway
            };
            if kind == OpeningKind::Doorway && s.exterior {
                return Err(fail(
                    format!("{list}[{i}]"),
                    format!(
                        "open exterior: {} `{}` in an exterior wall is open (openness {}); a house must be closed",
                        asset.object_type,
                        h.id,
                        h.openness.map_or("not given".into(), |o| o.to_string())
                    ),
                ));
            }
            s.openings.push(Opening {
                kind,
                offset: x0,
                width: x1 - x0,
                sill,
                height,
            });
        }
    }
    for (i, (r, source)) in rooms.iter().zip(&house.rooms).enumerate() {
        check_room_enclosed(&r.polygon, &segments).map_err(|m| {
            fail(
                format!("rooms[{i}].floorPolygon"),
                format!("open exterior: {} {m}", source.id),
            )
        })?;
    }

    let mut walls = Vec::with_capacity(segments.len());
    for s in segments.into_iter().filter(|s| !s.empty) {
        let mut openings = s.openings;
        openings.sort_by(|a, b| a.offset.total_cmp(&b.offset));
        walls.push(Wall {
            id: take_id(),
            storey: 0,
            start: s.start,
            end: s.end,
            thickness: default_wall_thickness(),
            height: s.height,
            openings,
        });
    }
    let ceiling = walls.iter().map(|w| w.height).fold(0.0, f32::max);
    if ceiling <= 0.0 {
        return Err(fail("walls".into(), "a house needs walls".into()));
    }

    let mut objects = Vec::new();
    let mut warnings = Vec::new();
    let mut stack: Vec<(String, &HouseObject)> = house
        .objects
        .iter()
        .enumerate()
        .rev()
        .map(|(i, o)| (format!("objects[{i}]"), o))
        .collect();
    while let Some((field, o)) = stack.pop() {
        for (c, child) in o.children.iter().enumerate().rev() {
            stack.push((format!("{field}.children[{c}]"), child));
        }
        let asset = db.require(&o.asset_id, path, format!("{field}.assetId"))?;
        let r = &o.rotation;
        let Some(upright) = quarter_turns(r.x).zip(quarter_turns(r.z)) else {
            warnings.push(format!(
                "{field}: `{}` ({}) is turned ({:.1}°, {:.1}°, {:.1}°), not only about +Y: not imported",
                o.id, asset.object_type, r.x, r.y, r.z
            ));
            continue;
        };
        // Unity turns z, then x, then y: quarter turns about x and z permute the box's axes
        // before the yaw.
        let tilt = Mat3::from_rotation_x(upright.0 as f32 * std::f32::consts::FRAC_PI_2)
            * Mat3::from_rotation_z(upright.1 as f32 * std::f32::consts::FRAC_PI_2);
        let size = tilt.abs() * asset.size_m;
        let centre = o.position.vec3();
        let room = rooms
            .iter()
            .find(|rm| polygon_contains(&rm.polygon, Vec2::new(centre.x, centre.z)))
            .map(|rm| rm.id);
        let category = category_of_procthor_type(&asset.object_type);
        objects.push(ObjectInstance {
            id: take_id(),
            category,
            room,
            bounds: Obb {
                centre,
                half_extents: (size * 0.5).max(Vec3::splat(MIN_HALF_EXTENT_M)),
                yaw: r.y.to_radians().rem_euclid(std::f32::consts::TAU),
            },
            parts: Vec::new(),
            source_type: Some(asset.object_type.clone()),
            source_id: Some(o.id.clone()),
        });
    }

    let scene = Scene {
        id: scene_id.to_string(),
        frame: Frame::default(),
        storeys: vec![Storey {
            floor_height: 0.0,
            ceiling_height: ceiling,
        }],
        rooms,
        walls,
        objects,
    };
    check_model(&scene).map_err(|p| {
        fail(
            format!("(converted scene) {}", p.field),
            p.message.to_string(),
        )
    })?;
    Ok(ImportedHouse { scene, warnings })
}

/// Number of quarter turns an angle is (degrees), `None` when it is not one.
fn quarter_turns(deg: f32) -> Option<i32> {
    let k = (deg / 90.0).round();
    ((deg - k * 90.0).abs() <= RIGHT_ANGLE_TOLERANCE_DEG).then_some(k as i32)
}

/// A ProcTHOR wall polygon's floor line (first bottom corner → second) and height (m).
fn wall_line(polygon: &[P3]) -> Result<(Vec2, Vec2, f32), String> {
    let bottom = polygon.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
    let top = polygon
        .iter()
        .map(|p| p.y)
        .fold(f32::NEG_INFINITY, f32::max);
    let mut base = polygon
        .iter()
        .filter(|p| p.y <= bottom + SAME_POINT_M)
        .map(P3::xz);
    let a = base.next().ok_or("has no corners")?;
    let b = base
        .find(|p| p.distance(a) >= SAME_POINT_M)
        .ok_or("needs two distinct corners on the floor")?;
    if top <= bottom {
        return Err("has no height".into());
    }
    if bottom.abs() > 0.05 {
        return Err(format!(
            "starts {bottom:.2} m above the floor; only one storey at y = 0 is read"
        ));
    }
    Ok((a, b, top - bottom))
}

/// Checks every edge of a room's polygon is covered by collinear wall segments, up to gaps of
/// [`EDGE_GAP_M`]; the message names the first edge that is not.
fn check_room_enclosed(polygon: &[Vec2], segments: &[Segment]) -> Result<(), String> {
    let n = polygon.len();
    for k in 0..n {
        let (a, b) = (polygon[k], polygon[(k + 1) % n]);
        let len = a.distance(b);
        if len < SAME_POINT_M {
            continue;
        }
        let dir = (b - a) / len;
        let mut covered: Vec<(f32, f32)> = segments
            .iter()
            .filter(|s| {
                let off = |p: Vec2| (p - a).perp_dot(dir).abs();
                off(s.start) < EDGE_GAP_M && off(s.end) < EDGE_GAP_M
            })
            .map(|s| {
                let (t0, t1) = ((s.start - a).dot(dir), (s.end - a).dot(dir));
                (t0.min(t1), t0.max(t1))
            })
            .collect();
        covered.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut reach = 0.0f32;
        for (t0, t1) in covered {
            if t0 > reach + EDGE_GAP_M {
                break;
            }
            reach = reach.max(t1);
        }
        if reach < len - EDGE_GAP_M {
            return Err(format!(
                "edge ({:.2}, {:.2})–({:.2}, {:.2}) has no wall beyond {reach:.2} m of its {len:.2} m",
                a.x, a.y, b.x, b.y
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The four ProcTHOR houses shipped in `scenes/assets/procthor/houses/`.
    pub(crate) fn shipped_houses() -> Vec<PathBuf> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/procthor/houses");
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn shipped_houses_import_with_their_goals_and_only_the_expected_warnings() {
        for path in shipped_houses() {
            let h = import_procthor_checked(&path, AssetDatabase::shipped(), AgentBody::default())
                .unwrap();
            assert!(!h.scene.goal_categories().is_empty(), "{}", h.scene.id);
            // Only house 2 has something to say: a leaning bat and a chair tucked away.
            let expected = usize::from(h.scene.id == "procthor_houses_20_house_2") * 2;
            assert_eq!(
                h.warnings.len(),
                expected,
                "{}: {:?}",
                h.scene.id,
                h.warnings
            );
            // Every object stands in a room; none but `other` lost its category.
            for o in &h.scene.objects {
                assert!(o.room.is_some(), "{:?}", o.source_id);
                let t = o.source_type.as_deref().unwrap();
                assert_eq!(o.category, category_of_procthor_type(t));
            }
        }
    }

    #[test]
    fn procthor_types_map_to_the_objectnav_goals() {
        let goals = [
            ("Television", Category::TvMonitor),
            ("HousePlant", Category::Plant),
            ("ArmChair", Category::Chair),
            ("Chair", Category::Chair),
            ("Sofa", Category::Sofa),
            ("Bed", Category::Bed),
            ("Toilet", Category::Toilet),
        ];
        for (t, c) in goals {
            assert_eq!(category_of_procthor_type(t), c, "{t}");
        }
        assert_eq!(category_of_procthor_type("FloorLamp"), Category::Lamp);
        assert_eq!(category_of_procthor_type("DogBed"), Category::Other);
        assert_eq!(category_of_procthor_type("Stool"), Category::Other);
        // Every type the table names exists in the database, but three iTHOR types it lacks
        // (kept for databases that have them).
        let db = AssetDatabase::shipped();
        let types: std::collections::HashSet<&str> =
            db.assets.values().map(|a| a.object_type.as_str()).collect();
        for (t, _) in PROCTHOR_TYPES
            .iter()
            .filter(|(t, _)| !["Bathtub", "Stove", "Mirror"].contains(t))
        {
            assert!(types.contains(t), "{t} is not a ProcTHOR type");
        }
    }

    #[test]
    fn quarter_turns_are_told_from_tilts() {
        assert_eq!(quarter_turns(270.0), Some(3));
        assert_eq!(quarter_turns(-2.4e-5), Some(0));
        assert_eq!(quarter_turns(49.4), None);
        assert_eq!(quarter_turns(0.4), Some(0));
        assert_eq!(quarter_turns(0.6), None);
    }
}
