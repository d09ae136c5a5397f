//! The navigability grid: 5 cm floor cells an upright cylinder agent can stand on
//! (docs/TASK.md §2.1), split into 4-connected components.

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::raycast::{MeshTriangle, RayCaster};
use crate::solid::{SolidBox, Surface};

/// Navigability cell size: Habitat's navmesh cell (m).
pub const NAV_CELL_M: f32 = 0.05;

/// The agent's body as navigability sees it (docs/TASK.md §1, habitat-challenge 2022 config).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct AgentBody {
    /// Cylinder radius (m).
    #[serde(deserialize_with = "crate::limits::body_m")]
    pub radius_m: f32,
    /// Cylinder height (m).
    #[serde(deserialize_with = "crate::limits::body_m")]
    pub height_m: f32,
    /// Obstacles lower than this above the floor are stepped over (m); habitat-sim's max climb.
    #[serde(deserialize_with = "crate::limits::step_m")]
    pub max_step_m: f32,
}

impl Default for AgentBody {
    fn default() -> Self {
        AgentBody {
            radius_m: 0.18,
            height_m: 0.88,
            max_step_m: 0.2,
        }
    }
}

/// Floor cells of one storey: walkable, navigable (eroded by the body radius), components.
#[derive(Clone, Debug)]
pub struct NavGrid {
    /// World `(x, z)` of the min corner of cell (0, 0) (m).
    pub origin: Vec2,
    /// Cell side (m).
    pub cell_m: f32,
    /// Cells along +x.
    pub width: usize,
    /// Cells along +z.
    pub depth: usize,
    /// World Y of the floor under each cell centre; NaN where there is no floor.
    pub floor_y: Vec<f32>,
    /// Whether the agent's base point may stand at the cell centre.
    pub navigable: Vec<bool>,
    /// Component label per cell: 0 off the navigable set, 1 the largest component, 2 the next…
    pub component: Vec<u32>,
    /// Cells per component, index `label − 1`.
    pub component_cells: Vec<usize>,
}

/// Whether the cell square `[lo, hi]` overlaps the box footprint (separating axes, floor plane).
fn square_overlaps_footprint(lo: Vec2, hi: Vec2, b: &SolidBox) -> bool {
    let (s, c) = b.obb.yaw.sin_cos();
    // The box's local x and z axes on the floor plane (x, z).
    let ax = Vec2::new(c, -s);
    let az = Vec2::new(s, c);
    let centre = Vec2::new(b.obb.centre.x, b.obb.centre.z);
    let (hx, hz) = (b.obb.half_extents.x, b.obb.half_extents.z);
    let sq_c = (lo + hi) * 0.5;
    let sq_h = (hi - lo) * 0.5;
    let d = sq_c - centre;
    // Grid axes.
    let ext_x = hx * ax.x.abs() + hz * az.x.abs();
    let ext_z = hx * ax.y.abs() + hz * az.y.abs();
    // Squares that only touch the box (within float noise) do not overlap it.
    const TOUCH: f32 = 1e-4;
    if d.x.abs() >= ext_x + sq_h.x - TOUCH || d.y.abs() >= ext_z + sq_h.y - TOUCH {
        return false;
    }
    // Box axes.
    let sq_on = |a: Vec2| sq_h.x * a.x.abs() + sq_h.y * a.y.abs();
    d.dot(ax).abs() < hx + sq_on(ax) - TOUCH && d.dot(az).abs() < hz + sq_on(az) - TOUCH
}

/// Whether the cell square `[lo, hi]` overlaps the convex polygon `poly` (floor plane) by more
/// than float noise: separating axes are the grid's and the polygon's edge normals, and a
/// segment (a vertical face seen from above) is a polygon too.
fn square_overlaps_polygon(lo: Vec2, hi: Vec2, poly: &[Vec2]) -> bool {
    const TOUCH: f32 = 1e-4;
    let corners = [lo, Vec2::new(hi.x, lo.y), hi, Vec2::new(lo.x, hi.y)];
    let separated = |axis: Vec2| {
        let span = |pts: &mut dyn Iterator<Item = Vec2>| {
            pts.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| {
                let d = p.dot(axis);
                (a.min(d), b.max(d))
            })
        };
        let (a0, a1) = span(&mut corners.iter().copied());
        let (b0, b1) = span(&mut poly.iter().copied());
        a1 - b0 <= TOUCH || b1 - a0 <= TOUCH
    };
    if separated(Vec2::X) || separated(Vec2::Y) {
        return false;
    }
    for k in 0..poly.len() {
        let e = poly[(k + 1) % poly.len()] - poly[k];
        if e.length_squared() > 1e-12 && separated(e.perp().normalize()) {
            return false;
        }
    }
    true
}

/// The part of a triangle with `lo ≤ y ≤ hi` (a convex polygon, empty when none).
fn clip_to_band(corners: [Vec3; 3], lo: f32, hi: f32) -> Vec<Vec3> {
    let mut poly = corners.to_vec();
    for (bound, keep_below) in [(lo, false), (hi, true)] {
        let inside = |p: Vec3| {
            if keep_below {
                p.y <= bound
            } else {
                p.y >= bound
            }
        };
        let mut out = Vec::with_capacity(poly.len() + 2);
        for k in 0..poly.len() {
            let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
            if inside(a) {
                out.push(a);
            }
            if inside(a) != inside(b) {
                out.push(a + (b - a) * ((bound - a.y) / (b.y - a.y)));
            }
        }
        poly = out;
    }
    poly
}

impl NavGrid {
    /// An empty grid (no floor) covering the floor-plane rectangle `[lo, hi]` with a margin.
    fn covering(lo: Vec2, hi: Vec2) -> NavGrid {
        let cell = NAV_CELL_M;
        let (lo, hi) = if lo.is_finite() && hi.is_finite() {
            (lo, hi)
        } else {
            (Vec2::ZERO, Vec2::ZERO)
        };
        // A margin of non-walkable cells keeps every neighbour look-up inside the grid.
        let margin = 6.0 * cell;
        let origin = ((lo - margin) / cell).floor() * cell;
        let width = (((hi.x + margin - origin.x) / cell).ceil() as usize).max(1);
        let depth = (((hi.y + margin - origin.y) / cell).ceil() as usize).max(1);
        let n = width * depth;
        NavGrid {
            origin,
            cell_m: cell,
            width,
            depth,
            floor_y: vec![f32::NAN; n],
            navigable: vec![false; n],
            component: vec![0; n],
            component_cells: Vec::new(),
        }
    }

    /// Builds the grid of the storey whose floor is at `floor_y` from a mesh scene's triangles
    /// and their caster (docs/SCENES.md §5): a cell is floor where a downward cast from just
    /// above the step height meets an upward-facing surface, and blocked where an upward cast
    /// from there meets anything below the body's top (or meets a surface from behind: the
    /// cell is inside a solid), or where a triangle's part inside the body's band overlaps the
    /// cell's square; then the same erosion and components as [`NavGrid::build`].
    pub fn build_from_mesh(
        rays: &RayCaster,
        triangles: &[MeshTriangle],
        floor_y: f32,
        body: AgentBody,
    ) -> NavGrid {
        let (band_lo, band_hi) = (floor_y + body.max_step_m, floor_y + body.height_m);
        // Floor candidates: upward-facing triangles no higher than a step above the floor.
        let is_floorish = |t: &MeshTriangle| {
            let [a, b, c] = t.corners;
            let n = (b - a).cross(c - a).normalize_or_zero();
            let (y0, y1) = (a.y.min(b.y).min(c.y), a.y.max(b.y).max(c.y));
            n.y > 0.7 && y0 >= floor_y - 0.05 && y1 <= band_lo
        };
        let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
        for t in triangles.iter().filter(|t| is_floorish(t)) {
            for p in t.corners {
                lo = lo.min(Vec2::new(p.x, p.z));
                hi = hi.max(Vec2::new(p.x, p.z));
            }
        }
        let mut grid = NavGrid::covering(lo, hi);
        let width = grid.width;
        let probe_y = band_lo + 1e-3;
        let mut walkable = vec![false; width * grid.depth];
        for j in 0..grid.depth {
            for i in 0..width {
                let c = grid.cell_centre_xz(i, j);
                let origin = Vec3::new(c.x, probe_y, c.y);
                let Some((t, n)) =
                    rays.cast_triangle(origin, Vec3::NEG_Y, probe_y - floor_y + 0.05)
                else {
                    continue;
                };
                if n.y <= 0.0 {
                    continue;
                }
                let k = j * width + i;
                grid.floor_y[k] = probe_y - t;
                walkable[k] = match rays.cast_triangle(origin, Vec3::Y, f32::INFINITY) {
                    None => true,
                    // From behind an upward face: inside a solid.
                    Some((_, n)) if n.y > 0.0 => false,
                    Some((t, _)) => probe_y + t > band_hi,
                };
            }
        }
        // The body's band meets what stands in it at the cells its footprint overlaps.
        for t in triangles {
            let ys = t.corners.map(|p| p.y);
            if ys.iter().all(|&y| y <= band_lo) || ys.iter().all(|&y| y > band_hi) {
                continue;
            }
            let poly: Vec<Vec2> = clip_to_band(t.corners, band_lo, band_hi)
                .into_iter()
                .map(|p| Vec2::new(p.x, p.z))
                .collect();
            if poly.is_empty() {
                continue;
            }
            let (plo, phi) = poly.iter().fold(
                (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY)),
                |(a, b), &p| (a.min(p), b.max(p)),
            );
            let (i0, i1, j0, j1) = grid.cell_range_xz(plo, phi);
            for j in j0..j1 {
                for i in i0..i1 {
                    let (sq_lo, sq_hi) = grid.cell_square(i, j);
                    if walkable[j * width + i] && square_overlaps_polygon(sq_lo, sq_hi, &poly) {
                        walkable[j * width + i] = false;
                    }
                }
            }
        }
        grid.erode(&walkable, body.radius_m);
        grid.label_components();
        grid
    }

    /// Builds the grid of the storey whose floor is at `floor_y` from the scene's boxes.
    pub fn build(boxes: &[SolidBox], floor_y: f32, body: AgentBody) -> NavGrid {
        let mut lo = Vec2::splat(f32::INFINITY);
        let mut hi = Vec2::splat(f32::NEG_INFINITY);
        let on_storey = |b: &&SolidBox| (b.obb.y_range().1 - floor_y).abs() < 1e-3;
        for b in boxes
            .iter()
            .filter(|b| matches!(b.surface, Surface::Floor(_)))
            .filter(on_storey)
        {
            let (a, z) = b.obb.aabb();
            lo = lo.min(Vec2::new(a.x, a.z));
            hi = hi.max(Vec2::new(z.x, z.z));
        }
        let mut grid = NavGrid::covering(lo, hi);
        let width = grid.width;
        // Floor under each centre.
        for b in boxes
            .iter()
            .filter(|b| matches!(b.surface, Surface::Floor(_)))
            .filter(on_storey)
        {
            let top = b.obb.y_range().1;
            let (i0, i1, j0, j1) = grid.cell_range(b);
            for j in j0..j1 {
                for i in i0..i1 {
                    let c = grid.cell_centre_xz(i, j);
                    let local = b.obb.world_to_local(Vec3::new(c.x, b.obb.centre.y, c.y));
                    if local.x.abs() <= b.obb.half_extents.x
                        && local.z.abs() <= b.obb.half_extents.z
                    {
                        grid.floor_y[j * width + i] = top;
                    }
                }
            }
        }
        let mut walkable: Vec<bool> = grid.floor_y.iter().map(|y| y.is_finite()).collect();
        // Anything in the body's band above the step height blocks the cells it overlaps.
        let (band_lo, band_hi) = (floor_y + body.max_step_m, floor_y + body.height_m);
        for b in boxes
            .iter()
            .filter(|b| !matches!(b.surface, Surface::Floor(_)))
        {
            let (y0, y1) = b.obb.y_range();
            if y1 <= band_lo || y0 > band_hi {
                continue;
            }
            let (i0, i1, j0, j1) = grid.cell_range(b);
            for j in j0..j1 {
                for i in i0..i1 {
                    let (sq_lo, sq_hi) = grid.cell_square(i, j);
                    if square_overlaps_footprint(sq_lo, sq_hi, b) {
                        walkable[j * width + i] = false;
                    }
                }
            }
        }
        grid.erode(&walkable, body.radius_m);
        grid.label_components();
        grid
    }

    /// Cell index ranges `[i0, i1) × [j0, j1)` covering a box's footprint.
    fn cell_range(&self, b: &SolidBox) -> (usize, usize, usize, usize) {
        let (lo, hi) = b.obb.aabb();
        self.cell_range_xz(Vec2::new(lo.x, lo.z), Vec2::new(hi.x, hi.z))
    }

    /// Cell index ranges `[i0, i1) × [j0, j1)` covering the floor-plane rectangle `[lo, hi]`.
    fn cell_range_xz(&self, lo: Vec2, hi: Vec2) -> (usize, usize, usize, usize) {
        let f =
            |v: f32, o: f32, n: usize| (((v - o) / self.cell_m).floor().max(0.0) as usize).min(n);
        let i0 = f(lo.x, self.origin.x, self.width);
        let j0 = f(lo.y, self.origin.y, self.depth);
        let i1 = (f(hi.x, self.origin.x, self.width) + 1).min(self.width);
        let j1 = (f(hi.y, self.origin.y, self.depth) + 1).min(self.depth);
        (i0, i1, j0, j1)
    }

    /// Navigable = walkable with every non-walkable square at least `radius` from the centre.
    fn erode(&mut self, walkable: &[bool], radius: f32) {
        let c = self.cell_m;
        let reach = (radius / c).ceil() as i64 + 1;
        let mut stencil = Vec::new();
        for dj in -reach..=reach {
            for di in -reach..=reach {
                let gx = ((di.abs() as f32) * c - 0.5 * c).max(0.0);
                let gz = ((dj.abs() as f32) * c - 0.5 * c).max(0.0);
                if (gx * gx + gz * gz).sqrt() < radius {
                    stencil.push((di, dj));
                }
            }
        }
        self.navigable.copy_from_slice(walkable);
        let (w, d) = (self.width as i64, self.depth as i64);
        for j in 0..d {
            for i in 0..w {
                if walkable[(j * w + i) as usize] {
                    continue;
                }
                // Only blocked cells that touch walkable ones can be the nearest obstacle.
                let touches = (-1..=1).any(|dj| {
                    (-1..=1).any(|di| {
                        let (x, z) = (i + di, j + dj);
                        x >= 0 && z >= 0 && x < w && z < d && walkable[(z * w + x) as usize]
                    })
                });
                if !touches {
                    continue;
                }
                for &(di, dj) in &stencil {
                    let (x, z) = (i + di, j + dj);
                    if x >= 0 && z >= 0 && x < w && z < d {
                        self.navigable[(z * w + x) as usize] = false;
                    }
                }
            }
        }
    }

    /// 4-connected components of the navigable cells, labelled by size (1 = largest).
    fn label_components(&mut self) {
        let n = self.width * self.depth;
        let mut raw = vec![u32::MAX; n];
        let mut sizes: Vec<(usize, u32)> = Vec::new();
        let mut stack = Vec::new();
        for start in 0..n {
            if !self.navigable[start] || raw[start] != u32::MAX {
                continue;
            }
            let label = sizes.len() as u32;
            let mut count = 0;
            raw[start] = label;
            stack.push(start);
            while let Some(k) = stack.pop() {
                count += 1;
                let (i, j) = (k % self.width, k / self.width);
                let mut visit = |m: usize| {
                    if self.navigable[m] && raw[m] == u32::MAX {
                        raw[m] = label;
                        stack.push(m);
                    }
                };
                if i > 0 {
                    visit(k - 1);
                }
                if i + 1 < self.width {
                    visit(k + 1);
                }
                if j > 0 {
                    visit(k - self.width);
                }
                if j + 1 < self.depth {
                    visit(k + self.width);
                }
            }
            sizes.push((count, label));
        }
        // Larger first; equal sizes keep discovery order so labels are deterministic.
        let mut order = sizes.clone();
        order.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        let mut rank = vec![0u32; sizes.len()];
        for (r, &(_, label)) in order.iter().enumerate() {
            rank[label as usize] = r as u32 + 1;
        }
        for k in 0..n {
            self.component[k] = if raw[k] == u32::MAX {
                0
            } else {
                rank[raw[k] as usize]
            };
        }
        self.component_cells = order.iter().map(|&(size, _)| size).collect();
    }

    /// Flat index of cell `(i, j)`.
    pub fn index(&self, i: usize, j: usize) -> usize {
        j * self.width + i
    }

    /// World `(x, z)` of a cell centre (m).
    pub fn cell_centre_xz(&self, i: usize, j: usize) -> Vec2 {
        self.origin + (Vec2::new(i as f32, j as f32) + 0.5) * self.cell_m
    }

    /// World point at a cell centre on its floor (m); Y is NaN off the floor.
    pub fn cell_centre(&self, i: usize, j: usize) -> Vec3 {
        let c = self.cell_centre_xz(i, j);
        Vec3::new(c.x, self.floor_y[self.index(i, j)], c.y)
    }

    /// The cell square `(min, max)` on the floor plane (m).
    pub fn cell_square(&self, i: usize, j: usize) -> (Vec2, Vec2) {
        let lo = self.origin + Vec2::new(i as f32, j as f32) * self.cell_m;
        (lo, lo + self.cell_m)
    }

    /// The cell under a world point, if inside the grid.
    pub fn cell_of(&self, p: Vec3) -> Option<(usize, usize)> {
        let g = (Vec2::new(p.x, p.z) - self.origin) / self.cell_m;
        if g.x < 0.0 || g.y < 0.0 {
            return None;
        }
        let (i, j) = (g.x as usize, g.y as usize);
        (i < self.width && j < self.depth).then_some((i, j))
    }

    /// Whether the cell under a world point is navigable.
    pub fn is_navigable(&self, p: Vec3) -> bool {
        self.cell_of(p)
            .is_some_and(|(i, j)| self.navigable[self.index(i, j)])
    }

    /// Component label under a world point (0 when not navigable).
    pub fn component_at(&self, p: Vec3) -> u32 {
        self.cell_of(p)
            .map_or(0, |(i, j)| self.component[self.index(i, j)])
    }

    /// Navigable area of one component (m²).
    pub fn component_area_m2(&self, label: u32) -> f32 {
        let cells = label
            .checked_sub(1)
            .and_then(|k| self.component_cells.get(k as usize));
        cells.map_or(0.0, |&c| c as f32 * self.cell_m * self.cell_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{InstanceId, Obb, RoomType};

    fn floor(lo: Vec2, hi: Vec2) -> SolidBox {
        let obb = Obb {
            centre: Vec3::new(0.5 * (lo.x + hi.x), -0.05, 0.5 * (lo.y + hi.y)),
            half_extents: Vec3::new(0.5 * (hi.x - lo.x), 0.05, 0.5 * (hi.y - lo.y)),
            yaw: 0.0,
        };
        SolidBox {
            obb,
            id: InstanceId(1),
            surface: Surface::Floor(RoomType::Bedroom),
        }
    }

    #[test]
    fn open_floor_is_eroded_by_exactly_the_radius() {
        let g = NavGrid::build(
            &[floor(Vec2::ZERO, Vec2::new(2.0, 2.0))],
            0.0,
            AgentBody::default(),
        );
        assert_eq!(g.component_cells.len(), 1);
        // Centres at 0.025 + 0.05 k; the first navigable one is ≥ 0.18 m from the edge: 0.225 m.
        let row: Vec<f32> = (0..g.width)
            .filter(|&i| g.navigable[g.index(i, g.depth / 2)])
            .map(|i| g.cell_centre_xz(i, 0).x)
            .collect();
        assert!(
            (row[0] - 0.225).abs() < 1e-4 && (row[row.len() - 1] - 1.775).abs() < 1e-4,
            "{row:?}"
        );
    }

    #[test]
    fn a_low_box_is_stepped_over_and_a_tall_one_splits_the_floor() {
        let f = floor(Vec2::ZERO, Vec2::new(4.0, 2.0));
        let obstacle = |height: f32| SolidBox {
            obb: Obb {
                centre: Vec3::new(2.0, 0.5 * height, 1.0),
                half_extents: Vec3::new(0.1, 0.5 * height, 1.0),
                yaw: 0.0,
            },
            id: InstanceId(2),
            surface: Surface::Wall,
        };
        let low = NavGrid::build(&[f, obstacle(0.15)], 0.0, AgentBody::default());
        assert_eq!(low.component_cells.len(), 1);
        let tall = NavGrid::build(&[f, obstacle(1.0)], 0.0, AgentBody::default());
        assert_eq!(tall.component_cells.len(), 2);
        assert!(!tall.is_navigable(Vec3::new(2.0, 0.0, 1.0)));
        assert_ne!(
            tall.component_at(Vec3::new(1.0, 0.0, 1.0)),
            tall.component_at(Vec3::new(3.0, 0.0, 1.0))
        );
    }
}
