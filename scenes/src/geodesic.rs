//! Geodesic distance fields on the navigability grid: multi-source fast marching with
//! second-order upwind differences where two upwind cells are known (TASK.md §2.3).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use glam::{Vec2, Vec3};

use crate::navgrid::NavGrid;

/// Distance (m) from every navigable cell to the nearest source; +∞ where unreachable.
#[derive(Clone, Debug)]
pub struct DistanceField {
    /// Per cell, row-major like [`NavGrid`]; +∞ off the navigable set or unreachable.
    pub values: Vec<f32>,
    /// Per cell, the index of the source its distance came from (`u32::MAX` if none).
    pub nearest_source: Vec<u32>,
}

/// A min-heap key of the marching front: the distance's bits (non-negative floats order as
/// their bits) above the cell index, so equal distances pop in cell order, deterministically.
fn key(t: f32, k: usize) -> Reverse<u64> {
    Reverse(((t.to_bits() as u64) << 32) | k as u64)
}

/// The distance and cell of a heap key.
fn unkey(Reverse(x): Reverse<u64>) -> (f32, usize) {
    (f32::from_bits((x >> 32) as u32), (x & 0xffff_ffff) as usize)
}

/// `(a, b, c)` of one axis's squared difference quotient, `a T² + b T + c`.
type Term = (f64, f64, f64);

/// Root of `a T² + b T + c − 1 = 0` (the larger one) for the sum of `terms`, if real.
fn solve(terms: &[Term]) -> Option<f64> {
    let (a, b, c) = terms
        .iter()
        .fold((0.0, 0.0, -1.0), |s, t| (s.0 + t.0, s.1 + t.1, s.2 + t.2));
    let disc = b * b - 4.0 * a * c;
    (a > 0.0 && disc >= 0.0).then(|| (-b + disc.sqrt()) / (2.0 * a))
}

/// Solves the upwind Eikonal update at one cell from its settled neighbours (unit speed);
/// `settled` is +∞ where a cell is not settled.
fn update(width: usize, depth: usize, h: f32, settled: &[f32], k: usize) -> f32 {
    let h = h as f64;
    let (w, d) = (width as i64, depth as i64);
    let (i, j) = ((k % width) as i64, (k / width) as i64);
    let at = |x: i64, z: i64| -> Option<f64> {
        if x < 0 || z < 0 || x >= w || z >= d {
            return None;
        }
        let v = settled[(z * w + x) as usize];
        v.is_finite().then_some(v as f64)
    };
    // Per axis, the upwind side with the smaller value: the term of its squared difference
    // quotient and its anchor value; second order when two upwind cells are known.
    let mut axes = [((0.0, 0.0, 0.0), f64::INFINITY); 2];
    let mut n = 0;
    for (di, dj) in [(1i64, 0i64), (0, 1)] {
        let mut best: Option<(f64, i64)> = None;
        for s in [-1i64, 1] {
            if let Some(t1) = at(i + s * di, j + s * dj)
                && best.is_none_or(|b| t1 < b.0)
            {
                best = Some((t1, s));
            }
        }
        let Some((t1, s)) = best else { continue };
        let term = match at(i + 2 * s * di, j + 2 * s * dj) {
            // ((3T − 4 t1 + t2) / 2h)²
            Some(t2) if t2 <= t1 => {
                let m = (4.0 * t1 - t2) / 3.0;
                let f = 9.0 / (4.0 * h * h);
                (f, -2.0 * f * m, f * m * m)
            }
            // ((T − t1) / h)²
            _ => {
                let f = 1.0 / (h * h);
                (f, -2.0 * f * t1, f * t1 * t1)
            }
        };
        axes[n] = (term, t1);
        n += 1;
    }
    if n == 2 && axes[1].1 < axes[0].1 {
        axes.swap(0, 1);
    }
    if n == 2
        && let Some(t) = solve(&[axes[0].0, axes[1].0])
        && t >= axes[1].1
    {
        return t as f32;
    }
    (n > 0)
        .then(|| solve(&[axes[0].0]))
        .flatten()
        .map_or(f32::INFINITY, |t| t as f32)
}

/// Where a march may stop before every reachable cell has its distance.
#[derive(Clone, Copy, Debug)]
pub enum Until<'a> {
    /// March the whole reachable set.
    Done,
    /// Stop once the march is `margin` beyond `cell`'s distance (cells farther stay +∞): a
    /// planner needs its goal's field only around the agent.
    Past {
        /// Row-major index of the cell.
        cell: usize,
        /// Extra distance marched past it (in the field's units).
        margin: f32,
    },
    /// Stop at the distance of the nearest cell of the mask that is at least `min` away (its
    /// ties included): enough to pick the nearest target.
    Nearest {
        /// Row-major target mask.
        targets: &'a [bool],
        /// Targets nearer than this do not count.
        min: f32,
    },
}

/// Multi-source fast marching on a `width × depth` grid of cell side `h`: `values` holds the
/// seeds' distances (+∞ elsewhere) and receives the field; `label` the seed each cell's value
/// came from. Cells where `passable` is false stay +∞, and so do cells an early stop left
/// unsettled. Shared by the ground-truth goal fields and the agents' own planners.
fn march(
    width: usize,
    depth: usize,
    h: f32,
    passable: impl Fn(usize) -> bool,
    values: &mut [f32],
    label: &mut [u32],
    until: Until,
) {
    let mut heap = BinaryHeap::new();
    for (k, &v) in values.iter().enumerate() {
        if v.is_finite() {
            heap.push(key(v, k));
        }
    }
    // Settled distances (+∞ until settled); `values` keeps the tentative ones.
    let mut settled = vec![f32::INFINITY; width * depth];
    let mut limit = f32::INFINITY;
    while let Some(top) = heap.pop() {
        let (t, k) = unkey(top);
        if settled[k].is_finite() || t > values[k] {
            continue;
        }
        if t > limit {
            break;
        }
        settled[k] = t;
        match until {
            Until::Past { cell, margin } if cell == k => limit = limit.min(t + margin),
            Until::Nearest { targets, min } if targets[k] && t >= min => limit = limit.min(t),
            _ => {}
        }
        let (i, j) = (k % width, k / width);
        let mut neighbours = [usize::MAX; 4];
        if i > 0 {
            neighbours[0] = k - 1;
        }
        if i + 1 < width {
            neighbours[1] = k + 1;
        }
        if j > 0 {
            neighbours[2] = k - width;
        }
        if j + 1 < depth {
            neighbours[3] = k + width;
        }
        for m in neighbours {
            if m == usize::MAX || settled[m].is_finite() || !passable(m) {
                continue;
            }
            let v = update(width, depth, h, &settled, m);
            if v < values[m] {
                values[m] = v;
                label[m] = label[k];
                heap.push(key(v, m));
            }
        }
    }
    values.copy_from_slice(&settled);
}

/// Fast marching from seed cells `(index, distance)` over a passable mask (row-major,
/// `width` wide), cell side `h`: the field, +∞ where unreachable or beyond `until`.
pub fn march_from(
    width: usize,
    depth: usize,
    h: f32,
    passable: &[bool],
    seeds: &[(usize, f32)],
    until: Until,
) -> Vec<f32> {
    let mut values = vec![f32::INFINITY; width * depth];
    let mut label = vec![u32::MAX; width * depth];
    for (s, &(k, d)) in seeds.iter().enumerate() {
        if passable[k] && d < values[k] {
            values[k] = d;
            label[k] = s as u32;
        }
    }
    march(
        width,
        depth,
        h,
        |m| passable[m],
        &mut values,
        &mut label,
        until,
    );
    values
}

impl DistanceField {
    /// Fast marching from world source points (m); each seeds its 3 × 3 cells exactly.
    pub fn from_sources(nav: &NavGrid, sources: &[Vec3]) -> DistanceField {
        let n = nav.width * nav.depth;
        let mut values = vec![f32::INFINITY; n];
        let mut label = vec![u32::MAX; n];
        for (src, p) in sources.iter().enumerate() {
            let Some((ci, cj)) = nav.cell_of(*p) else {
                continue;
            };
            for dj in -1i64..=1 {
                for di in -1i64..=1 {
                    let (i, j) = (ci as i64 + di, cj as i64 + dj);
                    if i < 0 || j < 0 || i >= nav.width as i64 || j >= nav.depth as i64 {
                        continue;
                    }
                    let k = nav.index(i as usize, j as usize);
                    if !nav.navigable[k] {
                        continue;
                    }
                    let c = nav.cell_centre_xz(i as usize, j as usize);
                    let dist = (c - Vec2::new(p.x, p.z)).length();
                    if dist < values[k] {
                        values[k] = dist;
                        label[k] = src as u32;
                    }
                }
            }
        }
        march(
            nav.width,
            nav.depth,
            nav.cell_m,
            |m| nav.navigable[m],
            &mut values,
            &mut label,
            Until::Done,
        );
        DistanceField {
            values,
            nearest_source: label,
        }
    }

    /// Geodesic distance at a world point (m): bilinear over navigable cells; off the grid the
    /// nearest navigable cell within 0.1 m; else +∞ (TASK.md §2.3).
    pub fn distance_at(&self, nav: &NavGrid, p: Vec3) -> f32 {
        let g = (Vec2::new(p.x, p.z) - nav.origin) / nav.cell_m - 0.5;
        let (i0, j0) = (g.x.floor() as i64, g.y.floor() as i64);
        let (fx, fz) = (g.x - i0 as f32, g.y - j0 as f32);
        let mut sum = 0.0;
        let mut weight = 0.0;
        for (di, dj, w) in [
            (0, 0, (1.0 - fx) * (1.0 - fz)),
            (1, 0, fx * (1.0 - fz)),
            (0, 1, (1.0 - fx) * fz),
            (1, 1, fx * fz),
        ] {
            let (i, j) = (i0 + di, j0 + dj);
            if i < 0 || j < 0 || i >= nav.width as i64 || j >= nav.depth as i64 {
                continue;
            }
            let v = self.values[nav.index(i as usize, j as usize)];
            if v.is_finite() && w > 0.0 {
                sum += v * w;
                weight += w;
            }
        }
        if weight > 1e-6 {
            return sum / weight;
        }
        // Nearest navigable cell within 0.1 m of the point.
        let reach = (0.1 / nav.cell_m).ceil() as i64 + 1;
        let mut best = (f32::INFINITY, f32::INFINITY);
        for dj in -reach..=reach {
            for di in -reach..=reach {
                let (i, j) = (i0 + di, j0 + dj);
                if i < 0 || j < 0 || i >= nav.width as i64 || j >= nav.depth as i64 {
                    continue;
                }
                let v = self.values[nav.index(i as usize, j as usize)];
                let c = nav.cell_centre_xz(i as usize, j as usize);
                let dist = (c - Vec2::new(p.x, p.z)).length();
                if v.is_finite() && dist <= 0.1 && dist < best.0 {
                    best = (dist, v);
                }
            }
        }
        best.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{InstanceId, Obb, RoomType};
    use crate::navgrid::AgentBody;
    use crate::solid::{SolidBox, Surface};

    #[test]
    fn open_space_distances_match_the_straight_line_within_two_percent() {
        let floor = SolidBox {
            obb: Obb {
                centre: Vec3::new(6.0, -0.05, 6.0),
                half_extents: Vec3::new(6.0, 0.05, 6.0),
                yaw: 0.0,
            },
            id: InstanceId(1),
            surface: Surface::Floor(RoomType::LivingRoom),
        };
        let nav = NavGrid::build(&[floor], 0.0, AgentBody::default());
        let source = Vec3::new(1.0, 0.0, 1.0);
        let field = DistanceField::from_sources(&nav, &[source]);
        let mut worst: f32 = 0.0;
        for (x, z) in [
            (11.0, 1.0),
            (11.0, 11.0),
            (6.0, 11.0),
            (9.0, 4.0),
            (3.0, 10.5),
            (1.0, 6.0),
        ] {
            let p = Vec3::new(x, 0.0, z);
            let exact = (p - source).length();
            let got = field.distance_at(&nav, p);
            worst = worst.max(((got - exact) / exact).abs());
        }
        assert!(worst < 0.02, "worst relative error {worst}");
    }
}
