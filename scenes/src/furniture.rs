//! Standard multi-box shapes per category, so furniture looks like itself to a depth camera.
//!
//! Object frame: origin at the bounds centre, x across (width), y up, z depth with the front
//! (the side a person approaches) at +z and the back, against a wall, at −z.

use glam::Vec3;

use crate::model::{Category, Part};

/// A box from its local min and max corners (object frame, m).
fn span(min: Vec3, max: Vec3) -> Part {
    Part {
        centre: (min + max) * 0.5,
        half_extents: (max - min) * 0.5,
    }
}

/// Four legs of side `leg` under a top at height `top` (object frame, m), inset 0.02 m.
fn legs(h: Vec3, leg: f32, top: f32, out: &mut Vec<Part>) {
    let (x, z) = (h.x - 0.02 - leg, h.z - 0.02 - leg);
    for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
        let c = Vec3::new(sx * x, 0.0, sz * z);
        out.push(span(
            Vec3::new(c.x - leg, -h.y, c.z - leg),
            Vec3::new(c.x + leg, top, c.z + leg),
        ));
    }
}

/// The boxes of a standard object of `category` with bounds half extents `h` (m).
///
/// Every part lies inside the bounds. Chairs wider than 0.8 m are armchairs.
pub fn standard_parts(category: Category, h: Vec3) -> Vec<Part> {
    let (w, ht, d) = (2.0 * h.x, 2.0 * h.y, 2.0 * h.z);
    let y = |f: f32| -h.y + f * ht; // height fraction → object-frame y
    let mut p = Vec::with_capacity(8);
    match category {
        Category::Table => {
            let t = (0.1 * ht).min(0.04);
            p.push(span(Vec3::new(-h.x, h.y - t, -h.z), h));
            legs(h, (w.min(d) / 12.0).clamp(0.02, 0.04), h.y - t, &mut p);
        }
        Category::Chair if w < 0.8 => {
            let seat = y(0.5);
            let back = (0.12 * d).max(0.04);
            p.push(span(
                Vec3::new(-h.x, seat - 0.05, -h.z),
                Vec3::new(h.x, seat, h.z),
            ));
            p.push(span(
                Vec3::new(-h.x, seat, -h.z),
                Vec3::new(h.x, h.y, -h.z + back),
            ));
            legs(h, 0.02, seat - 0.05, &mut p);
        }
        Category::Chair | Category::Sofa => {
            let seat = y(0.48);
            let arm = (0.18 * w.min(d)).min(0.2);
            let back = 0.25 * d;
            p.push(span(
                Vec3::new(-h.x, y(0.1), -h.z),
                Vec3::new(h.x, seat, h.z),
            ));
            p.push(span(
                Vec3::new(-h.x, seat, -h.z),
                Vec3::new(h.x, h.y, -h.z + back),
            ));
            p.push(span(
                Vec3::new(-h.x, seat, -h.z),
                Vec3::new(-h.x + arm, y(0.7), h.z),
            ));
            p.push(span(
                Vec3::new(h.x - arm, seat, -h.z),
                Vec3::new(h.x, y(0.7), h.z),
            ));
            legs(h, 0.03, y(0.1), &mut p);
        }
        Category::Bed => {
            let head = 0.08_f32.min(0.1 * d);
            p.push(span(
                Vec3::new(-h.x, y(0.1), -h.z + head),
                Vec3::new(h.x, y(0.33), h.z),
            ));
            p.push(span(
                Vec3::new(-h.x + 0.03, y(0.33), -h.z + head),
                Vec3::new(h.x - 0.03, y(0.6), h.z - 0.03),
            ));
            p.push(span(
                Vec3::new(-h.x, -h.y, -h.z),
                Vec3::new(h.x, h.y, -h.z + head),
            ));
            legs(h, 0.04, y(0.1), &mut p);
        }
        Category::Toilet => {
            let tank = 0.25 * d;
            p.push(span(
                Vec3::new(-h.x, y(0.42), -h.z),
                Vec3::new(h.x, h.y, -h.z + tank),
            ));
            p.push(span(
                Vec3::new(-0.7 * h.x, -h.y, -h.z),
                Vec3::new(0.7 * h.x, y(0.42), h.z),
            ));
        }
        Category::TvMonitor if d > 0.12 => {
            let screen = 0.03;
            p.push(span(
                Vec3::new(-h.x, y(0.1), -screen),
                Vec3::new(h.x, h.y, screen),
            ));
            p.push(span(
                Vec3::new(-0.06, -h.y, -0.02),
                Vec3::new(0.06, y(0.1), 0.02),
            ));
            p.push(span(
                Vec3::new(-0.3 * h.x, -h.y, -h.z),
                Vec3::new(0.3 * h.x, y(0.03), h.z),
            ));
        }
        Category::Plant => {
            let pot = 0.6 * h.x.min(h.z);
            p.push(span(
                Vec3::new(-pot, -h.y, -pot),
                Vec3::new(pot, y(0.35), pot),
            ));
            p.push(span(
                Vec3::new(-h.x, y(0.35), -h.z),
                Vec3::new(h.x, h.y, h.z),
            ));
        }
        Category::Sink | Category::Counter => {
            let top = 0.04_f32.min(0.1 * ht);
            p.push(span(Vec3::new(-h.x, h.y - top, -h.z), h));
            p.push(span(
                Vec3::new(-h.x, y(0.1), -h.z),
                Vec3::new(h.x, h.y - top, h.z - 0.03),
            ));
            p.push(span(
                Vec3::new(-h.x, -h.y, -h.z),
                Vec3::new(h.x, y(0.1), h.z - 0.08),
            ));
        }
        Category::Bathtub => {
            let t = 0.08;
            p.push(span(
                Vec3::new(-h.x, -h.y, -h.z),
                Vec3::new(h.x, y(0.15), h.z),
            ));
            p.push(span(
                Vec3::new(-h.x, y(0.15), -h.z),
                Vec3::new(h.x, h.y, -h.z + t),
            ));
            p.push(span(
                Vec3::new(-h.x, y(0.15), h.z - t),
                Vec3::new(h.x, h.y, h.z),
            ));
            p.push(span(
                Vec3::new(-h.x, y(0.15), -h.z + t),
                Vec3::new(-h.x + t, h.y, h.z - t),
            ));
            p.push(span(
                Vec3::new(h.x - t, y(0.15), -h.z + t),
                Vec3::new(h.x, h.y, h.z - t),
            ));
        }
        Category::Shower => {
            // A closed cabin on a tray: glass counts as solid to depth (docs/SCENES.md §2.4).
            p.push(span(
                Vec3::new(-h.x, -h.y, -h.z),
                Vec3::new(h.x, y(0.05), h.z),
            ));
            p.push(span(
                Vec3::new(-h.x + 0.02, y(0.05), -h.z + 0.02),
                Vec3::new(h.x - 0.02, h.y, h.z - 0.02),
            ));
        }
        Category::Fireplace => {
            let pillar = 0.22 * w;
            p.push(span(
                Vec3::new(-h.x, -h.y, -h.z),
                Vec3::new(h.x, y(0.08), h.z),
            ));
            p.push(span(
                Vec3::new(-h.x, y(0.08), -h.z),
                Vec3::new(-h.x + pillar, y(0.75), h.z - 0.05),
            ));
            p.push(span(
                Vec3::new(h.x - pillar, y(0.08), -h.z),
                Vec3::new(h.x, y(0.75), h.z - 0.05),
            ));
            p.push(span(
                Vec3::new(-h.x + pillar, y(0.08), -h.z),
                Vec3::new(h.x - pillar, y(0.75), -h.z + 0.4 * d),
            ));
            p.push(span(Vec3::new(-h.x, y(0.75), -h.z), h));
        }
        Category::ChestOfDrawers | Category::Cabinet => {
            p.push(span(
                Vec3::new(-h.x + 0.03, -h.y, -h.z),
                Vec3::new(h.x - 0.03, y(0.08), h.z - 0.04),
            ));
            p.push(span(Vec3::new(-h.x, y(0.08), -h.z), h));
        }
        Category::Oven => {
            p.push(span(
                Vec3::new(-h.x, -h.y, -h.z),
                Vec3::new(h.x, h.y, h.z - 0.03),
            ));
            p.push(span(
                Vec3::new(-0.8 * h.x, y(0.8), h.z - 0.03),
                Vec3::new(0.8 * h.x, y(0.84), h.z),
            ));
        }
        Category::TvStand => {
            let t = 0.04;
            p.push(span(Vec3::new(-h.x, h.y - t, -h.z), h));
            p.push(span(
                Vec3::new(-h.x, y(0.12), -h.z),
                Vec3::new(h.x, y(0.12) + t, h.z),
            ));
            p.push(span(
                Vec3::new(-h.x, -h.y, -h.z),
                Vec3::new(-h.x + t, h.y - t, h.z),
            ));
            p.push(span(
                Vec3::new(h.x - t, -h.y, -h.z),
                Vec3::new(h.x, h.y - t, h.z),
            ));
        }
        Category::TvMonitor
        | Category::Refrigerator
        | Category::Microwave
        | Category::Washer
        | Category::Towel
        | Category::Picture
        | Category::Mirror
        | Category::Book
        | Category::Vase
        | Category::Box
        | Category::Lamp
        | Category::Other
        | Category::Shelf => p.push(span(-h, h)),
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_stay_inside_bounds_and_tables_have_legs() {
        let sizes = [
            Vec3::new(0.3, 0.44, 0.25),
            Vec3::new(1.2, 0.46, 0.47),
            Vec3::new(0.7, 0.45, 1.1),
        ];
        for c in Category::ALL {
            for h in sizes {
                for part in standard_parts(c, h) {
                    let lo = part.centre - part.half_extents;
                    let hi = part.centre + part.half_extents;
                    assert!(
                        lo.cmpge(-h - 1e-4).all() && hi.cmple(h + 1e-4).all(),
                        "{c:?} {part:?}"
                    );
                    assert!(part.half_extents.cmpgt(Vec3::ZERO).all(), "{c:?} {part:?}");
                }
            }
        }
        let table = standard_parts(Category::Table, Vec3::new(0.7, 0.38, 0.45));
        assert_eq!(table.len(), 5);
        // Under a table top there is free space between the legs.
        let centre_column = table
            .iter()
            .filter(|p| p.centre.x.abs() < p.half_extents.x && p.centre.z.abs() < p.half_extents.z);
        assert_eq!(
            centre_column.count(),
            1,
            "only the top covers the table's centre"
        );
    }
}
