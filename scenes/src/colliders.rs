//! rapier3d static colliders for the agent body: one fixed cuboid per solid box, or one fixed
//! triangle mesh for a scene read from a mesh file.

use glam::Vec3;
use rapier3d::parry::query::ShapeCastOptions;
use rapier3d::prelude::*;

use crate::raycast::MeshTriangle;
use crate::solid::{SolidBox, Surface};

/// The scene's static colliders and the broad phase that answers queries against them.
pub struct StaticColliders {
    world: PhysicsWorld,
}

impl StaticColliders {
    /// One fixed collider per box; floor slabs are left out (the body stands on them).
    pub fn new(boxes: &[SolidBox]) -> StaticColliders {
        let mut world = PhysicsWorld::default();
        for b in boxes
            .iter()
            .filter(|b| !matches!(b.surface, Surface::Floor(_)))
        {
            let h = b.obb.half_extents;
            let pose = Pose::from_parts(b.obb.centre, Rot3::from_rotation_y(b.obb.yaw));
            let collider = ColliderBuilder::cuboid(h.x, h.y, h.z)
                .position(pose)
                .user_data(b.id.0 as u128);
            world.insert_collider(collider, None);
        }
        // One collision pass brings the broad-phase tree up to date for queries.
        world.detect_collisions(&(), &());
        StaticColliders { world }
    }

    /// One fixed trimesh collider of the triangles that reach above `below_m` (world Y, m):
    /// the floor and what lies on it lower than a step are left out, as floor slabs are.
    /// An error when rapier rejects the mesh.
    pub fn from_triangles(
        triangles: &[MeshTriangle],
        below_m: f32,
    ) -> Result<StaticColliders, String> {
        let mut vertices = Vec::new();
        let mut indices = Vec::new();
        for t in triangles
            .iter()
            .filter(|t| t.corners.iter().any(|p| p.y > below_m))
        {
            let base = vertices.len() as u32;
            vertices.extend_from_slice(&t.corners);
            indices.push([base, base + 1, base + 2]);
        }
        let mut world = PhysicsWorld::default();
        if !indices.is_empty() {
            let collider =
                ColliderBuilder::trimesh(vertices, indices).map_err(|e| e.to_string())?;
            world.insert_collider(collider, None);
        }
        world.detect_collisions(&(), &());
        Ok(StaticColliders { world })
    }

    /// Number of colliders.
    pub fn len(&self) -> usize {
        self.world.colliders.len()
    }

    /// Whether there are no colliders.
    pub fn is_empty(&self) -> bool {
        self.world.colliders.is_empty()
    }

    /// How far an upright cylinder body (base at `base`, radius and height in m) can move
    /// along the floor-plane vector `motion` before touching a collider: a fraction in [0, 1].
    /// The cylinder starts `step_m` above the base: lower things are stepped over, as on the
    /// navigability grid.
    pub fn sweep_cylinder(
        &self,
        base: Vec3,
        radius_m: f32,
        height_m: f32,
        step_m: f32,
        motion: Vec3,
    ) -> f32 {
        let half = 0.5 * (height_m - step_m);
        let shape = Cylinder::new(half, radius_m);
        let pose = Pose::from_translation(base + Vec3::Y * (step_m + half));
        let options = ShapeCastOptions {
            max_time_of_impact: 1.0,
            stop_at_penetration: true,
            ..Default::default()
        };
        let query = self.world.query_pipeline();
        query
            .cast_shape(&pose, motion, &shape, options)
            .map_or(1.0, |(_, hit)| hit.time_of_impact)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{InstanceId, Obb};

    #[test]
    fn body_stops_at_a_wall() {
        let wall = SolidBox {
            obb: Obb {
                centre: Vec3::new(0.0, 1.0, -1.0),
                half_extents: Vec3::new(2.0, 1.0, 0.05),
                yaw: 0.0,
            },
            id: InstanceId(4),
            surface: Surface::Wall,
        };
        let c = StaticColliders::new(&[wall]);
        assert_eq!(c.len(), 1);
        // Body front starts 0.77 m from the wall face (1 − 0.05 − 0.18): a 1 m move is cut at 0.77.
        let t = c.sweep_cylinder(Vec3::ZERO, 0.18, 0.88, 0.2, Vec3::new(0.0, 0.0, -1.0));
        assert!((t - 0.77).abs() < 1e-3, "{t}");
        assert_eq!(
            c.sweep_cylinder(Vec3::ZERO, 0.18, 0.88, 0.2, Vec3::new(0.0, 0.0, 0.5)),
            1.0
        );
    }
}
