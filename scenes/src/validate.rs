//! Rules a scene must keep: the model's own (ids, storeys, shapes) and, for houses, that an
//! agent can reach every room and see every goal object from a reachable view point.

use std::collections::{HashMap, HashSet};

use crate::geometry::SceneGeometry;
use glam::Vec2;

use crate::model::{Frame, InstanceId, Obb, ObjectInstance, Scene, polygon_area};
use crate::solid::{CompileOptions, Surface, rectilinear_rectangles, solid_boxes};
use crate::viewpoints::{ViewPointSettings, view_points};

/// A broken rule of the scene model, naming the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct SceneProblem {
    /// Path of the offending field, e.g. `walls[3].openings[0].width`.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

fn problem(field: impl Into<String>, message: impl Into<String>) -> SceneProblem {
    SceneProblem {
        field: field.into(),
        message: message.into(),
    }
}

/// Checks every number of the model: finite, inside the scene limits (`limits`), sizes positive
/// — before anything is sized from them (the navigability grid, view-point lattices, images).
pub fn check_numbers(scene: &Scene) -> Result<(), SceneProblem> {
    use crate::limits::{MAX_OBJECT_HALF_M, MAX_SCENE_COORD_M};
    let coord = |field: String, x: f32| {
        if !x.is_finite() {
            return Err(problem(field, format!("{x} is not a finite number")));
        }
        if x.abs() > MAX_SCENE_COORD_M {
            return Err(problem(
                field,
                format!(
                    "{x} m is outside ±{MAX_SCENE_COORD_M} m (scenes are in metres: a scene in millimetres reads 1000× too large)"
                ),
            ));
        }
        Ok(())
    };
    let size = |field: String, x: f32, max: f32| {
        if !x.is_finite() || x <= 0.0 || x > max {
            return Err(problem(
                field,
                format!("{x} m is out of range: must be above 0 and at most {max} m"),
            ));
        }
        Ok(())
    };
    for (i, s) in scene.storeys.iter().enumerate() {
        coord(format!("storeys[{i}].floor_height"), s.floor_height)?;
        size(
            format!("storeys[{i}].ceiling_height"),
            s.ceiling_height,
            100.0,
        )?;
    }
    for (i, r) in scene.rooms.iter().enumerate() {
        for (k, p) in r.polygon.iter().enumerate() {
            coord(format!("rooms[{i}].polygon[{k}].x"), p.x)?;
            coord(format!("rooms[{i}].polygon[{k}].y"), p.y)?;
        }
    }
    for (i, w) in scene.walls.iter().enumerate() {
        for (end, p) in [("start", w.start), ("end", w.end)] {
            coord(format!("walls[{i}].{end}.x"), p.x)?;
            coord(format!("walls[{i}].{end}.y"), p.y)?;
        }
        size(format!("walls[{i}].height"), w.height, 100.0)?;
        size(format!("walls[{i}].thickness"), w.thickness, 10.0)?;
        for (k, o) in w.openings.iter().enumerate() {
            let f = format!("walls[{i}].openings[{k}]");
            for (name, x) in [
                ("offset", o.offset),
                ("width", o.width),
                ("sill", o.sill),
                ("height", o.height),
            ] {
                coord(format!("{f}.{name}"), x)?;
            }
        }
    }
    for (i, o) in scene.objects.iter().enumerate() {
        let f = format!("objects[{i}].bounds");
        for (k, x) in o.bounds.centre.to_array().into_iter().enumerate() {
            coord(format!("{f}.centre[{k}]"), x)?;
        }
        for (k, x) in o.bounds.half_extents.to_array().into_iter().enumerate() {
            size(format!("{f}.half_extents[{k}]"), x, MAX_OBJECT_HALF_M)?;
        }
        if !o.bounds.yaw.is_finite() {
            return Err(problem(
                format!("{f}.yaw"),
                format!("{} is not a finite number", o.bounds.yaw),
            ));
        }
        for (j, p) in o.parts.iter().enumerate() {
            let f = format!("objects[{i}].parts[{j}]");
            for (k, x) in p.centre.to_array().into_iter().enumerate() {
                coord(format!("{f}.centre[{k}]"), x)?;
            }
            for (k, x) in p.half_extents.to_array().into_iter().enumerate() {
                size(format!("{f}.half_extents[{k}]"), x, MAX_OBJECT_HALF_M)?;
            }
        }
    }
    Ok(())
}

/// Checks the model's rules: its numbers ([`check_numbers`]), frame, storeys, polygons, walls,
/// openings, unique ids.
pub fn check_model(scene: &Scene) -> Result<(), SceneProblem> {
    check_numbers(scene)?;
    if scene.frame != Frame::default() {
        return Err(problem(
            "frame",
            "only Y-up, −Z-forward metres is supported; convert on import",
        ));
    }
    if scene.storeys.is_empty() {
        return Err(problem("storeys", "a scene needs at least one storey"));
    }
    for (i, s) in scene.storeys.iter().enumerate() {
        if !(s.ceiling_height > 0.0) || !s.floor_height.is_finite() {
            return Err(problem(
                format!("storeys[{i}]"),
                "ceiling_height must be > 0 and floor_height finite",
            ));
        }
    }
    let storeys = scene.storeys.len() as u32;
    let mut ids = HashSet::new();
    let mut claim = |id: InstanceId, field: String| {
        if id == InstanceId::NONE {
            return Err(problem(field, "id 0 is reserved for \"no surface\""));
        }
        if !ids.insert(id) {
            return Err(problem(field, format!("id {} is used twice", id.0)));
        }
        Ok(())
    };
    for (i, r) in scene.rooms.iter().enumerate() {
        let f = format!("rooms[{i}]");
        claim(r.id, format!("{f}.id"))?;
        if r.storey >= storeys {
            return Err(problem(
                format!("{f}.storey"),
                format!("storey {} does not exist", r.storey),
            ));
        }
        if r.polygon.len() < 4 {
            return Err(problem(format!("{f}.polygon"), "needs at least 4 corners"));
        }
        let n = r.polygon.len();
        for k in 0..n {
            let d = r.polygon[(k + 1) % n] - r.polygon[k];
            if d.x.abs() > 1e-4 && d.y.abs() > 1e-4 {
                return Err(problem(
                    format!("{f}.polygon[{k}]"),
                    "edges must be axis-aligned",
                ));
            }
        }
        if polygon_area(&r.polygon) < 1e-3 {
            return Err(problem(format!("{f}.polygon"), "has no area"));
        }
    }
    for (i, w) in scene.walls.iter().enumerate() {
        let f = format!("walls[{i}]");
        claim(w.id, format!("{f}.id"))?;
        if w.storey >= storeys {
            return Err(problem(
                format!("{f}.storey"),
                format!("storey {} does not exist", w.storey),
            ));
        }
        if !(w.height > 0.0 && w.thickness > 0.0) {
            return Err(problem(f, "height and thickness must be > 0"));
        }
        let len = w.length_m();
        for (k, o) in w.openings.iter().enumerate() {
            let of = format!("{f}.openings[{k}]");
            if o.offset < -1e-3 || o.width <= 0.0 || o.offset + o.width > len + 1e-3 {
                return Err(problem(
                    format!("{of}.width"),
                    format!("does not fit in the {len:.2} m wall"),
                ));
            }
            if o.sill < 0.0 || o.height <= 0.0 || o.sill + o.height > w.height + 1e-3 {
                return Err(problem(
                    format!("{of}.height"),
                    "must lie between the floor and the wall's top",
                ));
            }
        }
    }
    for (i, o) in scene.objects.iter().enumerate() {
        let f = format!("objects[{i}]");
        claim(o.id, format!("{f}.id"))?;
        if !o.bounds.half_extents.cmpgt(glam::Vec3::ZERO).all() || !o.bounds.centre.is_finite() {
            return Err(problem(
                format!("{f}.bounds"),
                "half_extents must be > 0 and centre finite",
            ));
        }
        if let Some(room) = o.room
            && scene.room(room).is_none()
        {
            return Err(problem(
                format!("{f}.room"),
                format!("room {} does not exist", room.0),
            ));
        }
        for (k, p) in o.parts.iter().enumerate() {
            if !p.half_extents.cmpgt(glam::Vec3::ZERO).all() {
                return Err(problem(
                    format!("{f}.parts[{k}].half_extents"),
                    "must be > 0",
                ));
            }
        }
    }
    Ok(())
}

/// Shares of an object's solid volume inside another solid below this are touching, not
/// overlapping (our choice: 1 % absorbs rounding in imported boxes and furniture standing
/// flush against a wall).
pub const OVERLAP_TOLERANCE: f32 = 0.01;

/// Two objects' solids inside each other, or an object's solid inside a wall: legal geometry
/// (rays and the navigability grid take the union), but in a hand-written or imported scene
/// usually a mistake. `scenes validate` prints these as warnings.
pub fn placement_warnings(scene: &Scene) -> Vec<SceneProblem> {
    let object_index: HashMap<InstanceId, usize> = scene
        .objects
        .iter()
        .enumerate()
        .map(|(k, o)| (o.id, k))
        .collect();
    let wall_index: HashMap<InstanceId, usize> = scene
        .walls
        .iter()
        .enumerate()
        .map(|(k, w)| (w.id, k))
        .collect();
    let mut object_parts: Vec<Vec<Obb>> = vec![Vec::new(); scene.objects.len()];
    let mut wall_parts: Vec<Vec<Obb>> = vec![Vec::new(); scene.walls.len()];
    for s in solid_boxes(scene, CompileOptions::default()) {
        let (parts, index) = match s.surface {
            Surface::Object(_) => (&mut object_parts, &object_index),
            Surface::Wall | Surface::Door | Surface::Window => (&mut wall_parts, &wall_index),
            Surface::Floor(_) | Surface::Ceiling => continue,
        };
        if let Some(&k) = index.get(&s.id) {
            parts[k].push(s.obb);
        }
    }
    let volume = |parts: &[Obb]| {
        parts
            .iter()
            .map(|p| 8.0 * p.half_extents.x * p.half_extents.y * p.half_extents.z)
            .sum::<f32>()
    };
    let shared = |a: &[Obb], b: &[Obb]| {
        a.iter()
            .flat_map(|p| b.iter().map(move |q| intersection_volume_m3(p, q)))
            .sum::<f32>()
    };
    let volumes: Vec<f32> = object_parts.iter().map(|p| volume(p)).collect();
    let mut out = Vec::new();
    for (i, a) in scene.objects.iter().enumerate() {
        for (j, b) in scene.objects.iter().enumerate().skip(i + 1) {
            let share = shared(&object_parts[i], &object_parts[j])
                / volumes[i].min(volumes[j]).max(f32::MIN_POSITIVE);
            if share > OVERLAP_TOLERANCE {
                out.push(problem(
                    format!("objects[{i}]"),
                    format!(
                        "{} and objects[{j}] ({}) are inside each other: {:.0} % of the smaller one's solid volume",
                        a.name(),
                        b.name(),
                        100.0 * share.min(1.0)
                    ),
                ));
            }
        }
        for (k, pieces) in wall_parts.iter().enumerate() {
            let share = shared(&object_parts[i], pieces) / volumes[i].max(f32::MIN_POSITIVE);
            if share > OVERLAP_TOLERANCE {
                out.push(problem(
                    format!("objects[{i}]"),
                    format!(
                        "{:.0} % of {}'s solid volume is inside walls[{k}]",
                        100.0 * share.min(1.0),
                        a.name()
                    ),
                ));
            }
        }
    }
    out
}

/// The volume two Y-aligned, yaw-rotated boxes share (m³): their Y overlap times the area of
/// their footprints' intersection (one convex quad clipped by the other).
pub fn intersection_volume_m3(a: &Obb, b: &Obb) -> f32 {
    let ((a_lo, a_hi), (b_lo, b_hi)) = (a.y_range(), b.y_range());
    let height = a_hi.min(b_hi) - a_lo.max(b_lo);
    let ((a0, a1), (b0, b1)) = (a.aabb(), b.aabb());
    if height <= 0.0 || a0.x >= b1.x || b0.x >= a1.x || a0.z >= b1.z || b0.z >= a1.z {
        return 0.0;
    }
    height * convex_intersection_area(&a.footprint(), &b.footprint())
}

/// Area of the intersection of two convex quads (m²), by Sutherland–Hodgman clipping.
fn convex_intersection_area(subject: &[Vec2; 4], clip: &[Vec2; 4]) -> f32 {
    let orientation = signed_area(clip).signum();
    let mut poly: Vec<Vec2> = subject.to_vec();
    let mut next = Vec::with_capacity(8);
    for e in 0..4 {
        let (p, q) = (clip[e], clip[(e + 1) % 4]);
        let inside = |x: Vec2| orientation * (q - p).perp_dot(x - p) >= 0.0;
        next.clear();
        for k in 0..poly.len() {
            let (s, t) = (poly[k], poly[(k + 1) % poly.len()]);
            let (s_in, t_in) = (inside(s), inside(t));
            if s_in {
                next.push(s);
            }
            if s_in != t_in {
                let (ds, dt) = ((q - p).perp_dot(s - p), (q - p).perp_dot(t - p));
                next.push(s + (t - s) * (ds / (ds - dt)));
            }
        }
        std::mem::swap(&mut poly, &mut next);
        if poly.len() < 3 {
            return 0.0;
        }
    }
    signed_area(&poly).abs()
}

/// Signed area of a polygon (m²; positive counter-clockwise in (x, z)).
fn signed_area(poly: &[Vec2]) -> f32 {
    let n = poly.len();
    0.5 * (0..n)
        .map(|k| poly[k].perp_dot(poly[(k + 1) % n]))
        .sum::<f32>()
}

/// Why a generated house was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValidationFailure {
    /// The floor plan or its doors could not be built.
    #[error("floor plan could not be built or connected")]
    FloorPlan,
    /// The house has no instance of any goal category.
    #[error("no goal-category object")]
    NoGoal,
    /// An imported house has goal objects, but no reachable view point sees any of them.
    #[error("none of its {goals} goal-category objects is seen from a reachable view point")]
    NoReachableGoal {
        /// Goal-category objects in the house.
        goals: usize,
    },
    /// A room has under 1 m² navigable in the largest component.
    #[error("room {room} ({room_type}) has {area_m2:.2} m² reachable, needs 1 m²")]
    RoomUnreachable {
        /// Room id.
        room: u32,
        /// Room type name.
        room_type: &'static str,
        /// Reachable navigable area (m²).
        area_m2: f32,
    },
    /// A goal-category object has no view point in the largest component.
    #[error("{object} has no reachable view point")]
    GoalUnreachable {
        /// Object name, e.g. `chair_31`.
        object: String,
    },
}

/// Minimum reachable navigable area per room (m²), docs/SCENES.md §1.1 step 4.
pub const MIN_ROOM_REACHABLE_M2: f32 = 1.0;

/// Checks a house: rooms reachable, every goal object seen from a reachable view point.
pub fn validate_house(scene: &Scene, geometry: &SceneGeometry) -> Result<(), ValidationFailure> {
    let goals: Vec<_> = scene
        .objects
        .iter()
        .filter(|o| o.category.goal_id().is_some())
        .collect();
    if goals.is_empty() {
        return Err(ValidationFailure::NoGoal);
    }
    if let Some(room) = unreachable_rooms(scene, geometry).next() {
        return Err(room);
    }
    for o in goals {
        if !goal_reachable(o, geometry) {
            return Err(ValidationFailure::GoalUnreachable { object: o.name() });
        }
    }
    Ok(())
}

/// The rooms with under [`MIN_ROOM_REACHABLE_M2`] on the start component, in scene order.
fn unreachable_rooms<'a>(
    scene: &'a Scene,
    geometry: &SceneGeometry,
) -> impl Iterator<Item = ValidationFailure> + 'a {
    let areas = reachable_room_areas(scene, geometry);
    scene
        .rooms
        .iter()
        .zip(areas)
        .filter(|&(_, area)| area < MIN_ROOM_REACHABLE_M2)
        .map(|(room, area)| ValidationFailure::RoomUnreachable {
            room: room.id.0,
            room_type: room.room_type.name(),
            area_m2: area,
        })
}

/// Per room (in scene order), its navigable area on the start component (m²).
fn reachable_room_areas(scene: &Scene, geometry: &SceneGeometry) -> Vec<f32> {
    let nav = &geometry.nav;
    let cell_area = nav.cell_m * nav.cell_m;
    let mut reachable = vec![0.0_f32; scene.rooms.len()];
    for (k, room) in scene.rooms.iter().enumerate() {
        for (lo, hi) in rectilinear_rectangles(&room.polygon) {
            // Cells whose centres fall in [lo, hi).
            let first = |v: f32, o: f32| ((v - o) / nav.cell_m - 0.5).ceil().max(0.0) as usize;
            let (i0, j0) = (first(lo.x, nav.origin.x), first(lo.y, nav.origin.y));
            let (i1, j1) = (
                first(hi.x, nav.origin.x).min(nav.width),
                first(hi.y, nav.origin.y).min(nav.depth),
            );
            for j in j0..j1 {
                for i in i0..i1 {
                    if nav.component[nav.index(i, j)] == 1 {
                        reachable[k] += cell_area;
                    }
                }
            }
        }
    }
    reachable
}

/// Whether an object is seen from a view point on the start component (component 1).
fn goal_reachable(object: &ObjectInstance, geometry: &SceneGeometry) -> bool {
    let settings = ViewPointSettings::default();
    !view_points(
        object,
        &geometry.nav,
        &geometry.rays,
        &settings,
        Some(1),
        true,
    )
    .is_empty()
}

/// What validation finds in an imported house, which is used as it is rather than
/// regenerated: it is unusable only without a reachable goal; the rest are warnings.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportFindings {
    /// Rooms with less than [`MIN_ROOM_REACHABLE_M2`] reachable, as warning lines.
    pub unreachable_rooms: Vec<String>,
    /// Goal objects no reachable view point sees (names, e.g. `plant_31`).
    pub unreachable_goals: Vec<String>,
    /// Goal objects a reachable view point sees.
    pub reachable_goals: usize,
}

/// Checks an imported house as [`validate_house`] checks a generated one, but collects every
/// finding; `Err` when no goal object is reachable (the house cannot give an episode).
pub fn check_imported_house(
    scene: &Scene,
    geometry: &SceneGeometry,
) -> Result<ImportFindings, ValidationFailure> {
    let mut findings = ImportFindings {
        unreachable_rooms: unreachable_rooms(scene, geometry)
            .map(|f| f.to_string())
            .collect(),
        ..Default::default()
    };
    for o in scene
        .objects
        .iter()
        .filter(|o| o.category.goal_id().is_some())
    {
        if goal_reachable(o, geometry) {
            findings.reachable_goals += 1;
        } else {
            findings.unreachable_goals.push(o.name());
        }
    }
    if findings.reachable_goals == 0 {
        return Err(match findings.unreachable_goals.len() {
            0 => ValidationFailure::NoGoal,
            goals => ValidationFailure::NoReachableGoal { goals },
        });
    }
    Ok(findings)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn obb(centre: Vec3, half: Vec3, yaw_deg: f32) -> Obb {
        Obb {
            centre,
            half_extents: half,
            yaw: yaw_deg.to_radians(),
        }
    }

    #[test]
    fn shared_volume_is_exact_for_boxes_and_zero_for_boxes_apart() {
        let h = Vec3::splat(0.5);
        let a = obb(Vec3::ZERO, h, 0.0);
        let shifted = obb(Vec3::new(0.8, 0.0, 0.0), h, 0.0);
        assert!((intersection_volume_m3(&a, &shifted) - 0.2).abs() < 1e-5);
        assert_eq!(
            intersection_volume_m3(&a, &obb(Vec3::new(1.01, 0.0, 0.0), h, 0.0)),
            0.0
        );
        // Resting on top: touching in Y only.
        assert_eq!(
            intersection_volume_m3(&a, &obb(Vec3::new(0.0, 1.0, 0.0), h, 0.0)),
            0.0
        );
        // A diamond beside a square: apart although their bounding squares overlap.
        let diamond = obb(Vec3::new(1.15, 0.0, 1.15), h, 45.0);
        assert_eq!(intersection_volume_m3(&a, &diamond), 0.0);
        // The same square turned 45° about the same centre: an octagon of area 2(√2 − 1).
        let turned = obb(Vec3::ZERO, h, 45.0);
        let octagon = 2.0 * (2.0_f32.sqrt() - 1.0);
        assert!((intersection_volume_m3(&a, &turned) - octagon).abs() < 1e-4);
        assert!((intersection_volume_m3(&turned, &a) - octagon).abs() < 1e-4);
        let small = obb(Vec3::new(0.1, 0.0, 0.0), Vec3::splat(0.2), 30.0);
        assert!((intersection_volume_m3(&a, &small) - 0.064).abs() < 1e-5);
    }
}
