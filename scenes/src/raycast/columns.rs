//! Column-coherent primary rays for level frames (docs/ARCHITECTURE.md "The renderer").
//!
//! At pitch 0 every image column is a vertical plane through the eye, and every solid is a box
//! standing upright (yaw-rotated only). So a column is one 2-D ray against the boxes'
//! footprints — an interval of its parameter `s` per box, with the box's height range — and
//! each row of the column is a line of slope `m` through those intervals. The candidate boxes
//! of a column come from projecting every footprint onto the image once per frame, ordered by
//! their distance from the eye, so a row stops looking as soon as the next box is farther than
//! its best hit.
//!
//! The column analysis only *chooses* the box: its distance is then cast exactly as the
//! reference does (the same parry slab test on the same ray, so the same `f32`), and the pixel
//! goes to the reference BVH whenever the choice is not certain — another box within a
//! margin of the hit (ties, corners, touching boxes), a grazing hit, or no candidate. So the
//! frame is the reference frame, pixel for pixel.

use std::cell::RefCell;

use glam::{Vec2, Vec3};

use super::{FrameCamera, Prim, RayCaster};

/// Padding of every box for the column analysis (m): far above the analysis' rounding
/// (≈ 1e-6 m at house scale), so a box the exact test could hit is never left out.
const PAD_M: f32 = 1e-4;
/// Another box whose padded hit is within this of the chosen one's exact hit sends the pixel
/// to the reference (in units of `s`, ≈ m; plus a relative part for far hits).
const MARGIN_ABS: f32 = 4e-4;
const MARGIN_REL: f32 = 1e-5;
/// A chosen hit whose padded interval inside the box is shorter than this is a graze (the
/// reference's world-box pre-test may round it away): the reference decides.
const GRAZE_S: f32 = 1e-3;
/// Corners closer to the camera plane than this (m) make a box span every column.
const NEAR_PLANE_M: f32 = 1e-3;

/// A box's part in a column: the lower bound of `s0` the column's candidates are ordered by,
/// where the column's 2-D ray is inside its padded footprint (`s0..s1`, in the column's ray
/// parameter), and its padded height range relative to the eye (m).
#[derive(Clone, Copy)]
struct Span {
    key: f32,
    s0: f32,
    s1: f32,
    dy0: f32,
    dy1: f32,
    prim: u32,
}

/// Per-thread buffers of the column caster (reused from frame to frame).
#[derive(Default)]
struct Scratch {
    /// Candidate boxes `(distance from the eye to the padded footprint (m), prim)`, nearest
    /// first.
    order: Vec<(f32, u32)>,
    /// Column range of each candidate, in `order`'s order.
    ranges: Vec<(u32, u32)>,
    /// Per column, where its candidates start in `cells` (prefix sums, `width + 1`).
    starts: Vec<u32>,
    /// Candidates of every column, column after column, nearest first: `(distance, prim)`.
    cells: Vec<(f32, u32)>,
    /// The current column's spans, nearest candidate first (candidates it misses left out).
    spans: Vec<Span>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

impl RayCaster {
    /// Casts a level frame (`camera.pitch == 0`) column by column; `pixel(k, dir, hit)` as
    /// [`RayCaster::cast_frame`].
    pub(super) fn cast_level_frame(
        &self,
        camera: &FrameCamera,
        max_m: f32,
        pixel: &mut impl FnMut(usize, Vec3, Option<(u32, f32)>),
    ) {
        SCRATCH.with(|s| self.cast_columns(camera, max_m, pixel, &mut s.borrow_mut()));
    }

    fn cast_columns(
        &self,
        camera: &FrameCamera,
        max_m: f32,
        pixel: &mut impl FnMut(usize, Vec3, Option<(u32, f32)>),
        scratch: &mut Scratch,
    ) {
        let (right, up, forward) = camera.basis();
        let (w, h) = (camera.width as usize, camera.height as usize);
        let (f, cx, cy) = camera.intrinsics();
        let eye = camera.eye;
        let eye2 = Vec2::new(eye.x, eye.z);
        self.bucket_by_column(camera, scratch);
        let Scratch {
            starts,
            cells,
            spans,
            ..
        } = scratch;
        for u in 0..w {
            let x = (u as f32 + 0.5 - cx) / f;
            // The horizontal part of every ray of this column (exactly: up has no x, z).
            let g = forward + right * x;
            let g2 = Vec2::new(g.x, g.z);
            let g_len = g2.length();
            spans.clear();
            for &(d, prim) in &cells[starts[u] as usize..starts[u + 1] as usize] {
                let p = &self.prims[prim as usize];
                if let Some(span) = p.column_span(eye2, g2, (d / g_len, eye.y), prim) {
                    spans.push(span);
                }
            }
            for v in 0..h {
                let y = (cy - (v as f32 + 0.5)) / f;
                let dir_raw = forward + right * x + up * y;
                // `normalize` is exactly this; the length is needed below.
                let len = dir_raw.length();
                let dir = dir_raw * (1.0 / len);
                let hit = self
                    .resolve_row(spans, up.y * y, (eye, dir, len), max_m)
                    .or_else(|| self.cast_distance(eye, dir, max_m));
                pixel(v * w + u, dir, hit);
            }
        }
    }

    /// The hit of one row of slope `slope` (height per unit `s`) from the column's spans, or
    /// `None` when the reference must decide (uncertain, or nothing hit).
    #[inline]
    fn resolve_row(
        &self,
        spans: &[Span],
        slope: f32,
        (eye, dir, dir_len): (Vec3, Vec3, f32),
        max_m: f32,
    ) -> Option<(u32, f32)> {
        let flat = slope == 0.0;
        let inv = if flat { 0.0 } else { 1.0 / slope };
        // Where the row's line is inside a span's rectangle, `(lo, hi)` in `s`.
        let hit = |sp: &Span| -> Option<(f32, f32)> {
            let (lo, hi) = if flat {
                if sp.dy0 > 0.0 || sp.dy1 < 0.0 {
                    return None;
                }
                (sp.s0, sp.s1)
            } else {
                let (a, b) = (sp.dy0 * inv, sp.dy1 * inv);
                let (a, b) = if inv > 0.0 { (a, b) } else { (b, a) };
                (sp.s0.max(a), sp.s1.min(b))
            };
            (lo <= hi && hi >= 0.0).then_some((lo.max(0.0), hi))
        };
        // The nearest padded hit, and the nearest of the others seen on the way.
        let (mut best, mut second) = (f32::INFINITY, f32::INFINITY);
        let (mut best_at, mut best_len) = (usize::MAX, 0.0);
        let mut stop = spans.len();
        for (i, sp) in spans.iter().enumerate() {
            // Later spans start no nearer than this one's key.
            if sp.key > best {
                stop = i;
                break;
            }
            if let Some((lo, hi)) = hit(sp) {
                if lo < best {
                    second = best;
                    (best, best_at, best_len) = (lo, i, hi - lo);
                } else {
                    second = second.min(lo);
                }
            }
        }
        if best_at == usize::MAX || best_len < GRAZE_S {
            return None;
        }
        let chosen = spans[best_at].prim;
        let t = self.prims[chosen as usize].cast(eye, dir, max_m)?;
        // No other box may come within the margin of the exact hit.
        let s = t / dir_len;
        let bound = s + MARGIN_ABS + MARGIN_REL * s;
        if second <= bound {
            return None;
        }
        for sp in &spans[stop..] {
            if sp.key > bound {
                break;
            }
            if hit(sp).is_some_and(|(lo, _)| lo <= bound) {
                return None;
            }
        }
        Some((chosen, t))
    }

    /// Sorts the boxes a frame can see by distance and lists each column's candidates.
    fn bucket_by_column(&self, camera: &FrameCamera, scratch: &mut Scratch) {
        let (right, _, forward) = camera.basis();
        let (w, (f, cx, _)) = (camera.width as usize, camera.intrinsics());
        let eye2 = Vec2::new(camera.eye.x, camera.eye.z);
        let (fwd2, right2) = (Vec2::new(forward.x, forward.z), Vec2::new(right.x, right.z));
        let Scratch {
            order,
            ranges,
            starts,
            cells,
            ..
        } = scratch;
        order.clear();
        for (i, p) in self.prims.iter().enumerate() {
            order.push((p.footprint_distance(eye2), i as u32));
        }
        order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        ranges.clear();
        starts.clear();
        starts.resize(w + 1, 0);
        let mut kept = 0;
        for k in 0..order.len() {
            let p = &self.prims[order[k].1 as usize];
            let Some((lo, hi)) = p.column_range(eye2, (fwd2, right2), (f, cx), w) else {
                continue;
            };
            order[kept] = order[k];
            kept += 1;
            ranges.push((lo, hi));
            for c in &mut starts[lo as usize + 1..=hi as usize + 1] {
                *c += 1;
            }
        }
        order.truncate(kept);
        for u in 0..w {
            starts[u + 1] += starts[u];
        }
        cells.clear();
        cells.resize(starts[w] as usize, (0.0, 0));
        let mut fill: Vec<u32> = starts[..w].to_vec();
        for (&(d, prim), &(lo, hi)) in order.iter().zip(ranges.iter()) {
            for u in lo as usize..=hi as usize {
                cells[fill[u] as usize] = (d, prim);
                fill[u] += 1;
            }
        }
    }
}

impl Prim {
    /// World → local on the floor plane (the yaw inverse, as [`Prim::local_ray`]).
    fn local_xz(&self, v: Vec2) -> Vec2 {
        Vec2::new(
            self.cos * v.x - self.sin * v.y,
            self.sin * v.x + self.cos * v.y,
        )
    }

    /// Distance on the floor plane from `eye` to the padded footprint (m, 0 inside).
    fn footprint_distance(&self, eye: Vec2) -> f32 {
        let l = self.local_xz(eye - Vec2::new(self.centre.x, self.centre.z));
        let half = Vec2::new(self.local.maxs.x, self.local.maxs.z) + PAD_M;
        (l.abs() - half).max(Vec2::ZERO).length()
    }

    /// The image columns the padded footprint can cover, `None` when it is behind the camera
    /// or outside the image; `(forward, right)` are the camera's axes on the floor plane.
    fn column_range(
        &self,
        eye: Vec2,
        (forward, right): (Vec2, Vec2),
        (f, cx): (f32, f32),
        width: usize,
    ) -> Option<(u32, u32)> {
        let half = Vec2::new(self.local.maxs.x, self.local.maxs.z) + PAD_M;
        let c = Vec2::new(self.centre.x, self.centre.z) - eye;
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        let (mut nearest, mut farthest) = (f32::INFINITY, f32::NEG_INFINITY);
        for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let l = Vec2::new(sx * half.x, sz * half.y);
            // Local → world: the transpose of `local_xz`.
            let p = c + Vec2::new(
                self.cos * l.x + self.sin * l.y,
                -self.sin * l.x + self.cos * l.y,
            );
            let (z, x) = (p.dot(forward), p.dot(right));
            nearest = nearest.min(z);
            farthest = farthest.max(z);
            if z > NEAR_PLANE_M {
                lo = lo.min(x / z);
                hi = hi.max(x / z);
            }
        }
        if farthest <= 0.0 {
            return None;
        }
        let last = width as f32 - 1.0;
        let (u0, u1) = if nearest <= NEAR_PLANE_M {
            (0.0, last)
        } else {
            (
                (f * lo + cx - 0.5).floor() - 1.0,
                (f * hi + cx - 0.5).ceil() + 1.0,
            )
        };
        if u1 < 0.0 || u0 > last {
            return None;
        }
        Some((u0.max(0.0) as u32, u1.min(last) as u32))
    }

    /// The column's 2-D ray `eye + g s` through the padded footprint, with the padded
    /// height range above `eye_y`; `None` when it misses.
    fn column_span(&self, eye: Vec2, g: Vec2, (key, eye_y): (f32, f32), prim: u32) -> Option<Span> {
        let o = self.local_xz(eye - Vec2::new(self.centre.x, self.centre.z));
        let d = self.local_xz(g);
        let half = Vec2::new(self.local.maxs.x, self.local.maxs.z) + PAD_M;
        let (mut s0, mut s1) = (0.0f32, f32::INFINITY);
        for (o, d, h) in [(o.x, d.x, half.x), (o.y, d.y, half.y)] {
            if d == 0.0 {
                if o.abs() > h {
                    return None;
                }
            } else {
                let (a, b) = ((-h - o) / d, (h - o) / d);
                let (a, b) = if a > b { (b, a) } else { (a, b) };
                s0 = s0.max(a);
                s1 = s1.min(b);
            }
        }
        let y = self.centre.y;
        let hy = self.local.maxs.y + PAD_M;
        (s0 <= s1).then_some(Span {
            key,
            s0,
            s1,
            dy0: y - hy - eye_y,
            dy1: y + hy - eye_y,
            prim,
        })
    }
}
