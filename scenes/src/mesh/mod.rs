//! Scenes read from triangle meshes (docs/SCENES.md §5): a binary glTF file whose instances
//! come from node names and extras (ferret's own export, or any file named that way) or from
//! an HM3D-style semantic sidecar, cast through a BVH over its triangles, collided with a
//! rapier trimesh, and walked on a grid computed from the triangles.
//!
//! - [`read`]: the GLB into world-frame triangle primitives.
//! - [`semantics`]: `*.semantic.txt` sidecars and HM3D's raw names.
//! - [`model`]: instances, rooms, objects and the storey from those primitives.

mod model;
mod read;
pub mod semantics;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::colliders::StaticColliders;
use crate::geometry::SceneGeometry;
use crate::model::Scene;
use crate::navgrid::{AgentBody, NavGrid};
use crate::raycast::{MeshTriangle, RayCaster};

pub use read::MAX_COORDINATE_M;

/// Which axis of the file points up.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UpAxis {
    /// +Y up, −Z forward: glTF's own convention and ferret's.
    #[default]
    Y,
    /// +Z up, +Y forward (Habitat's stage setting `up: [0,0,1]`, `front: [0,1,0]`).
    Z,
}

/// Where a mesh scene's instance ids and categories come from.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub enum Semantics {
    /// Node extras (`instance_id`, `category`, `object`, `room`) or names `<category>_<id>`,
    /// `<room type>_<id>`; materials named as ferret's export names them give surface kinds.
    #[default]
    Nodes,
    /// An HM3D-style sidecar (path relative to the suite's folder) matched to the per-vertex
    /// colour (`COLOR_0`) of each triangle's first corner.
    Hm3d(PathBuf),
}

/// One mesh scene of a suite: `(glb: "house.glb")`, with options.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MeshSource {
    /// The `.glb` file (relative to the suite's folder).
    pub glb: PathBuf,
    /// Where instances and categories come from.
    #[serde(default)]
    pub semantics: Semantics,
    /// Floor height of the storey walked on (world Y, m); found from the mesh when absent.
    #[serde(default)]
    pub floor_y: Option<f32>,
    /// The file's up axis.
    #[serde(default)]
    pub up: UpAxis,
}

impl MeshSource {
    /// A source reading `glb` with the default options.
    pub fn new(glb: impl Into<PathBuf>) -> MeshSource {
        MeshSource {
            glb: glb.into(),
            semantics: Semantics::Nodes,
            floor_y: None,
            up: UpAxis::Y,
        }
    }
}

/// Why a mesh scene could not be read: the file and what is wrong with it, on one line.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct MeshError {
    /// The file at fault (the GLB or its sidecar).
    pub path: PathBuf,
    /// What is wrong, naming the node, primitive, vertex or line where it can.
    pub message: String,
}

impl MeshError {
    fn new(path: &Path, message: String) -> MeshError {
        MeshError {
            path: path.to_owned(),
            message,
        }
    }
}

/// A scene read from a mesh: its model and its triangles (world frame, m).
#[derive(Clone, Debug)]
pub struct MeshScene {
    /// Rooms, objects and the storey (no walls: the triangles are the building).
    pub scene: Scene,
    /// Every triangle with its instance and surface kind.
    pub triangles: Vec<MeshTriangle>,
    /// The file it was read from.
    pub source: PathBuf,
}

impl MeshScene {
    /// Compiles the scene for simulation: the triangle caster, one trimesh collider of what
    /// stands above the floor, and the navigability grid computed from the triangles.
    pub fn geometry(&self, body: AgentBody) -> Result<SceneGeometry, MeshError> {
        let floor_y = self.scene.storeys[0].floor_height;
        let rays = RayCaster::from_triangles(&self.triangles);
        let nav = NavGrid::build_from_mesh(&rays, &self.triangles, floor_y, body);
        // Floor faces (within 1 cm of the storey) carry the body; colliding with them would
        // stop every step.
        let colliders = StaticColliders::from_triangles(&self.triangles, floor_y + 0.01)
            .map_err(|e| MeshError::new(&self.source, format!("no collider for the body: {e}")))?;
        Ok(SceneGeometry {
            boxes: Vec::new(),
            rays,
            colliders: Some(colliders),
            nav,
            body,
        })
    }
}

/// The scene id of a mesh file: its name up to the first dot (`x.semantic.glb` → `x`), as
/// Habitat's `scene_id` names scenes.
pub fn scene_id_of(path: &Path) -> String {
    let name = path
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    name.split('.').next().unwrap_or_default().to_string()
}

/// Reads a mesh scene (`source.glb` and any sidecar resolved against `base_dir`).
pub fn load_mesh_scene(source: &MeshSource, base_dir: &Path) -> Result<MeshScene, MeshError> {
    let path = base_dir.join(&source.glb);
    let bytes =
        std::fs::read(&path).map_err(|e| MeshError::new(&path, format!("cannot read: {e}")))?;
    let primitives = read::read_glb(&bytes, &path, source.up)?;
    let table = match &source.semantics {
        Semantics::Nodes => None,
        Semantics::Hm3d(sidecar) => Some((
            base_dir.join(sidecar),
            semantics::read_sidecar(&base_dir.join(sidecar))?,
        )),
    };
    model::assemble(
        &path,
        &primitives,
        table.as_ref().map(|(p, t)| (p.as_path(), t)),
        source.floor_y,
    )
}

#[cfg(test)]
mod tests;
