//! Geodesic distance fields on the navigability grid: multi-source fast marching with
//! second-order upwind differences where two upwind cells are known (docs/TASK.md §2.3).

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

/// The marching front: which tentative cell is settled next.
trait Front {
    /// Adds cell `k` (padded index) at tentative distance `t`.
    fn push(&mut self, t: f32, k: usize);
    /// Cell `k`'s tentative distance fell from `old` (+∞ if it had none) to `new`.
    fn lower(&mut self, _old: f32, new: f32, k: usize) {
        self.push(new, k);
    }
    /// Takes the next cell to settle; cells already settled may come again and are skipped.
    fn pop(&mut self) -> Option<usize>;
}

/// Exact order: a min-heap of [`key`]s, so cells settle by distance, then by index.
#[derive(Default)]
struct HeapFront(BinaryHeap<Reverse<u64>>);

impl Front for HeapFront {
    fn push(&mut self, t: f32, k: usize) {
        self.0.push(key(t, k));
    }

    fn pop(&mut self) -> Option<usize> {
        self.0.pop().map(|x| unkey(x).1)
    }
}

/// Buckets per cell side of an untidy front: cells within 1/8 cell of each other may settle
/// out of order (Yatziv, Bartesaghi & Sapiro 2006, "O(N) implementation of the fast marching
/// algorithm"; the error is of that order).
const BUCKETS_PER_CELL: f32 = 8.0;

/// Buckets in the ring: a tentative distance is at most one cell (8 buckets) beyond the cell
/// just settled; farther seeds wait in `later`.
const RING: usize = 32;

/// The untidy priority queue: a ring of distance buckets, each popped last in, first out,
/// in O(1) per cell. Deterministic: the order depends only on the pushes.
struct BucketFront {
    /// Bucket `b % RING` holds cells with ⌊t / width⌋ = b, for b in [cur, cur + RING).
    ring: Vec<Vec<u32>>,
    /// Buckets per field unit.
    per_width: f32,
    /// The bucket being drained.
    cur: usize,
    /// Cells in the ring.
    len: usize,
    /// Cells beyond the ring when pushed, nearest first.
    later: BinaryHeap<Reverse<u64>>,
}

impl BucketFront {
    fn new(h: f32) -> BucketFront {
        BucketFront {
            ring: vec![Vec::new(); RING],
            per_width: BUCKETS_PER_CELL / h,
            cur: 0,
            len: 0,
            later: BinaryHeap::new(),
        }
    }

    /// The bucket of distance `t`: ⌊t / width⌋, never before the one being drained.
    #[inline(always)]
    fn bucket(&self, t: f32) -> usize {
        // Queued distances are finite and non-negative; clamped below 2³², the conversion
        // needs none of the checks of `as` (they sit on the march's critical path).
        let b = (t * self.per_width).min(4.0e9);
        debug_assert!(b >= 0.0);
        // SAFETY: b is in [0, 4·10⁹], inside u32's range.
        (unsafe { b.to_int_unchecked::<u32>() } as usize).max(self.cur)
    }

    /// Moves the waiting cells that now fall inside the ring.
    fn admit(&mut self) {
        while let Some(&top) = self.later.peek() {
            let (t, k) = unkey(top);
            let b = self.bucket(t);
            if b >= self.cur + RING {
                break;
            }
            self.later.pop();
            self.ring[b % RING].push(k as u32);
            self.len += 1;
        }
    }

    /// [`Front::pop`] once the current bucket is empty: moves on to the next non-empty one.
    #[inline(never)]
    fn pop_next_bucket(&mut self) -> Option<usize> {
        loop {
            if self.len == 0 {
                let &top = self.later.peek()?;
                self.cur = self.bucket(unkey(top).0);
            } else {
                self.cur += 1;
            }
            self.admit();
            if let Some(k) = self.ring[self.cur % RING].pop() {
                self.len -= 1;
                return Some(k as usize);
            }
        }
    }
}

impl Front for BucketFront {
    fn push(&mut self, t: f32, k: usize) {
        let b = self.bucket(t);
        if b >= self.cur + RING {
            self.later.push(key(t, k));
        } else {
            self.ring[b % RING].push(k as u32);
            self.len += 1;
        }
    }

    /// A cell whose new distance falls in the bucket it already waits in is not queued
    /// twice: it is popped by index and settles at its current distance.
    fn lower(&mut self, old: f32, new: f32, k: usize) {
        if old == f32::INFINITY || self.bucket(new) != self.bucket(old) {
            self.push(new, k);
        }
    }

    /// Inlined for the common case, a cell in the current bucket; moving on is out of line.
    #[inline(always)]
    fn pop(&mut self) -> Option<usize> {
        match self.ring[self.cur % RING].pop() {
            Some(k) => {
                self.len -= 1;
                Some(k as usize)
            }
            None => self.pop_next_bucket(),
        }
    }
}

/// Cells of padding around the marched grid: the second-order stencil reaches two cells out,
/// and a border that is never passable nor settled removes every bounds check.
const PAD: usize = 2;

/// Solves the upwind Eikonal update at padded cell `k` from its settled neighbours (unit
/// speed); `settled` is +∞ where a cell is not settled (the padding always is), `stride` the
/// padded row length.
#[inline(always)]
fn update(stride: usize, h: f32, settled: &[f32], k: usize) -> f32 {
    // Per axis, the upwind side with the smaller value t1 and the equation's term
    // α (T − m)² (h² units): first order α = 1, m = t1; second order, where the next cell
    // t2 ≤ t1 is known too, ((3T − 4 t1 + t2) / 2)² = 9/4 (T − (4 t1 − t2) / 3)².
    let mut axes = [(0.0f32, 0.0f32, f32::INFINITY); 2];
    let mut n = 0;
    for step in [1usize, stride] {
        let (lo, hi) = (settled[k - step], settled[k + step]);
        let (t1, far) = if hi < lo {
            (hi, k + 2 * step)
        } else if lo.is_finite() {
            (lo, k - 2 * step)
        } else {
            continue;
        };
        let t2 = settled[far];
        axes[n] = if t2 <= t1 {
            (2.25, (4.0 * t1 - t2) / 3.0, t1)
        } else {
            (1.0, t1, t1)
        };
        n += 1;
    }
    if n == 0 {
        return f32::INFINITY;
    }
    if n == 2 && axes[1].2 < axes[0].2 {
        axes.swap(0, 1);
    }
    let h2 = h * h;
    if n == 2 {
        // α0 (T − m0)² + α1 (T − m1)² = h², the larger root.
        let ((a0, m0, _), (a1, m1, t1)) = (axes[0], axes[1]);
        let disc = (a0 + a1) * h2 - a0 * a1 * (m0 - m1) * (m0 - m1);
        if disc >= 0.0 {
            let t = (a0 * m0 + a1 * m1 + disc.sqrt()) / (a0 + a1);
            if t >= t1 {
                return t;
            }
        }
    }
    let (a0, m0, _) = axes[0];
    m0 + if a0 == 1.0 { h } else { h * (2.0 / 3.0) }
}

/// The settled neighbour of padded cell `m` with the smallest distance: the one its value
/// is measured from, so its label is the source that distance came from. Copying the label
/// of the cell just settled instead lets a wrong one leak where two fronts meet.
#[inline]
fn upwind(stride: usize, settled: &[f32], m: usize) -> usize {
    let mut best = m - 1;
    for n in [m + 1, m - stride, m + stride] {
        // Ties go to the first in this fixed order, so labels stay deterministic.
        if settled[n] < settled[best] {
            best = n;
        }
    }
    best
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
    /// Stop once no cell left can beat the best settled one at `gain · exp(−d / decay)`:
    /// enough to find that argmax (the lower index of equals) from the settled cells alone.
    /// Cells left are never nearer than [`DISCOUNT_SLACK_CELLS`] below the last one settled.
    Discounted {
        /// Row-major gains, ≥ 0 (0 where a cell cannot be chosen).
        gain: &'a [f32],
        /// The distance (field units) over which the discount falls by e.
        decay: f32,
    },
}

/// How far below the last settled distance a cell left by the march may still end (cells):
/// the untidy front settles cells at most one bucket (1/8 cell) out of order, so eight times
/// that.
pub const DISCOUNT_SLACK_CELLS: f32 = 1.0;

/// Where a march on the padded grid stops (padded indices).
struct Stop<'a> {
    /// `Until::Past`: the cell and the margin.
    past: Option<(usize, f32)>,
    /// `Until::Nearest`: the unpadded target mask, its row length and the minimum distance.
    nearest: Option<(&'a [bool], usize, f32)>,
    /// `Until::Discounted`: what the cells not settled yet can still score.
    discounted: Option<DiscountBound<'a>>,
    /// The distance the march stops beyond, when already known.
    limit: f32,
}

impl<'a> Stop<'a> {
    fn of(until: Until<'a>, width: usize) -> Stop<'a> {
        let stride = width + 2 * PAD;
        let padded = |k: usize| (k / width + PAD) * stride + k % width + PAD;
        match until {
            Until::Past { cell, margin } => Stop {
                past: Some((padded(cell), margin)),
                nearest: None,
                discounted: None,
                limit: f32::INFINITY,
            },
            Until::Nearest { targets, min } => Stop {
                past: None,
                nearest: Some((targets, width, min)),
                discounted: None,
                limit: f32::INFINITY,
            },
            // `Discounted` needs its gains on the padded grid: [`march`] sets them (a repair
            // marches to the end, which is never wrong, only longer).
            Until::Done | Until::Discounted { .. } => Stop {
                past: None,
                nearest: None,
                discounted: None,
                limit: f32::INFINITY,
            },
        }
    }
}

/// The distance past which no cell can beat `best` at `gain · exp(−d / decay)` when no gain
/// exceeds `max_gain`, `slack` added (field units). The 1e-5 term covers the `f32` rounding
/// of the products (a few ulp).
fn discount_limit(best: f32, max_gain: f32, decay: f32, slack: f32) -> f32 {
    let d = decay as f64 * ((max_gain as f64 / best as f64).ln() + 1e-5) + slack as f64;
    d as f32
}

/// Cells per side of the tiles over which `Until::Discounted` bounds what is left to settle.
const BOUND_TILE: usize = 16;

/// How far a marched distance may fall below the straight line from its nearest seed (cells).
/// Fast marching on the grid only overestimates it (the test below finds no cell below it on
/// open, cluttered and walled grids), so this is a margin, not a measured error.
const STRAIGHT_LINE_MARGIN_CELLS: f32 = 0.5;

/// Seeds beyond this many are not measured from: the tiles' bound falls back on the
/// nearest seed's distance alone (a single-source march is the case that matters).
const BOUND_SEEDS: usize = 64;

/// `Until::Discounted`'s bound on the score `gain · exp(−d / decay)` of the cells not settled
/// yet, per [`BOUND_TILE`]² tile: a cell's gain is at most its tile's largest, and its
/// distance at least the straight line from the seeds to the tile (less a margin) and at least
/// the last settled one (less the slack). A tile whose cells are all settled, or that cannot
/// beat the best score even at its straight-line distance, no longer holds the march back.
struct DiscountBound<'a> {
    /// Padded gains (0 where a cell is never passable).
    gain: &'a [f32],
    /// The distance over which the discount falls by e (field units).
    decay: f32,
    /// The untidy front's slack (field units).
    slack: f32,
    /// The padded row length and the tiles per row.
    stride: usize,
    tiles_per_row: usize,
    /// Per tile: its largest gain.
    tile_gain: Vec<f32>,
    /// Per tile: its cells of positive gain not settled yet.
    unsettled: Vec<u32>,
    /// Per tile: the most any of its cells can score, gain · exp(−straight line / decay).
    reach: Vec<f32>,
    /// The largest gain of an unsettled tile that can still beat the best score.
    top: f32,
}

impl<'a> DiscountBound<'a> {
    /// The bound over a `width × depth` grid (cell side `h`) of padded gains `gain`, marched
    /// from `seeds` (padded index, distance).
    #[allow(clippy::too_many_arguments)]
    fn new(
        gain: &'a [f32],
        width: usize,
        depth: usize,
        h: f32,
        decay: f32,
        slack: f32,
        seeds: &[(usize, f32)],
    ) -> DiscountBound<'a> {
        let stride = width + 2 * PAD;
        let tiles_per_row = width.div_ceil(BOUND_TILE);
        let tiles = tiles_per_row * depth.div_ceil(BOUND_TILE);
        let (mut tile_gain, mut unsettled) = (vec![0.0f32; tiles], vec![0u32; tiles]);
        for j in 0..depth {
            let row = (j + PAD) * stride + PAD;
            let tile_row = (j / BOUND_TILE) * tiles_per_row;
            // A tile's row at a time: one update per tile, not a read-modify-write per cell.
            for (t, cells) in gain[row..row + width].chunks(BOUND_TILE).enumerate() {
                let most = cells.iter().fold(0.0f32, |m, &g| m.max(g));
                let positive = cells.iter().filter(|&&g| g > 0.0).count() as u32;
                tile_gain[tile_row + t] = tile_gain[tile_row + t].max(most);
                unsettled[tile_row + t] += positive;
            }
        }
        let seed_at: Vec<(f32, f32, f32)> = seeds
            .iter()
            .map(|&(k, t)| ((k % stride - PAD) as f32, (k / stride - PAD) as f32, t))
            .collect();
        let nearest_seed = seeds.iter().fold(f32::INFINITY, |m, s| m.min(s.1));
        let reach = (0..tiles)
            .map(|t| {
                let (i0, j0) = (
                    (t % tiles_per_row) * BOUND_TILE,
                    (t / tiles_per_row) * BOUND_TILE,
                );
                let (i1, j1) = (
                    (i0 + BOUND_TILE).min(width) - 1,
                    (j0 + BOUND_TILE).min(depth) - 1,
                );
                let straight = if seed_at.len() > BOUND_SEEDS {
                    nearest_seed
                } else {
                    seed_at.iter().fold(f32::INFINITY, |m, &(si, sj, st)| {
                        let dx = (i0 as f32 - si).max(si - i1 as f32).max(0.0);
                        let dy = (j0 as f32 - sj).max(sj - j1 as f32).max(0.0);
                        m.min(st + h * dx.hypot(dy))
                    })
                };
                let near = (straight - STRAIGHT_LINE_MARGIN_CELLS * h).max(0.0);
                (tile_gain[t] as f64 * (-(near as f64) / decay as f64).exp()) as f32
            })
            .collect();
        let top = tile_gain.iter().fold(0.0f32, |m, &g| m.max(g));
        DiscountBound {
            gain,
            decay,
            slack,
            stride,
            tiles_per_row,
            tile_gain,
            unsettled,
            reach,
            top,
        }
    }

    /// The tile of padded cell `k`.
    #[inline(always)]
    fn tile(&self, k: usize) -> usize {
        let (j, i) = (k / self.stride - PAD, k % self.stride - PAD);
        (j / BOUND_TILE) * self.tiles_per_row + i / BOUND_TILE
    }

    /// Recomputes [`Self::top`] for the best score `best`; the distance the march may stop
    /// beyond (−∞: no cell left can beat it).
    fn limit(&mut self, best: f32) -> f32 {
        // The relative 1e-4 keeps a tile whose reach is within rounding of the best (its cells
        // could tie, and a tie goes to the lower index).
        let floor = best * (1.0 - 1e-4);
        self.top = (0..self.tile_gain.len())
            .filter(|&t| self.unsettled[t] > 0 && self.reach[t] >= floor)
            .fold(0.0f32, |m, t| m.max(self.tile_gain[t]));
        if self.top > 0.0 {
            discount_limit(best, self.top, self.decay, self.slack)
        } else {
            f32::NEG_INFINITY
        }
    }
}

/// Settles the front's cells in order until it is empty or past `stop`: `settled` holds the
/// final distances (+∞ until settled), `tentative` the others (−∞: never passable or already
/// settled, so one load tells which neighbours can still take a value), both on the padded
/// grid of row length `stride`.
#[allow(clippy::too_many_arguments)]
fn settle(
    front: &mut impl Front,
    stride: usize,
    h: f32,
    settled: &mut [f32],
    tentative: &mut [f32],
    mut label: Option<&mut [u32]>,
    mut stop: Stop,
) {
    let mut limit = stop.limit;
    // `Until::Discounted`: the best settled gain · exp(−d / decay) so far.
    let mut best = 0.0f32;
    while let Some(k) = front.pop() {
        let t = tentative[k];
        // A cell's smallest entry comes first; the others find it settled.
        if t == f32::NEG_INFINITY {
            continue;
        }
        if t > limit {
            break;
        }
        settled[k] = t;
        tentative[k] = f32::NEG_INFINITY;
        if let Some((cell, margin)) = stop.past
            && cell == k
        {
            limit = limit.min(t + margin);
        }
        if let Some((targets, width, min)) = stop.nearest
            && t >= min
            && targets[(k / stride - PAD) * width + k % stride - PAD]
        {
            limit = limit.min(t);
        }
        if let Some(bound) = stop.discounted.as_mut() {
            let g = bound.gain[k];
            if g > 0.0 {
                let tile = bound.tile(k);
                bound.unsettled[tile] -= 1;
                // The discount is at most 1: only a gain above the best can raise it. The
                // product is the one the caller's choice computes, to the bit.
                let v = if g > best {
                    g * (-t / bound.decay).exp()
                } else {
                    0.0
                };
                if v > best {
                    best = v;
                    limit = limit.min(bound.limit(best));
                } else if bound.unsettled[tile] == 0
                    && bound.tile_gain[tile] == bound.top
                    && best > 0.0
                {
                    // The tile that held the march back is done: the next one may hold it less.
                    limit = limit.min(bound.limit(best));
                }
            }
        }
        for m in [k - 1, k + 1, k - stride, k + stride] {
            let before = tentative[m];
            if before == f32::NEG_INFINITY {
                continue;
            }
            let v = update(stride, h, settled, m);
            if v < before {
                tentative[m] = v;
                if let Some(l) = label.as_deref_mut() {
                    l[m] = l[upwind(stride, settled, m)];
                }
                front.lower(before, v, m);
            }
        }
    }
}

/// Multi-source fast marching on a `width × depth` grid of cell side `h`: `values` holds the
/// seeds' distances (+∞ elsewhere) and receives the field; `label`, when given, the seed each
/// cell's value came from. Cells where `passable` is false stay +∞, and so do cells an early
/// stop left unsettled. Shared by the ground-truth goal fields and the agents' own planners.
#[allow(clippy::too_many_arguments)]
fn march(
    front: &mut impl Front,
    width: usize,
    depth: usize,
    h: f32,
    passable: impl Fn(usize) -> bool,
    values: &mut [f32],
    label: Option<&mut [u32]>,
    until: Until,
) {
    with_grids(|grids| {
        march_on(
            grids, front, width, depth, h, passable, values, label, until,
        )
    });
}

/// [`march`] on the padded grids `grids` lends.
#[allow(clippy::too_many_arguments)]
fn march_on(
    grids: &mut Grids,
    front: &mut impl Front,
    width: usize,
    depth: usize,
    h: f32,
    passable: impl Fn(usize) -> bool,
    values: &mut [f32],
    label: Option<&mut [u32]>,
    until: Until,
) {
    // The march runs on a padded copy: index kp = (j + PAD) · stride + i + PAD keeps the
    // row-major order of k, so equal distances still pop in cell order.
    let stride = width + 2 * PAD;
    let n = stride * (depth + 2 * PAD);
    let Grids {
        tentative,
        settled,
        extra: padded_gain,
        ..
    } = grids;
    // Tentative distances; −∞ marks a cell that is never passable (the padding included), so
    // one load tells a neighbour that can take a value from one that cannot.
    let tentative = filled(tentative, n, f32::NEG_INFINITY);
    let mut seeds = Vec::new();
    for j in 0..depth {
        let row = (j + PAD) * stride + PAD;
        let out = &mut tentative[row..row + width];
        for (i, (t, &v)) in out
            .iter_mut()
            .zip(&values[j * width..(j + 1) * width])
            .enumerate()
        {
            *t = if passable(j * width + i) {
                v
            } else {
                f32::NEG_INFINITY
            };
        }
        // Seeds are few: this branch is almost never taken.
        for (i, &t) in out.iter().enumerate() {
            if t.is_finite() {
                front.push(t, row + i);
                seeds.push((row + i, t));
            }
        }
    }
    let mut plabel = label.as_ref().map(|l| {
        let mut p = vec![u32::MAX; n];
        for j in 0..depth {
            let row = (j + PAD) * stride + PAD;
            p[row..row + width].copy_from_slice(&l[j * width..(j + 1) * width]);
        }
        p
    });
    let settled = filled(settled, n, f32::INFINITY);
    let gain = match until {
        Until::Discounted { gain, decay } => {
            // Cells never passable never settle: their gain cannot hold the march back.
            let padded = filled(padded_gain, n, 0.0);
            for j in 0..depth {
                let row = (j + PAD) * stride + PAD;
                let cells = padded[row..row + width]
                    .iter_mut()
                    .zip(&tentative[row..row + width]);
                for ((p, &t), &g) in cells.zip(&gain[j * width..(j + 1) * width]) {
                    *p = if t == f32::NEG_INFINITY { 0.0 } else { g };
                }
            }
            Some((padded, decay))
        }
        _ => None,
    };
    let mut stop = Stop::of(until, width);
    if let Some((padded, decay)) = &gain {
        let slack = DISCOUNT_SLACK_CELLS * h;
        stop.discounted = Some(DiscountBound::new(
            padded, width, depth, h, *decay, slack, &seeds,
        ));
    }
    settle(
        front,
        stride,
        h,
        settled,
        tentative,
        plabel.as_deref_mut(),
        stop,
    );
    unpad(settled, width, depth, values);
    if let (Some(l), Some(p)) = (label, plabel.as_ref()) {
        unpad(p, width, depth, l);
    }
}

/// Copies the inner `width × depth` cells of a padded grid into `out`.
fn unpad<T: Copy>(padded: &[T], width: usize, depth: usize, out: &mut [T]) {
    let stride = width + 2 * PAD;
    for j in 0..depth {
        let row = (j + PAD) * stride + PAD;
        out[j * width..(j + 1) * width].copy_from_slice(&padded[row..row + width]);
    }
}

/// The rows and columns (row-major, `width` wide) between which `field` has finite values,
/// or `None` if it has none.
fn finite_bounds(
    width: usize,
    depth: usize,
    field: &[f32],
) -> Option<(std::ops::Range<usize>, std::ops::Range<usize>)> {
    let (mut rows, mut cols) = (usize::MAX..0, usize::MAX..0);
    let finite = |v: &f32| v.is_finite();
    for (j, row) in field.chunks(width).take(depth).enumerate() {
        // Most rows hold none, which one vectorised pass tells before any search.
        if !row.iter().fold(false, |any, v| any | finite(v)) {
            continue;
        }
        let (Some(first), Some(last)) = (row.iter().position(finite), row.iter().rposition(finite))
        else {
            continue;
        };
        rows = rows.start.min(j)..j + 1;
        cols = cols.start.min(first)..cols.end.max(last + 1);
    }
    (!rows.is_empty()).then_some((rows, cols))
}

/// Brings a field [`march_from`] made over `before` up to date for `after`, a passable mask
/// that only lost cells where the field has distances: the cells whose distance came (through
/// their upwind neighbours) from a lost cell are marched again, from the cells around them
/// and from where the old march stopped, until `until`. Returns false, leaving `field` alone,
/// when `after` gained a cell next to a distance (distances could fall: march afresh).
pub fn repair_field(
    width: usize,
    depth: usize,
    h: f32,
    before: &[bool],
    after: &[bool],
    field: &mut [f32],
    until: Until,
) -> bool {
    with_grids(|grids| repair_on(grids, width, depth, h, before, after, field, until))
}

/// [`repair_field`] on the padded grids `grids` lends.
#[allow(clippy::too_many_arguments)]
fn repair_on(
    grids: &mut Grids,
    width: usize,
    depth: usize,
    h: f32,
    before: &[bool],
    after: &[bool],
    field: &mut [f32],
    until: Until,
) -> bool {
    let stride = width + 2 * PAD;
    let n = stride * (depth + 2 * PAD);
    // Every cell a repair can lose, find gained next to a distance or start its front from
    // lies within one cell of the old distances' bounds: only the passable mask is read
    // beyond them (a planner's field covers a small part of its window).
    let Some((rows, cols)) = finite_bounds(width, depth, field) else {
        return true;
    };
    let Grids {
        tentative,
        settled,
        extra: was,
        lost,
    } = grids;
    // The old distances, and the distances kept (a lost cell's is cleared when found).
    let was = filled(was, n, f32::INFINITY);
    let settled = filled(settled, n, f32::INFINITY);
    let lost = filled(lost, n, false);
    // Open cells take a distance (+∞), closed ones never (−∞), the padding included.
    let tentative = filled(tentative, n, f32::NEG_INFINITY);
    for j in 0..depth {
        let row = (j + PAD) * stride + PAD;
        let open = &after[j * width..(j + 1) * width];
        for (t, &open) in tentative[row..row + width].iter_mut().zip(open) {
            *t = if open {
                f32::INFINITY
            } else {
                f32::NEG_INFINITY
            };
        }
    }
    let mut queue = Vec::new();
    // Branch-free per cell (the passable pattern is what a branch would mispredict on).
    for j in rows.clone() {
        let (row, cells) = (
            (j + PAD) * stride + PAD,
            j * width + cols.start..j * width + cols.end,
        );
        let (open, old) = (&after[cells.clone()], &field[cells]);
        let span = row + cols.start..row + cols.end;
        let grids_row = was[span.clone()]
            .iter_mut()
            .zip(&mut settled[span.clone()])
            .zip(&mut tentative[span.clone()])
            .zip(&mut lost[span.clone()]);
        for ((((was, settled), tentative), lost), (&open, &v)) in
            grids_row.zip(open.iter().zip(old))
        {
            *was = v;
            // Kept distances are settled already: −∞ in `tentative` like closed cells.
            *tentative = if open & !v.is_finite() {
                f32::INFINITY
            } else {
                f32::NEG_INFINITY
            };
            *settled = if open { v } else { f32::INFINITY };
            *lost = !open & v.is_finite();
        }
        for (i, &lost) in lost[span.clone()].iter().enumerate() {
            if lost {
                queue.push(span.start + i);
            }
        }
    }
    // One cell around the bounds, clamped to the grid.
    let (near_rows, near_cols) = (
        rows.start.saturating_sub(1)..(rows.end + 1).min(depth),
        cols.start.saturating_sub(1)..(cols.end + 1).min(width),
    );
    for j in near_rows.clone() {
        let cells = j * width + near_cols.start..j * width + near_cols.end;
        let gained = after[cells.clone()].iter().zip(&before[cells]);
        for (i, (&a, &b)) in gained.enumerate() {
            // Rarely true; `&&` would branch on the passable pattern.
            if a & !b {
                let kp = (j + PAD) * stride + near_cols.start + i + PAD;
                if [kp - 1, kp + 1, kp - stride, kp + stride]
                    .iter()
                    .any(|&m| was[m].is_finite())
                {
                    return false;
                }
            }
        }
    }
    // Cells downstream of a lost one: y took x as its upwind neighbour on an axis (the
    // smaller of its two there, ties to the lower index as `update` breaks them), or as the
    // second cell of a second-order term through that neighbour.
    let anchor = |y: usize, step: usize| {
        if was[y + step] < was[y - step] {
            y + step
        } else {
            y - step
        }
    };
    while let Some(x) = queue.pop() {
        for step in [1, stride] {
            for (y, y2) in [
                (x - step, x.wrapping_sub(2 * step)),
                (x + step, x + 2 * step),
            ] {
                if !lost[y] && was[y].is_finite() && was[y] > was[x] && anchor(y, step) == x {
                    lost[y] = true;
                    settled[y] = f32::INFINITY;
                    tentative[y] = f32::INFINITY;
                    queue.push(y);
                }
                if y2 < n
                    && !lost[y2]
                    && was[y2].is_finite()
                    && was[y2] > was[x]
                    && anchor(y2, step) == y
                    && was[x] <= was[y]
                {
                    lost[y2] = true;
                    settled[y2] = f32::INFINITY;
                    tentative[y2] = f32::INFINITY;
                    queue.push(y2);
                }
            }
        }
    }
    // The new front: every open cell next to a kept distance, found branch-free a row at a
    // time (the pattern follows the map) and queued in index order.
    let mut front = BucketFront::new(h);
    let span = near_cols.len();
    let mut on_front = vec![false; span];
    for j in near_rows.start + PAD..near_rows.end + PAD {
        let row = j * stride + PAD + near_cols.start;
        let near = |k: usize| &settled[k..k + span];
        let cells = tentative[row..row + span]
            .iter()
            .zip(near(row - 1).iter().zip(near(row + 1)))
            .zip(near(row - stride).iter().zip(near(row + stride)));
        for (f, ((&t, (&l, &r)), (&u, &d))) in on_front.iter_mut().zip(cells) {
            // Open and not kept: tentative +∞.
            let kept_next = (l < f32::INFINITY) | (r < f32::INFINITY);
            *f = (t == f32::INFINITY) & (kept_next | (u < f32::INFINITY) | (d < f32::INFINITY));
        }
        for (i, _) in on_front.iter().enumerate().filter(|(_, f)| **f) {
            let v = update(stride, h, &settled, row + i);
            tentative[row + i] = v;
            front.push(v, row + i);
        }
    }
    let mut stop = Stop::of(until, width);
    if let Some((cell, margin)) = stop.past
        && settled[cell].is_finite()
    {
        stop.limit = settled[cell] + margin;
    }
    settle(&mut front, stride, h, settled, tentative, None, stop);
    unpad(settled, width, depth, field);
    true
}

/// The padded grids of a march or a repair, kept per thread from one to the next: a partial
/// march then pays for filling them, not for fresh pages (a 480² window's grid is 0.9 MB).
#[derive(Default)]
struct Grids {
    tentative: Vec<f32>,
    settled: Vec<f32>,
    /// A march's padded gains, a repair's old distances.
    extra: Vec<f32>,
    /// A repair's lost cells.
    lost: Vec<bool>,
}

thread_local! {
    static GRIDS: std::cell::RefCell<Grids> = std::cell::RefCell::new(Grids::default());
}

/// Grids kept past this many cells are given back after use (imported scenes' large grids).
const KEPT_GRID_CELLS: usize = 1 << 22;

/// Runs `f` on this thread's grids (fresh ones if they are lent already).
fn with_grids<T>(f: impl FnOnce(&mut Grids) -> T) -> T {
    GRIDS.with(|cell| match cell.try_borrow_mut() {
        Ok(mut grids) => {
            let out = f(&mut grids);
            if grids.settled.capacity() > KEPT_GRID_CELLS {
                *grids = Grids::default();
            }
            out
        }
        Err(_) => f(&mut Grids::default()),
    })
}

/// `v` holding `n` copies of `x`.
fn filled<T: Copy>(v: &mut Vec<T>, n: usize, x: T) -> &mut [T] {
    v.clear();
    v.resize(n, x);
    v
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
    for &(k, d) in seeds {
        if passable[k] && d < values[k] {
            values[k] = d;
        }
    }
    let mut front = BucketFront::new(h);
    march(
        &mut front,
        width,
        depth,
        h,
        |m| passable[m],
        &mut values,
        None,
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
            &mut HeapFront::default(),
            nav.width,
            nav.depth,
            nav.cell_m,
            |m| nav.navigable[m],
            &mut values,
            Some(&mut label),
            Until::Done,
        );
        DistanceField {
            values,
            nearest_source: label,
        }
    }

    /// Geodesic distance at a world point (m): bilinear over navigable cells; off the grid the
    /// nearest navigable cell within 0.1 m; else +∞ (docs/TASK.md §2.3).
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

    /// A 120 × 100 room with two walls, the seed in one corner.
    fn rooms() -> (usize, usize, Vec<bool>, Vec<(usize, f32)>) {
        let (w, d) = (120usize, 100usize);
        let mut pass = vec![true; w * d];
        for j in 0..d {
            for i in 0..w {
                if (i == 40 && j < 70) || (j == 50 && (60..115).contains(&i)) {
                    pass[j * w + i] = false;
                }
            }
        }
        (w, d, pass, vec![(5 * w + 5, 0.0)])
    }

    #[test]
    fn the_untidy_front_stays_within_a_tenth_of_a_cell_of_the_exact_order() {
        let (w, d, pass, seeds) = rooms();
        let fast = march_from(w, d, 1.0, &pass, &seeds, Until::Done);
        let mut exact = vec![f32::INFINITY; w * d];
        exact[seeds[0].0] = 0.0;
        let mut label = vec![u32::MAX; w * d];
        march(
            &mut HeapFront::default(),
            w,
            d,
            1.0,
            |k| pass[k],
            &mut exact,
            Some(&mut label),
            Until::Done,
        );
        for k in 0..w * d {
            assert_eq!(fast[k].is_finite(), exact[k].is_finite(), "cell {k}");
            if exact[k].is_finite() {
                assert!(
                    (fast[k] - exact[k]).abs() < 0.1,
                    "cell {k}: {} vs {}",
                    fast[k],
                    exact[k]
                );
            }
        }
    }

    #[test]
    fn each_cell_takes_the_label_of_the_source_its_distance_came_from() {
        // Two sources either side of a wall with a gap at its far end: their fronts meet
        // along a bent line, where a label copied from the cell just settled leaked across.
        let (w, d) = (60usize, 40usize);
        let pass: Vec<bool> = (0..w * d).map(|k| !(k % w == 30 && k / w < 30)).collect();
        let sources = [5 * w + 10, 20 * w + 50];
        let exact = |seeds: &[usize], label: Option<&mut [u32]>| {
            let mut values = vec![f32::INFINITY; w * d];
            for &k in seeds {
                values[k] = 0.0;
            }
            march(
                &mut HeapFront::default(),
                w,
                d,
                1.0,
                |k| pass[k],
                &mut values,
                label,
                Until::Done,
            );
            values
        };
        let single: Vec<Vec<f32>> = sources.iter().map(|&k| exact(&[k], None)).collect();
        let mut label = vec![u32::MAX; w * d];
        for (i, &k) in sources.iter().enumerate() {
            label[k] = i as u32;
        }
        let both = exact(&sources, Some(&mut label));
        let mut decided = 0;
        for k in (0..w * d).filter(|&k| pass[k]) {
            // Where the fronts meet, one update mixes both: up to a fifth of a cell less.
            assert!(
                (both[k] - single[0][k].min(single[1][k])).abs() < 0.25,
                "cell {k}: {} {} {}",
                both[k],
                single[0][k],
                single[1][k]
            );
            // Within half a cell of the meeting line either label is right.
            if (single[0][k] - single[1][k]).abs() > 0.5 {
                let nearest = if single[0][k] < single[1][k] { 0 } else { 1 };
                assert_eq!(label[k], nearest, "cell ({}, {})", k % w, k / w);
                decided += 1;
            }
        }
        assert!(decided > 2000, "{decided} cells checked");
    }

    /// The argmax of `gain · exp(−d / decay)` over a field, the lower index of equals.
    fn discounted_argmax(gain: &[f32], field: &[f32], decay: f32) -> Option<usize> {
        let mut best: Option<(usize, f32)> = None;
        for k in 0..gain.len() {
            let v = gain[k] * (-field[k] / decay).exp();
            if v > 0.0 && best.is_none_or(|(_, b)| v > b) {
                best = Some((k, v));
            }
        }
        best.map(|(k, _)| k)
    }

    #[test]
    fn a_discounted_march_settles_what_the_whole_one_does_and_finds_the_same_argmax() {
        let (w, d, pass, seeds) = rooms();
        let whole = march_from(w, d, 1.0, &pass, &seeds, Until::Done);
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut stopped_early = 0;
        for case in 0..40 {
            // Gains like a prediction: small almost everywhere, a few high patches, zero on
            // a block (explored); plateaus of equal gains for ties.
            let gain: Vec<f32> = (0..w * d)
                .map(|k| match (k % w, k / w, case % 4) {
                    (i, j, _) if i < 30 && j < 30 => 0.0,
                    (_, _, 0) => 0.25,
                    (i, j, _) if (i / 10 + j / 10) % 7 == case % 7 => 0.5 + 0.5 * uniform(),
                    _ => 0.05 * uniform(),
                })
                .collect();
            let decay = [5.0, 30.0, 100.0, 400.0][case % 4];
            let until = Until::Discounted { gain: &gain, decay };
            let part = march_from(w, d, 1.0, &pass, &seeds, until);
            for k in 0..w * d {
                assert!(
                    part[k].is_infinite() || part[k].to_bits() == whole[k].to_bits(),
                    "case {case}, cell {k}: {} against {}",
                    part[k],
                    whole[k]
                );
            }
            assert_eq!(
                discounted_argmax(&gain, &part, decay),
                discounted_argmax(&gain, &whole, decay),
                "case {case}"
            );
            stopped_early += usize::from(
                part.iter().filter(|v| v.is_finite()).count()
                    < whole.iter().filter(|v| v.is_finite()).count(),
            );
        }
        assert!(
            stopped_early >= 20,
            "only {stopped_early} of 40 marches stopped early"
        );
        // Cluttered grids, seeds anywhere, smooth gains with peaks near and far: the tiles'
        // straight-line bound decides where these stop.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        for case in 0..24 {
            let (w, d) = (150usize, 120usize);
            let (pass, seed) = cluttered(w, d, [0.0, 0.1, 0.3][case % 3], &mut state);
            let peaks: Vec<(f32, f32, f32)> = (0..4)
                .map(|_| (uniform() * w as f32, uniform() * d as f32, uniform()))
                .collect();
            let gain: Vec<f32> = (0..w * d)
                .map(|k| {
                    let (i, j) = ((k % w) as f32, (k / w) as f32);
                    let sum: f32 = peaks
                        .iter()
                        .map(|&(pi, pj, a)| {
                            4.0 * a * (-((i - pi).powi(2) + (j - pj).powi(2)) / 800.0).exp()
                        })
                        .sum();
                    1.0 / (1.0 + (2.0 - sum).exp())
                })
                .collect();
            let decay = [20.0, 100.0, 300.0][case % 3];
            let seeds = [(seed, 0.0)];
            let whole = march_from(w, d, 1.0, &pass, &seeds, Until::Done);
            let until = Until::Discounted { gain: &gain, decay };
            let part = march_from(w, d, 1.0, &pass, &seeds, until);
            for k in 0..w * d {
                assert!(
                    part[k].is_infinite() || part[k].to_bits() == whole[k].to_bits(),
                    "cluttered case {case}, cell {k}"
                );
            }
            assert_eq!(
                discounted_argmax(&gain, &part, decay),
                discounted_argmax(&gain, &whole, decay),
                "cluttered case {case}"
            );
        }
    }

    /// A `w × d` grid with a share `density` of its cells blocked at random, and an open seed.
    fn cluttered(w: usize, d: usize, density: f32, state: &mut u64) -> (Vec<bool>, usize) {
        let mut uniform = || {
            *state ^= *state << 13;
            *state ^= *state >> 7;
            *state ^= *state << 17;
            (*state >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut pass: Vec<bool> = (0..w * d).map(|_| uniform() >= density).collect();
        let seed = ((uniform() * (w * d) as f32) as usize).min(w * d - 1);
        pass[seed] = true;
        (pass, seed)
    }

    #[test]
    fn marched_distances_never_fall_below_the_straight_line() {
        // `Until::Discounted`'s tiles take the straight line as a lower bound.
        let (w, d, pass, seeds) = rooms();
        let mut grids = vec![(w, d, pass, seeds[0].0)];
        let mut state = 0x1234_5678_9abc_def1u64;
        for density in [0.0, 0.05, 0.2, 0.35] {
            let (pass, seed) = cluttered(200, 150, density, &mut state);
            grids.push((200, 150, pass, seed));
        }
        for (g, (w, d, pass, seed)) in grids.into_iter().enumerate() {
            let field = march_from(w, d, 0.5, &pass, &[(seed, 0.0)], Until::Done);
            let (si, sj) = ((seed % w) as f32, (seed / w) as f32);
            for (k, &t) in field.iter().enumerate().filter(|(_, t)| t.is_finite()) {
                let (i, j) = ((k % w) as f32, (k / w) as f32);
                let straight = 0.5 * (i - si).hypot(j - sj);
                assert!(t >= straight - 1e-4, "grid {g}, cell {k}: {t} < {straight}");
            }
        }
    }

    #[test]
    fn a_far_high_gain_the_discount_rules_out_does_not_hold_the_march_back() {
        // Gain 0.3 around the seed, 0.9 in a far corner 7.5 decays away: 0.9·e^−1.5 = 0.20
        // cannot beat 0.3 near the seed, so the march stops next to it. One bound for the whole
        // grid (0.9) would march out to 100·ln 3 = 110 cells.
        let (w, d) = (200usize, 200usize);
        let pass = vec![true; w * d];
        let seed = 100 * w + 20;
        let gain: Vec<f32> = (0..w * d)
            .map(|k| if k % w > 190 && k / w > 190 { 0.9 } else { 0.3 })
            .collect();
        let until = Until::Discounted {
            gain: &gain,
            decay: 100.0,
        };
        let part = march_from(w, d, 1.0, &pass, &[(seed, 0.0)], until);
        let settled = part.iter().filter(|t| t.is_finite()).count();
        assert!(settled < 100, "{settled} cells settled");
        let whole = march_from(w, d, 1.0, &pass, &[(seed, 0.0)], Until::Done);
        assert_eq!(
            discounted_argmax(&gain, &part, 100.0),
            discounted_argmax(&gain, &whole, 100.0)
        );
    }

    #[test]
    fn a_repair_scans_only_the_bounds_of_the_old_distances() {
        let (w, d) = (12usize, 9usize);
        let mut field = vec![f32::INFINITY; w * d];
        assert_eq!(finite_bounds(w, d, &field), None);
        // No distance: nothing to repair, whatever the masks.
        let (open, closed) = (vec![true; w * d], vec![false; w * d]);
        assert!(repair_field(
            w,
            d,
            1.0,
            &closed,
            &open,
            &mut field,
            Until::Done
        ));
        assert!(field.iter().all(|v| v.is_infinite()));
        field[2 * w + 7] = 1.0;
        field[5 * w + 3] = 2.0;
        field[5 * w + 11] = 3.0;
        assert_eq!(finite_bounds(w, d, &field), Some((2..6, 3..12)));
    }

    #[test]
    fn a_repair_looks_one_cell_past_the_old_distances() {
        // A corridor along the middle of three rows, marched from its west end to 2 past x = 5.
        let (w, d) = (20usize, 3usize);
        let pass: Vec<bool> = (0..w * d).map(|k| k / w == 1).collect();
        let past = |margin| Until::Past {
            cell: w + 5,
            margin,
        };
        let field = march_from(w, d, 1.0, &pass, &[(w, 0.0)], past(2.0));
        assert!(field[w + 7].is_finite() && field[w + 8].is_infinite());
        // Marched further, the repair starts from the open cell beyond the last distance.
        let mut further = field.clone();
        assert!(repair_field(
            w,
            d,
            1.0,
            &pass,
            &pass,
            &mut further,
            past(6.0)
        ));
        for i in 0..=11 {
            assert_eq!(further[w + i], i as f32, "cell {i}");
        }
        // A cell gained beside a distance, in a row with none, could shorten paths.
        let mut gained = pass.clone();
        gained[3] = true;
        let mut kept = field.clone();
        assert!(!repair_field(
            w,
            d,
            1.0,
            &pass,
            &gained,
            &mut kept,
            past(2.0)
        ));
        assert_eq!(kept, field);
    }

    #[test]
    fn a_repaired_field_matches_a_fresh_march_after_cells_are_lost() {
        let (w, d, before, seeds) = rooms();
        let agent = 80 * w + 100;
        let until = Until::Past {
            cell: agent,
            margin: 10.0,
        };
        let mut field = march_from(w, d, 1.0, &before, &seeds, until);
        // A new wall across the agent's way round the first one, and a lost cell behind it.
        let mut after = before.clone();
        for j in 60..100 {
            after[j * w + 55] = false;
        }
        after[10 * w + 10] = false;
        assert!(repair_field(w, d, 1.0, &before, &after, &mut field, until));
        let fresh = march_from(w, d, 1.0, &after, &seeds, until);
        assert!(fresh[agent] > 100.0 && fresh[agent].is_finite());
        let mut worst: f32 = 0.0;
        for k in 0..w * d {
            // Both fields hold every cell up to the fresh march's stop.
            if fresh[k].is_finite() && fresh[k] <= fresh[agent] + 10.0 {
                assert!(field[k].is_finite(), "cell {k} lost");
                worst = worst.max((field[k] - fresh[k]).abs());
            }
            if !after[k] {
                assert!(field[k].is_infinite(), "blocked cell {k} kept a distance");
            }
        }
        assert!(worst < 0.1, "worst difference {worst} cells");
        // A cell gained next to a distance could shorten paths: no repair.
        let mut gained = after.clone();
        gained[60 * w + 55] = true;
        assert!(!repair_field(w, d, 1.0, &after, &gained, &mut field, until));
    }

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
