//! A scene compiled for simulation: solid boxes, the ray caster, static colliders and the
//! navigability grid. Built once per scene and shared across episodes behind an `Arc`.

use crate::colliders::StaticColliders;
use crate::model::Scene;
use crate::navgrid::{AgentBody, NavGrid};
use crate::raycast::RayCaster;
use crate::solid::{CompileOptions, SolidBox, solid_boxes};

/// Everything the simulator needs of a scene's geometry.
pub struct SceneGeometry {
    /// The scene's solid boxes (world frame).
    pub boxes: Vec<SolidBox>,
    /// Ray casts for the cameras and line-of-sight tests.
    pub rays: RayCaster,
    /// rapier3d static colliders for the agent body; `None` when built for validation only.
    pub colliders: Option<StaticColliders>,
    /// Navigability of the ground storey for `body`.
    pub nav: NavGrid,
    /// The body the grid was eroded for.
    pub body: AgentBody,
}

impl SceneGeometry {
    /// Compiles a scene with colliders.
    pub fn build(scene: &Scene, options: CompileOptions, body: AgentBody) -> SceneGeometry {
        let mut g = SceneGeometry::build_for_validation(scene, options, body);
        g.colliders = Some(StaticColliders::new(&g.boxes));
        g
    }

    /// Compiles what validation needs: boxes, rays and the grid, no colliders.
    pub fn build_for_validation(
        scene: &Scene,
        options: CompileOptions,
        body: AgentBody,
    ) -> SceneGeometry {
        let boxes = solid_boxes(scene, options);
        let rays = RayCaster::new(&boxes).with_renderer(options.renderer);
        let floor_y = scene.storeys.first().map_or(0.0, |s| s.floor_height);
        let nav = NavGrid::build(&boxes, floor_y, body);
        SceneGeometry {
            boxes,
            rays,
            colliders: None,
            nav,
            body,
        }
    }
}
