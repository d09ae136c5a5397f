//! A mesh scene's model from its primitives: each triangle's instance and surface kind,
//! the storey's floor height, rooms and objects.

use std::collections::BTreeMap;
use std::path::Path;

use glam::{Vec2, Vec3};

use super::semantics::{RawKind, SemanticTable, raw_kind};
use super::{MeshError, MeshScene, read::NodePrimitive, scene_id_of};
use crate::export::surface_from_name;
use crate::model::{
    Category, Frame, InstanceId, Obb, ObjectInstance, Room, RoomType, Scene, Storey,
    polygon_contains,
};
use crate::raycast::MeshTriangle;
use crate::solid::Surface;

/// Height band in which upward-facing area is pooled to find the floor (m): our choice, a
/// floor's tiles and rugs fall in one band, a table top does not.
const FLOOR_BAND_M: f32 = 0.05;

/// What an instance of the mesh is.
#[derive(Clone, Debug)]
enum Kind {
    /// An object, with its record when the file carries one (ferret's export does).
    Object {
        category: Category,
        record: Option<ObjectInstance>,
        source_type: Option<String>,
    },
    /// A room's floor (and ceiling), with its record when the file carries one.
    Room {
        room_type: RoomType,
        record: Option<Room>,
    },
    /// Walls and everything else that is the building.
    Structure,
}

/// `<prefix>_<number>` split, e.g. `tv_monitor_12` → (`tv_monitor`, 12).
fn split_name(name: &str) -> Option<(&str, u32)> {
    let (prefix, id) = name.rsplit_once('_')?;
    Some((prefix, id.parse().ok()?))
}

/// The instance id and kind a node declares through its extras or its name, if any.
fn node_instance(p: &NodePrimitive, path: &Path) -> Result<Option<(u32, Kind)>, MeshError> {
    let what = || {
        format!(
            "node {} (`{}`)",
            p.node_index,
            p.node.as_deref().unwrap_or("")
        )
    };
    let extras = p.extras.as_ref();
    let field = |k: &str| extras.and_then(|e| e.get(k));
    if let Some(v) = field("object") {
        let o: ObjectInstance = serde_json::from_value(v.clone())
            .map_err(|e| MeshError::new(path, format!("{}: extras.object: {e}", what())))?;
        let kind = Kind::Object {
            category: o.category,
            source_type: o.source_type.clone(),
            record: Some(o.clone()),
        };
        return Ok(Some((o.id.0, kind)));
    }
    if let Some(v) = field("room") {
        let r: Room = serde_json::from_value(v.clone())
            .map_err(|e| MeshError::new(path, format!("{}: extras.room: {e}", what())))?;
        return Ok(Some((
            r.id.0,
            Kind::Room {
                room_type: r.room_type,
                record: Some(r),
            },
        )));
    }
    let named = p.node.as_deref().and_then(split_name);
    let id = match field("instance_id") {
        Some(v) => Some(
            v.as_u64()
                .and_then(|v| u32::try_from(v).ok())
                .ok_or_else(|| {
                    MeshError::new(
                        path,
                        format!("{}: extras.instance_id is not a whole number", what()),
                    )
                })?,
        ),
        None => named.map(|(_, id)| id),
    };
    let Some(id) = id else { return Ok(None) };
    let prefix = field("category")
        .and_then(|v| v.as_str())
        .or(named.map(|(p, _)| p));
    let kind = match prefix {
        Some(name) => match (
            Category::from_name(name),
            RoomType::ALL.into_iter().find(|t| t.name() == name),
        ) {
            (Some(category), _) => Kind::Object {
                category,
                record: None,
                source_type: None,
            },
            (None, Some(room_type)) => Kind::Room {
                room_type,
                record: None,
            },
            _ => Kind::Structure,
        },
        None => Kind::Structure,
    };
    Ok(Some((id, kind)))
}

/// The surface kind of a primitive: its material's name when ferret's export wrote it,
/// otherwise what its instance is.
fn surface_of(material: Option<&str>, kind: &Kind) -> Surface {
    if let Some(s) = material.and_then(surface_from_name) {
        return s;
    }
    match kind {
        Kind::Object { category, .. } => Surface::Object(*category),
        Kind::Room { room_type, .. } => Surface::Floor(*room_type),
        Kind::Structure => Surface::Wall,
    }
}

/// Instances and triangles of a file whose nodes name them.
fn from_nodes(
    primitives: &[NodePrimitive],
    path: &Path,
) -> Result<(BTreeMap<u32, Kind>, Vec<MeshTriangle>), MeshError> {
    let mut declared = Vec::with_capacity(primitives.len());
    for p in primitives {
        declared.push(node_instance(p, path)?);
    }
    // Nodes that declare nothing are structure, one instance per node, numbered past the
    // declared ids in file order.
    let mut next = declared
        .iter()
        .flatten()
        .map(|(id, _)| id + 1)
        .max()
        .unwrap_or(1);
    let mut fresh: BTreeMap<usize, u32> = BTreeMap::new();
    let mut kinds = BTreeMap::new();
    let mut triangles = Vec::new();
    for (p, d) in primitives.iter().zip(declared) {
        let (id, kind) = match d {
            Some(d) => d,
            None => {
                let id = *fresh.entry(p.node_index).or_insert_with(|| {
                    next += 1;
                    next - 1
                });
                (id, Kind::Structure)
            }
        };
        let surface = surface_of(p.material.as_deref(), &kind);
        triangles.extend(p.triangles.iter().map(|&corners| MeshTriangle {
            corners,
            id: InstanceId(id),
            surface,
        }));
        kinds.entry(id).or_insert(kind);
    }
    Ok((kinds, triangles))
}

/// Instances and triangles of a file painted per vertex, named by an HM3D sidecar.
fn from_sidecar(
    primitives: &[NodePrimitive],
    path: &Path,
    sidecar: &Path,
    table: &SemanticTable,
) -> Result<(BTreeMap<u32, Kind>, Vec<MeshTriangle>), MeshError> {
    // Triangles whose colour the sidecar does not list are one structure instance.
    let unannotated = table.by_colour.values().map(|s| s.id).max().unwrap_or(0) + 1;
    let mut kinds = BTreeMap::new();
    let mut triangles = Vec::new();
    for p in primitives {
        let colours = p.colours.as_ref().ok_or_else(|| {
            MeshError::new(
                path,
                format!(
                    "node {} (`{}`): no COLOR_0: {} names instances by vertex colour",
                    p.node_index,
                    p.node.as_deref().unwrap_or(""),
                    sidecar.display()
                ),
            )
        })?;
        for (&corners, colour) in p.triangles.iter().zip(colours) {
            let (id, surface) = match table.by_colour.get(colour) {
                None => {
                    kinds.entry(unannotated).or_insert(Kind::Structure);
                    (unannotated, Surface::Wall)
                }
                Some(inst) => {
                    let (kind, surface) = match raw_kind(&inst.raw_name) {
                        // HM3D's floors name no room type: ours is a choice of colour only.
                        RawKind::Floor => (Kind::Structure, Surface::Floor(RoomType::LivingRoom)),
                        RawKind::Ceiling => (Kind::Structure, Surface::Ceiling),
                        RawKind::Structure => (Kind::Structure, Surface::Wall),
                        RawKind::Object(category) => (
                            Kind::Object {
                                category,
                                record: None,
                                source_type: Some(inst.raw_name.clone()),
                            },
                            Surface::Object(category),
                        ),
                    };
                    kinds.entry(inst.id).or_insert(kind);
                    (inst.id, surface)
                }
            };
            triangles.push(MeshTriangle {
                corners,
                id: InstanceId(id),
                surface,
            });
        }
    }
    Ok((kinds, triangles))
}

fn normal_and_area(t: &MeshTriangle) -> (Vec3, f32) {
    let [a, b, c] = t.corners;
    let n = (b - a).cross(c - a);
    (n.normalize_or_zero(), 0.5 * n.length())
}

/// The floor height: the lowest band of upward-facing area holding at least half as much as
/// the fullest band (a storey's floor, not a step or a sunken shower tray), at its
/// area-weighted median height.
fn find_floor(triangles: &[MeshTriangle]) -> Option<f32> {
    let mut bands: BTreeMap<i64, Vec<(f32, f32)>> = BTreeMap::new();
    for t in triangles {
        let (n, area) = normal_and_area(t);
        if n.y > 0.9 && area > 0.0 {
            let y = (t.corners[0].y + t.corners[1].y + t.corners[2].y) / 3.0;
            bands
                .entry((y / FLOOR_BAND_M).round() as i64)
                .or_default()
                .push((y, area));
        }
    }
    let total = |b: &Vec<(f32, f32)>| b.iter().map(|x| x.1).sum::<f32>();
    let fullest = bands.values().map(total).fold(0.0, f32::max);
    let (_, band) = bands.iter_mut().find(|(_, b)| total(b) >= 0.5 * fullest)?;
    band.sort_by(|a, b| a.0.total_cmp(&b.0));
    let half = 0.5 * total(band);
    let mut acc = 0.0;
    band.iter()
        .find(|(_, a)| {
            acc += a;
            acc >= half
        })
        .map(|&(y, _)| y)
}

/// The model and triangles of a read file.
pub(super) fn assemble(
    path: &Path,
    primitives: &[NodePrimitive],
    sidecar: Option<(&Path, &SemanticTable)>,
    floor_y: Option<f32>,
) -> Result<MeshScene, MeshError> {
    let (kinds, triangles) = match sidecar {
        None => from_nodes(primitives, path)?,
        Some((p, table)) => from_sidecar(primitives, path, p, table)?,
    };
    if triangles.is_empty() {
        return Err(MeshError::new(path, "holds no triangle".into()));
    }
    let floor = match floor_y {
        Some(y) => y,
        None => find_floor(&triangles).ok_or_else(|| {
            MeshError::new(
                path,
                "no upward-facing floor found: give `floor_y` in the suite".into(),
            )
        })?,
    };
    let top = triangles
        .iter()
        .flat_map(|t| t.corners)
        .map(|p| p.y)
        .fold(floor, f32::max);
    // Each instance's triangles' bounds, for rooms and objects that carry no record.
    let mut extent: BTreeMap<u32, (Vec3, Vec3)> = BTreeMap::new();
    for t in &triangles {
        let e = extent
            .entry(t.id.0)
            .or_insert((Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)));
        for p in t.corners {
            *e = (e.0.min(p), e.1.max(p));
        }
    }
    let mut rooms = Vec::new();
    for (&id, kind) in &kinds {
        if let Kind::Room { room_type, record } = kind {
            rooms.push(record.clone().unwrap_or_else(|| {
                let (lo, hi) = extent[&id];
                Room {
                    id: InstanceId(id),
                    room_type: *room_type,
                    storey: 0,
                    polygon: vec![
                        Vec2::new(lo.x, lo.z),
                        Vec2::new(hi.x, lo.z),
                        Vec2::new(hi.x, hi.z),
                        Vec2::new(lo.x, hi.z),
                    ],
                }
            }));
        }
    }
    let mut objects = Vec::new();
    for (&id, kind) in &kinds {
        if let Kind::Object {
            category,
            record,
            source_type,
        } = kind
        {
            objects.push(record.clone().unwrap_or_else(|| {
                let (lo, hi) = extent[&id];
                let centre = 0.5 * (lo + hi);
                let room = rooms
                    .iter()
                    .find(|r| polygon_contains(&r.polygon, Vec2::new(centre.x, centre.z)))
                    .map(|r| r.id);
                ObjectInstance {
                    id: InstanceId(id),
                    category: *category,
                    room,
                    bounds: Obb {
                        centre,
                        half_extents: 0.5 * (hi - lo),
                        yaw: 0.0,
                    },
                    parts: Vec::new(),
                    source_type: source_type.clone(),
                    source_id: None,
                }
            }));
        }
    }
    let scene = Scene {
        id: scene_id_of(path),
        frame: Frame::default(),
        storeys: vec![Storey {
            floor_height: floor,
            ceiling_height: (top - floor).max(0.0),
        }],
        rooms,
        walls: Vec::new(),
        objects,
    };
    Ok(MeshScene {
        scene,
        triangles,
        source: path.to_owned(),
    })
}
