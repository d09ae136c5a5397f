//! A scene as a binary glTF 2.0 file (docs/SCENES.md §4): the solid boxes ferret casts rays
//! against, one node per instance named `<category>_<id>` (rooms `<room type>_<id>`, walls
//! `wall_<id>`), one material per surface kind coloured as the top-down pictures are, metres,
//! +Y up, vertices in world coordinates (node transforms are the identity). Node `extras`
//! carry `instance_id` and `kind` so a reader need not parse names, and objects' and rooms'
//! own records (`object`, `room`) so [`crate::mesh`] reads the model back whole.

use std::collections::BTreeMap;
use std::path::Path;

use glam::Vec3;
use serde_json::{Value, json};

use crate::model::{InstanceId, Scene};
use crate::render::surface_colour;
use crate::solid::{CompileOptions, SolidBox, Surface, solid_boxes};

/// glTF's `ARRAY_BUFFER` and `ELEMENT_ARRAY_BUFFER` buffer-view targets.
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
/// glTF component types: FLOAT and UNSIGNED_INT.
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;

/// The material name of a surface kind (also how a reader tells them apart).
pub fn surface_name(s: Surface) -> String {
    match s {
        Surface::Floor(t) => format!("floor_{}", t.name()),
        Surface::Ceiling => "ceiling".into(),
        Surface::Wall => "wall".into(),
        Surface::Window => "window".into(),
        Surface::Door => "door".into(),
        Surface::Object(c) => format!("object_{}", c.name()),
    }
}

/// The surface kind a material name written by [`surface_name`] stands for.
pub fn surface_from_name(name: &str) -> Option<Surface> {
    use crate::model::{Category, RoomType};
    match name {
        "ceiling" => Some(Surface::Ceiling),
        "wall" => Some(Surface::Wall),
        "window" => Some(Surface::Window),
        "door" => Some(Surface::Door),
        _ => {
            if let Some(room) = name.strip_prefix("floor_") {
                RoomType::ALL
                    .into_iter()
                    .find(|t| t.name() == room)
                    .map(Surface::Floor)
            } else {
                name.strip_prefix("object_")
                    .and_then(Category::from_name)
                    .map(Surface::Object)
            }
        }
    }
}

/// sRGB 8-bit → linear (glTF's `baseColorFactor` is linear).
fn linear(c: u8) -> f32 {
    let c = c as f32 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// The node name of an instance.
fn node_name(scene: &Scene, id: InstanceId, surface: Surface) -> (String, &'static str) {
    if let Some(o) = scene.object(id) {
        return (o.name(), "object");
    }
    if let Some(r) = scene.room(id) {
        return (format!("{}_{}", r.room_type.name(), id.0), "room");
    }
    match surface {
        Surface::Wall | Surface::Window | Surface::Door => (format!("wall_{}", id.0), "wall"),
        _ => (format!("surface_{}", id.0), "surface"),
    }
}

/// Appends one box's 24 vertices (4 per face, flat normals) and 36 indices, numbered from
/// the primitive's first vertex at `pos[first..]` (glTF indices are relative to the
/// primitive's own POSITION accessor).
fn push_box(
    b: &SolidBox,
    first: usize,
    pos: &mut Vec<f32>,
    nrm: &mut Vec<f32>,
    idx: &mut Vec<u32>,
) {
    let h = b.obb.half_extents;
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for sign in [-1.0f32, 1.0] {
            let mut n = Vec3::ZERO;
            n[axis] = sign;
            let base = ((pos.len() - first) / 3) as u32;
            for (su, sv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let mut p = Vec3::ZERO;
                p[axis] = sign * h[axis];
                p[u] = su * h[u];
                p[v] = sv * h[v];
                let w = b.obb.local_to_world(p);
                pos.extend_from_slice(&w.to_array());
                // The yaw turns normals as it turns points (about the centre).
                let wn = b.obb.local_to_world(n) - b.obb.centre;
                nrm.extend_from_slice(&wn.to_array());
            }
            // u × v = axis: counter-clockwise seen from outside on the + face.
            if sign > 0.0 {
                idx.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
            } else {
                idx.extend_from_slice(&[base, base + 2, base + 1, base, base + 3, base + 2]);
            }
        }
    }
}

/// The scene compiled with `options` as GLB bytes.
pub fn scene_to_glb(scene: &Scene, options: CompileOptions) -> Vec<u8> {
    let boxes = solid_boxes(scene, options);
    // Instances in id order; within each, one primitive per surface kind.
    let mut instances: BTreeMap<u32, BTreeMap<String, (Surface, Vec<&SolidBox>)>> = BTreeMap::new();
    for b in &boxes {
        instances
            .entry(b.id.0)
            .or_default()
            .entry(surface_name(b.surface))
            .or_insert((b.surface, Vec::new()))
            .1
            .push(b);
    }
    let mut materials: Vec<Value> = Vec::new();
    let mut material_of: BTreeMap<String, usize> = BTreeMap::new();
    let (mut pos, mut nrm, mut idx) = (Vec::new(), Vec::new(), Vec::new());
    let (mut accessors, mut meshes, mut nodes) = (Vec::new(), Vec::new(), Vec::new());
    for (&id, kinds) in &instances {
        let mut primitives = Vec::new();
        let mut first_surface = None;
        for (name, (surface, list)) in kinds {
            first_surface.get_or_insert(*surface);
            let material = *material_of.entry(name.clone()).or_insert_with(|| {
                let [r, g, b] = surface_colour(*surface);
                materials.push(json!({
                    "name": name,
                    "pbrMetallicRoughness": {
                        "baseColorFactor": [linear(r), linear(g), linear(b), 1.0],
                        "metallicFactor": 0.0,
                        "roughnessFactor": 0.9,
                    },
                }));
                materials.len() - 1
            });
            let (p0, i0) = (pos.len(), idx.len());
            for b in list {
                push_box(b, p0, &mut pos, &mut nrm, &mut idx);
            }
            let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            for p in pos[p0..].chunks_exact(3) {
                let p = Vec3::from_slice(p);
                lo = lo.min(p);
                hi = hi.max(p);
            }
            let count = (pos.len() - p0) / 3;
            let a = accessors.len();
            accessors.push(
                json!({"bufferView": 0, "byteOffset": p0 * 4, "componentType": FLOAT,
                "count": count, "type": "VEC3", "min": lo.to_array(), "max": hi.to_array()}),
            );
            accessors.push(
                json!({"bufferView": 1, "byteOffset": p0 * 4, "componentType": FLOAT,
                "count": count, "type": "VEC3"}),
            );
            accessors.push(json!({"bufferView": 2, "byteOffset": i0 * 4,
                "componentType": UNSIGNED_INT, "count": idx.len() - i0, "type": "SCALAR"}));
            primitives.push(json!({
                "attributes": {"POSITION": a, "NORMAL": a + 1},
                "indices": a + 2,
                "material": material,
            }));
        }
        let surface = first_surface.expect("an instance has a box");
        let (name, kind) = node_name(scene, InstanceId(id), surface);
        let mut extras = json!({"instance_id": id, "kind": kind});
        // The model's own record rides along, so a mesh read back is the scene it was
        // (oriented bounds, room, parts), not boxes guessed from triangles.
        if let Some(o) = scene.object(InstanceId(id)) {
            extras["category"] = json!(o.category.name());
            extras["object"] = serde_json::to_value(o).expect("a plain record");
        }
        if let Some(r) = scene.room(InstanceId(id)) {
            extras["room"] = serde_json::to_value(r).expect("a plain record");
        }
        meshes.push(json!({"name": name, "primitives": primitives}));
        nodes.push(json!({"name": name, "mesh": meshes.len() - 1, "extras": extras}));
    }
    let mut bin: Vec<u8> = Vec::with_capacity((pos.len() + nrm.len() + idx.len()) * 4);
    for v in &pos {
        bin.extend_from_slice(&v.to_le_bytes());
    }
    for v in &nrm {
        bin.extend_from_slice(&v.to_le_bytes());
    }
    for v in &idx {
        bin.extend_from_slice(&v.to_le_bytes());
    }
    let (pb, ib) = (pos.len() * 4, idx.len() * 4);
    let gltf = json!({
        "asset": {"version": "2.0", "generator": "ferret"},
        "extras": {"scene_id": scene.id, "units": "metres", "up": "+Y"},
        "scene": 0,
        "scenes": [{"name": scene.id, "nodes": (0..nodes.len()).collect::<Vec<_>>()}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "accessors": accessors,
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": pb, "target": ARRAY_BUFFER},
            {"buffer": 0, "byteOffset": pb, "byteLength": pb, "target": ARRAY_BUFFER},
            {"buffer": 0, "byteOffset": 2 * pb, "byteLength": ib, "target": ELEMENT_ARRAY_BUFFER},
        ],
        "buffers": [{"byteLength": bin.len()}],
    });
    glb(
        serde_json::to_vec(&gltf).expect("JSON of plain values"),
        bin,
    )
}

/// Packs a JSON and a binary chunk into a GLB container (glTF 2.0 §4.4), each padded to 4
/// bytes (JSON with spaces, binary with zeros).
pub(crate) fn glb(mut json: Vec<u8>, mut bin: Vec<u8>) -> Vec<u8> {
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

/// Writes the scene as a GLB file (windows as opaque panes, as ferret casts them).
pub fn write_glb(scene: &Scene, path: &Path) -> std::io::Result<()> {
    std::fs::write(path, scene_to_glb(scene, CompileOptions::default()))
}
