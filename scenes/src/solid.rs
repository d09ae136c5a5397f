//! The scene as solid boxes: the one place the model turns into geometry.
//!
//! Ray casts, colliders, the navigability grid and the top-down picture all read these boxes.

use glam::{Vec2, Vec3};

use crate::furniture::standard_parts;
use crate::model::{Category, InstanceId, Obb, OpeningKind, RoomType, Scene, Wall};

/// Floor and ceiling slab thickness (m).
pub const SLAB_THICKNESS_M: f32 = 0.1;

/// What a box's surface is, for shading and for telling structure from objects.
#[allow(missing_docs)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Surface {
    Floor(RoomType),
    Ceiling,
    Wall,
    Window,
    Door,
    Object(Category),
}

/// One solid box of the scene in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolidBox {
    /// Oriented box (world frame, m).
    pub obb: Obb,
    /// Instance id of its surfaces.
    pub id: InstanceId,
    /// What it is.
    pub surface: Surface,
}

/// Choices made when turning a scene into geometry.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CompileOptions {
    /// Leave window holes open instead of filling them with opaque panes.
    pub transparent_windows: bool,
    /// How camera frames are cast (the same pixels either way).
    pub renderer: crate::raycast::Renderer,
}

/// Splits an axis-aligned polygon into rectangles `(min, max)` on the floor plane.
pub fn rectilinear_rectangles(polygon: &[Vec2]) -> Vec<(Vec2, Vec2)> {
    let mut zs: Vec<f32> = polygon.iter().map(|p| p.y).collect();
    zs.sort_by(f32::total_cmp);
    zs.dedup_by(|a, b| (*a - *b).abs() < 1e-5);
    let n = polygon.len();
    let mut out = Vec::new();
    let mut xs = Vec::new();
    for band in zs.windows(2) {
        let mid = 0.5 * (band[0] + band[1]);
        xs.clear();
        for i in 0..n {
            let (a, b) = (polygon[i], polygon[(i + 1) % n]);
            if (a.y > mid) != (b.y > mid) {
                xs.push(a.x + (mid - a.y) / (b.y - a.y) * (b.x - a.x));
            }
        }
        xs.sort_by(f32::total_cmp);
        for pair in xs.chunks_exact(2) {
            out.push((Vec2::new(pair[0], band[0]), Vec2::new(pair[1], band[1])));
        }
    }
    out
}

/// Yaw that turns the local +x axis onto the floor-plane direction `d` (rad).
pub fn yaw_of_x_axis(d: Vec2) -> f32 {
    (-d.y).atan2(d.x)
}

fn axis_box(min: Vec3, max: Vec3, id: InstanceId, surface: Surface) -> SolidBox {
    let obb = Obb {
        centre: (min + max) * 0.5,
        half_extents: (max - min) * 0.5,
        yaw: 0.0,
    };
    SolidBox { obb, id, surface }
}

/// Pushes the boxes of one wall: solid runs between openings, lintels, sills and fillings.
fn wall_boxes(wall: &Wall, floor_y: f32, options: CompileOptions, out: &mut Vec<SolidBox>) {
    let len = wall.length_m();
    if len < 1e-4 {
        return;
    }
    let dir = wall.direction();
    let yaw = yaw_of_x_axis(dir);
    let half_t = wall.thickness * 0.5;
    // A piece spans [a, b] along the wall and [y0, y1] above the floor, `inset` thinner per side.
    let mut piece = |a: f32, b: f32, y0: f32, y1: f32, inset: f32, surface: Surface| {
        if b - a < 1e-4 || y1 - y0 < 1e-4 {
            return;
        }
        let mid = wall.start + dir * (0.5 * (a + b));
        let obb = Obb {
            centre: Vec3::new(mid.x, floor_y + 0.5 * (y0 + y1), mid.y),
            half_extents: Vec3::new(0.5 * (b - a), 0.5 * (y1 - y0), half_t - inset),
            yaw,
        };
        out.push(SolidBox {
            obb,
            id: wall.id,
            surface,
        });
    };
    let mut openings = wall.openings.clone();
    openings.sort_by(|a, b| a.offset.total_cmp(&b.offset));
    // Runs reach half a thickness past both ends so perpendicular walls close their corners.
    let mut cursor = -half_t;
    for o in &openings {
        let (a, b) = (o.offset.max(0.0), (o.offset + o.width).min(len));
        piece(cursor, a, 0.0, wall.height, 0.0, Surface::Wall);
        piece(a, b, 0.0, o.sill, 0.0, Surface::Wall);
        piece(a, b, o.sill + o.height, wall.height, 0.0, Surface::Wall);
        match o.kind {
            OpeningKind::Doorway => {}
            OpeningKind::ClosedDoor => {
                piece(a, b, o.sill, o.sill + o.height, 0.3 * half_t, Surface::Door)
            }
            OpeningKind::Window if !options.transparent_windows => piece(
                a,
                b,
                o.sill,
                o.sill + o.height,
                0.6 * half_t,
                Surface::Window,
            ),
            OpeningKind::Window => {}
        }
        cursor = cursor.max(b);
    }
    piece(cursor, len + half_t, 0.0, wall.height, 0.0, Surface::Wall);
}

/// Every solid box of the scene: floor and ceiling slabs, wall pieces, object parts.
pub fn solid_boxes(scene: &Scene, options: CompileOptions) -> Vec<SolidBox> {
    let mut out = Vec::new();
    for room in &scene.rooms {
        let storey = scene.storeys[room.storey as usize];
        let (floor, ceiling) = (
            storey.floor_height,
            storey.floor_height + storey.ceiling_height,
        );
        for (lo, hi) in rectilinear_rectangles(&room.polygon) {
            out.push(axis_box(
                Vec3::new(lo.x, floor - SLAB_THICKNESS_M, lo.y),
                Vec3::new(hi.x, floor, hi.y),
                room.id,
                Surface::Floor(room.room_type),
            ));
            out.push(axis_box(
                Vec3::new(lo.x, ceiling, lo.y),
                Vec3::new(hi.x, ceiling + SLAB_THICKNESS_M, hi.y),
                room.id,
                Surface::Ceiling,
            ));
        }
    }
    for wall in &scene.walls {
        wall_boxes(
            wall,
            scene.storeys[wall.storey as usize].floor_height,
            options,
            &mut out,
        );
    }
    for object in &scene.objects {
        let standard;
        let parts = if object.parts.is_empty() {
            standard = standard_parts(object.category, object.bounds.half_extents);
            &standard
        } else {
            &object.parts
        };
        for part in parts {
            let obb = Obb {
                centre: object.bounds.local_to_world(part.centre),
                half_extents: part.half_extents,
                yaw: object.bounds.yaw,
            };
            out.push(SolidBox {
                obb,
                id: object.id,
                surface: Surface::Object(object.category),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Opening, Wall};

    #[test]
    fn l_shape_splits_into_rectangles_of_equal_area() {
        let l = [
            Vec2::new(0.0, 0.0),
            Vec2::new(4.0, 0.0),
            Vec2::new(4.0, 2.0),
            Vec2::new(2.0, 2.0),
            Vec2::new(2.0, 5.0),
            Vec2::new(0.0, 5.0),
        ];
        let rects = rectilinear_rectangles(&l);
        let area: f32 = rects.iter().map(|(a, b)| (b.x - a.x) * (b.y - a.y)).sum();
        assert!((area - 14.0).abs() < 1e-4, "{rects:?}");
    }

    #[test]
    fn door_leaves_a_passable_hole_with_a_lintel() {
        let wall = Wall {
            id: InstanceId(9),
            storey: 0,
            start: Vec2::new(0.0, 0.0),
            end: Vec2::new(4.0, 0.0),
            thickness: 0.1,
            height: 2.5,
            openings: vec![Opening {
                kind: OpeningKind::Doorway,
                offset: 1.0,
                width: 1.0,
                sill: 0.0,
                height: 2.1,
            }],
        };
        let mut out = Vec::new();
        wall_boxes(&wall, 0.0, CompileOptions::default(), &mut out);
        assert_eq!(out.len(), 3, "left run, lintel, right run: {out:?}");
        let through_door = Vec3::new(1.5, 1.0, 0.0);
        assert!(
            out.iter()
                .all(|b| b.obb.distance_to_point(through_door) > 0.0)
        );
        let lintel = Vec3::new(1.5, 2.3, 0.0);
        assert!(out.iter().any(|b| b.obb.distance_to_point(lintel) == 0.0));
    }
}
