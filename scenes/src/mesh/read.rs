//! Reading a binary glTF 2.0 file into world-frame triangle groups: the node tree with its
//! transforms applied, triangle primitives only, buffers inside the file (the GLB's BIN chunk).

use std::path::Path;

use glam::{Mat4, Vec3};
use gltf::buffer::Source;
use gltf::mesh::Mode;

use super::{MeshError, UpAxis};

/// Farthest a vertex may lie from the origin on any axis (m): a house fits, a file in
/// millimetres or a corrupt buffer does not.
pub const MAX_COORDINATE_M: f32 = 100.0;

/// One triangle primitive of one node, in ferret's frame (m, +Y up).
pub(crate) struct NodePrimitive {
    /// The node's index in the file.
    pub node_index: usize,
    /// The node's name, if any.
    pub node: Option<String>,
    /// The node's `extras` (JSON), if any.
    pub extras: Option<serde_json::Value>,
    /// The primitive's material name, if any.
    pub material: Option<String>,
    /// Triangles, corners in the file's winding.
    pub triangles: Vec<[Vec3; 3]>,
    /// Colour (8-bit RGB) of each triangle's first corner, when the primitive has `COLOR_0`.
    pub colours: Option<Vec<[u8; 3]>>,
}

/// The matrix that takes the file's frame to ferret's (+Y up, −Z forward).
fn up_axis_matrix(up: UpAxis) -> Mat4 {
    match up {
        UpAxis::Y => Mat4::IDENTITY,
        // Z up, +Y forward (Habitat's `up: [0,0,1]`, `front: [0,1,0]`): (x, y, z) → (x, z, −y).
        UpAxis::Z => Mat4::from_cols_array(&[
            1.0, 0.0, 0.0, 0.0, //
            0.0, 0.0, -1.0, 0.0, //
            0.0, 1.0, 0.0, 0.0, //
            0.0, 0.0, 0.0, 1.0,
        ]),
    }
}

/// Every triangle primitive of the file's default scene (or of all root nodes when it names
/// none), transformed into ferret's frame.
pub(crate) fn read_glb(
    bytes: &[u8],
    path: &Path,
    up: UpAxis,
) -> Result<Vec<NodePrimitive>, MeshError> {
    let err = |message: String| MeshError::new(path, message);
    let file =
        gltf::Gltf::from_slice(bytes).map_err(|e| err(format!("not a readable glTF file: {e}")))?;
    let document = &file.document;
    let blob = file.blob.as_deref();
    for b in document.buffers() {
        if let Source::Uri(uri) = b.source() {
            let shown: String = uri.chars().take(60).collect();
            return Err(err(format!(
                "buffer {} is outside the file (`{shown}`): only buffers inside a .glb are read",
                b.index()
            )));
        }
    }
    let roots: Vec<gltf::Node> = match document
        .default_scene()
        .or_else(|| document.scenes().next())
    {
        Some(scene) => scene.nodes().collect(),
        None => document.nodes().collect(),
    };
    let mut out = Vec::new();
    let mut stack: Vec<(gltf::Node, Mat4)> = roots
        .into_iter()
        .rev()
        .map(|n| (n, up_axis_matrix(up)))
        .collect();
    while let Some((node, parent)) = stack.pop() {
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        for child in node.children().collect::<Vec<_>>().into_iter().rev() {
            stack.push((child, world));
        }
        let Some(mesh) = node.mesh() else { continue };
        let extras = match node.extras() {
            Some(raw) => Some(
                serde_json::from_str(raw.get())
                    .map_err(|e| err(format!("node {}: extras are not JSON: {e}", node.index())))?,
            ),
            None => None,
        };
        for (p, primitive) in mesh.primitives().enumerate() {
            let what = format!(
                "node {} (`{}`) primitive {p}",
                node.index(),
                node.name().unwrap_or("")
            );
            if primitive.mode() != Mode::Triangles {
                return Err(err(format!(
                    "{what}: mode {:?}: only triangle lists are read",
                    primitive.mode()
                )));
            }
            let reader = primitive.reader(|b| match b.source() {
                Source::Bin => blob,
                Source::Uri(_) => None,
            });
            let positions: Vec<Vec3> = reader
                .read_positions()
                .ok_or_else(|| err(format!("{what}: no POSITION data in the file")))?
                .map(|p| world.transform_point3(Vec3::from_array(p)))
                .collect();
            if let Some(k) = positions
                .iter()
                .position(|v| !v.is_finite() || v.abs().max_element() > MAX_COORDINATE_M)
            {
                return Err(err(format!(
                    "{what}: vertex {k} is at {} (not finite or beyond ±{MAX_COORDINATE_M} m)",
                    positions[k]
                )));
            }
            let indices: Vec<u32> = match reader.read_indices() {
                Some(i) => i.into_u32().collect(),
                None => (0..positions.len() as u32).collect(),
            };
            if indices.len() % 3 != 0 {
                return Err(err(format!(
                    "{what}: {} indices is not a whole number of triangles",
                    indices.len()
                )));
            }
            if let Some(&bad) = indices.iter().find(|&&i| i as usize >= positions.len()) {
                return Err(err(format!(
                    "{what}: index {bad} past its {} vertices",
                    positions.len()
                )));
            }
            let vertex_colours: Option<Vec<[u8; 3]>> =
                reader.read_colors(0).map(|c| c.into_rgb_u8().collect());
            if vertex_colours
                .as_ref()
                .is_some_and(|c| c.len() != positions.len())
            {
                return Err(err(format!(
                    "{what}: COLOR_0 and POSITION differ in length"
                )));
            }
            let triangles = indices
                .chunks_exact(3)
                .map(|t| t.iter().map(|&i| positions[i as usize]).collect::<Vec<_>>())
                .map(|c| [c[0], c[1], c[2]])
                .collect();
            let colours =
                vertex_colours.map(|c| indices.chunks_exact(3).map(|t| c[t[0] as usize]).collect());
            out.push(NodePrimitive {
                node_index: node.index(),
                node: node.name().map(str::to_owned),
                extras: extras.clone(),
                material: primitive.material().name().map(str::to_owned),
                triangles,
                colours,
            });
        }
    }
    Ok(out)
}
