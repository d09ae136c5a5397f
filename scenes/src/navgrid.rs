//! The navigability grid: 5 cm floor cells an upright cylinder agent can stand on
//! (docs/TASK.md §2.1), split into 4-connected components.

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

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

impl NavGrid {
    /// Builds the grid of the storey whose floor is at `floor_y` from the scene's boxes.
    pub fn build(boxes: &[SolidBox], floor_y: f32, body: AgentBody) -> NavGrid {
        let cell = NAV_CELL_M;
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
        if !lo.is_finite() {
            lo = Vec2::ZERO;
            hi = Vec2::ZERO;
        }
        // A margin of non-walkable cells keeps every neighbour look-up inside the grid.
        let margin = 6.0 * cell;
        let origin = ((lo - margin) / cell).floor() * cell;
        let width = (((hi.x + margin - origin.x) / cell).ceil() as usize).max(1);
        let depth = (((hi.y + margin - origin.y) / cell).ceil() as usize).max(1);
        let n = width * depth;
        let mut grid = NavGrid {
            origin,
            cell_m: cell,
            width,
            depth,
            floor_y: vec![f32::NAN; n],
            navigable: vec![false; n],
            component: vec![0; n],
            component_cells: Vec::new(),
        };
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
        let f =
            |v: f32, o: f32, n: usize| (((v - o) / self.cell_m).floor().max(0.0) as usize).min(n);
        let i0 = f(lo.x, self.origin.x, self.width);
        let j0 = f(lo.z, self.origin.y, self.depth);
        let i1 = (f(hi.x, self.origin.x, self.width) + 1).min(self.width);
        let j1 = (f(hi.z, self.origin.y, self.depth) + 1).min(self.depth);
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
