//! The mesh path against the box path it must reproduce (ferret's own houses exported to GLB
//! and read back), and bad files.

use std::path::Path;

use glam::Vec3;
use rand::{Rng, SeedableRng};
use serde_json::json;

use super::*;
use crate::export::{glb, scene_to_glb};
use crate::generate::{HouseConfig, generate_house};
use crate::model::Category;
use crate::raycast::{FrameCamera, each_pixel};
use crate::solid::CompileOptions;

/// A generated house, its box geometry and the same house read back from its GLB.
fn round_trip(index: u64) -> (Scene, SceneGeometry, MeshScene, SceneGeometry) {
    let scene = generate_house(&HouseConfig::default(), 3, index)
        .unwrap()
        .scene;
    let boxes = SceneGeometry::build(&scene, CompileOptions::default(), AgentBody::default());
    let bytes = scene_to_glb(&scene, CompileOptions::default());
    let path = Path::new("house.glb");
    let prims = read::read_glb(&bytes, path, UpAxis::Y).unwrap();
    let mesh = model::assemble(path, &prims, None, None).unwrap();
    let geometry = mesh.geometry(AgentBody::default()).unwrap();
    (scene, boxes, mesh, geometry)
}

#[test]
fn exported_houses_read_back_with_the_same_model_depth_and_navigable_cells() {
    let (mut close, mut pixels, mut same_id) = (0u64, 0u64, 0u64);
    let (mut nav_both, mut nav_either) = (0u64, 0u64);
    for index in 0..2 {
        let (scene, boxes, mesh, geometry) = round_trip(index);
        // The model comes back whole: rooms and objects from the export's records.
        assert_eq!(mesh.scene.objects, scene.objects);
        assert_eq!(mesh.scene.rooms, scene.rooms);
        assert!(mesh.scene.storeys[0].floor_height.abs() < 1e-5);
        let nav = &boxes.nav;
        for j in 0..nav.depth {
            for i in 0..nav.width {
                let c = nav.cell_centre_xz(i, j);
                let a = nav.navigable[nav.index(i, j)];
                let b = geometry.nav.is_navigable(Vec3::new(c.x, 0.0, c.y));
                nav_both += (a && b) as u64;
                nav_either += (a || b) as u64;
            }
        }
        // Frames from random navigable poses at the three pitches.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(index);
        let cells: Vec<usize> = (0..nav.navigable.len())
            .filter(|&k| nav.navigable[k])
            .collect();
        for f in 0..12 {
            let k = cells[rng.random_range(0..cells.len())];
            let camera = FrameCamera {
                eye: nav.cell_centre(k % nav.width, k / nav.width) + Vec3::Y * 0.88,
                yaw: rng.random_range(-3.14..3.14),
                pitch: [-30.0f32, 0.0, 30.0][f % 3].to_radians(),
                width: 80,
                height: 60,
                focal_px: 40.0 / (0.5 * 79f32.to_radians()).tan(),
            };
            let mut depth = vec![(f32::NAN, 0u32); 80 * 60];
            boxes.rays.cast_frame(
                &camera,
                10.0,
                each_pixel(|k, _, hit| {
                    depth[k] = hit.map_or((f32::INFINITY, 0), |(leaf, t)| {
                        (t, boxes.rays.instance_of(leaf).0)
                    });
                }),
            );
            geometry.rays.cast_frame(
                &camera,
                10.0,
                each_pixel(|k, _, hit| {
                    let (t, id) = hit.map_or((f32::INFINITY, 0), |(leaf, t)| {
                        (t, geometry.rays.instance_of(leaf).0)
                    });
                    pixels += 1;
                    close += (t == depth[k].0 || (t - depth[k].0).abs() <= 1e-3) as u64;
                    same_id += (id == depth[k].1) as u64;
                }),
            );
        }
    }
    let share = close as f64 / pixels as f64;
    eprintln!(
        "depth within 1 mm: {close} of {pixels}; ids equal: {same_id}; navigable cells: {nav_both} of {nav_either}"
    );
    assert!(
        share >= 0.999,
        "depth within 1 mm on {share:.5} of {pixels} pixels"
    );
    assert!(
        same_id as f64 / pixels as f64 >= 0.99,
        "ids equal on {same_id} of {pixels}"
    );
    let nav_share = nav_both as f64 / nav_either as f64;
    assert!(
        nav_share >= 0.99,
        "navigable cells agree on {nav_share:.4} of {nav_either}"
    );
}

#[test]
fn the_body_is_stopped_by_a_read_back_wall_where_the_boxes_stop_it() {
    let (_, boxes, _, geometry) = round_trip(0);
    let (a, b) = (
        boxes.colliders.as_ref().unwrap(),
        geometry.colliders.as_ref().unwrap(),
    );
    let nav = &boxes.nav;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let cells: Vec<usize> = (0..nav.navigable.len())
        .filter(|&k| nav.navigable[k])
        .collect();
    let mut agree = 0;
    for _ in 0..200 {
        let k = cells[rng.random_range(0..cells.len())];
        let base = nav.cell_centre(k % nav.width, k / nav.width);
        let yaw: f32 = rng.random_range(-3.14..3.14);
        let motion = Vec3::new(yaw.sin(), 0.0, yaw.cos()) * 1.5;
        let (ta, tb) = (
            a.sweep_cylinder(base, 0.18, 0.88, 0.2, motion),
            b.sweep_cylinder(base, 0.18, 0.88, 0.2, motion),
        );
        agree += ((ta - tb).abs() * 1.5 < 0.01) as u32;
    }
    eprintln!("sweeps within 1 cm: {agree} of 200");
    assert!(agree >= 196, "{agree} of 200 sweeps end within 1 cm");
}

/// A GLB of one node per `(name, triangles, colours)` entry, positions and optional COLOR_0.
fn hand_glb(nodes: &[(&str, Vec<[f32; 3]>, Option<Vec<[u8; 4]>>)]) -> Vec<u8> {
    let mut bin: Vec<u8> = Vec::new();
    let (mut views, mut accessors, mut meshes, mut gnodes) = (vec![], vec![], vec![], vec![]);
    for (name, positions, colours) in nodes {
        let offset = bin.len();
        for p in positions {
            for v in p {
                bin.extend_from_slice(&v.to_le_bytes());
            }
        }
        views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": positions.len() * 12}));
        let (lo, hi) = positions
            .iter()
            .fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), p| {
                (
                    std::array::from_fn(|i| lo[i].min(p[i])),
                    std::array::from_fn(|i| hi[i].max(p[i])),
                )
            });
        accessors.push(json!({"bufferView": views.len() - 1, "componentType": 5126, "count": positions.len(), "type": "VEC3", "min": lo, "max": hi}));
        let mut attributes = json!({"POSITION": accessors.len() - 1});
        if let Some(c) = colours {
            let offset = bin.len();
            for v in c {
                bin.extend_from_slice(v);
            }
            views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": c.len() * 4}));
            accessors.push(json!({"bufferView": views.len() - 1, "componentType": 5121, "normalized": true, "count": c.len(), "type": "VEC4"}));
            attributes["COLOR_0"] = json!(accessors.len() - 1);
        }
        meshes.push(json!({"primitives": [{"attributes": attributes}]}));
        gnodes.push(json!({"name": name, "mesh": meshes.len() - 1}));
    }
    let doc = json!({
        "asset": {"version": "2.0"}, "scene": 0,
        "scenes": [{"nodes": (0..gnodes.len()).collect::<Vec<_>>()}],
        "nodes": gnodes, "meshes": meshes, "accessors": accessors, "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}],
    });
    glb(serde_json::to_vec(&doc).unwrap(), bin)
}

/// Two triangles of the horizontal rectangle `[x0, x1] × [z0, z1]` at height `y`, facing up.
fn quad(x0: f32, x1: f32, z0: f32, z1: f32, y: f32) -> Vec<[f32; 3]> {
    vec![
        [x0, y, z0],
        [x0, y, z1],
        [x1, y, z1],
        [x0, y, z0],
        [x1, y, z1],
        [x1, y, z0],
    ]
}

#[test]
fn an_hm3d_style_semantic_mesh_gets_its_instances_and_categories_from_the_sidecar() {
    let dir = tempfile::tempdir().unwrap();
    // A 4 m × 4 m floor painted red, a 1 m-high "couch" block top painted green (its top is
    // enough to be an obstacle in the body's band), and one triangle of no listed colour.
    let mut tris = quad(0.0, 4.0, 0.0, 4.0, 0.0);
    let red = vec![[255, 0, 0, 255]; tris.len()];
    let mut colours = red;
    let top = quad(1.0, 2.0, 1.0, 2.0, 0.5);
    colours.extend(vec![[0, 255, 0, 255]; top.len()]);
    tris.extend(top);
    tris.extend([[3.0, 2.0, 3.0], [3.5, 2.0, 3.0], [3.0, 2.0, 3.5]]);
    colours.extend(vec![[9, 9, 9, 255]; 3]);
    std::fs::write(
        dir.path().join("room.semantic.glb"),
        hand_glb(&[("mesh", tris, Some(colours))]),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("room.semantic.txt"),
        "HM3D Semantic Annotations\n3,FF0000,\"floor\",0\n7,00FF00,\"couch\",0\n",
    )
    .unwrap();
    let source = MeshSource {
        semantics: Semantics::Hm3d("room.semantic.txt".into()),
        ..MeshSource::new("room.semantic.glb")
    };
    let mesh = load_mesh_scene(&source, dir.path()).unwrap();
    assert_eq!(mesh.scene.id, "room");
    assert_eq!(mesh.scene.storeys[0].floor_height, 0.0);
    assert_eq!(mesh.scene.objects.len(), 1);
    let couch = &mesh.scene.objects[0];
    assert_eq!(
        (couch.id.0, couch.category, couch.source_type.as_deref()),
        (7, Category::Sofa, Some("couch"))
    );
    assert!((couch.bounds.centre - Vec3::new(1.5, 0.5, 1.5)).length() < 1e-6);
    let ids: std::collections::BTreeSet<u32> = mesh.triangles.iter().map(|t| t.id.0).collect();
    assert_eq!(
        ids.into_iter().collect::<Vec<_>>(),
        vec![3, 7, 8],
        "8: the unannotated triangle"
    );
    let g = mesh.geometry(AgentBody::default()).unwrap();
    assert!(g.nav.is_navigable(Vec3::new(3.0, 0.0, 1.0)));
    assert!(
        !g.nav.is_navigable(Vec3::new(1.5, 0.0, 1.5)),
        "under the couch top"
    );
    let hit = g
        .rays
        .cast_ray(Vec3::new(1.5, 1.5, 1.5), Vec3::NEG_Y, 5.0)
        .unwrap();
    assert_eq!(hit.instance.0, 7);
    assert!((hit.distance_m - 1.0).abs() < 1e-5 && hit.normal.y > 0.99);
}

#[test]
fn a_mesh_without_colours_cannot_take_a_sidecar() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("a.glb"),
        hand_glb(&[("floor", quad(0.0, 1.0, 0.0, 1.0, 0.0), None)]),
    )
    .unwrap();
    std::fs::write(dir.path().join("a.txt"), "1,FF0000,\"bed\",0\n").unwrap();
    let source = MeshSource {
        semantics: Semantics::Hm3d("a.txt".into()),
        ..MeshSource::new("a.glb")
    };
    let e = load_mesh_scene(&source, dir.path())
        .unwrap_err()
        .to_string();
    assert!(e.contains("a.glb: node 0 (`floor`): no COLOR_0"), "{e}");
}

#[test]
fn bad_files_are_one_line_errors_naming_the_file_and_the_fault() {
    let dir = tempfile::tempdir().unwrap();
    let load = |name: &str, bytes: &[u8]| {
        std::fs::write(dir.path().join(name), bytes).unwrap();
        load_mesh_scene(&MeshSource::new(name), dir.path())
            .unwrap_err()
            .to_string()
    };
    let e = load("text.glb", b"not a gltf file at all");
    assert!(e.contains("text.glb: not a readable glTF file"), "{e}");
    let good = hand_glb(&[("floor", quad(0.0, 1.0, 0.0, 1.0, 0.0), None)]);
    let e = load("cut.glb", &good[..good.len() / 2]);
    assert!(e.contains("cut.glb: not a readable glTF file"), "{e}");
    let mut tris = quad(0.0, 1.0, 0.0, 1.0, 0.0);
    tris[4][1] = f32::NAN;
    let e = load("nan.glb", &hand_glb(&[("floor", tris, None)]));
    assert!(
        e.contains("nan.glb: node 0 (`floor`) primitive 0: vertex 4 is at"),
        "{e}"
    );
    let e = load_mesh_scene(&MeshSource::new("missing.glb"), dir.path())
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.glb: cannot read"), "{e}");
    assert_eq!(e.lines().count(), 1);
    let e = load(
        "wall.glb",
        &hand_glb(&[(
            "wall_1",
            vec![[0.0, 0.0, 0.0], [0.0, 2.0, 0.0], [1.0, 0.0, 0.0]],
            None,
        )]),
    );
    assert!(e.contains("wall.glb: no upward-facing floor found"), "{e}");
}

#[test]
fn a_z_up_file_is_turned_into_ferrets_frame() {
    let dir = tempfile::tempdir().unwrap();
    // The floor quad written Z-up: (x, y_file, z_file=height) with the height 0.
    let tris: Vec<[f32; 3]> = quad(0.0, 2.0, -3.0, -1.0, 0.0)
        .into_iter()
        .map(|[x, y, z]| [x, -z, y])
        .collect();
    std::fs::write(dir.path().join("z.glb"), hand_glb(&[("floor", tris, None)])).unwrap();
    let source = MeshSource {
        up: UpAxis::Z,
        ..MeshSource::new("z.glb")
    };
    let mesh = load_mesh_scene(&source, dir.path()).unwrap();
    let g = mesh.geometry(AgentBody::default()).unwrap();
    assert!(g.nav.is_navigable(Vec3::new(1.0, 0.0, -2.0)));
}
