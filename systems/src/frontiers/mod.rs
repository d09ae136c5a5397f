//! Map: frontier clusters between explored free space and unexplored space (docs/METHODS.md §1.4,
//! ferret default). The frontier cells are kept as a layer; a map change re-derives the cells
//! within the filters' reach of it and re-clusters only the clusters that touch them.

use std::collections::VecDeque;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::Stepping;
use ferret_components::grid::{BitWindow, Cell, GridFrame, GridWindow, TiledGrid};
use ferret_components::maps::{
    ExploredMap, FrontierCluster, FrontierConfig, Frontiers, MapChanges, MapFrame, ObstacleMap,
};
use glam::Vec2;

use crate::schedule::{MapSet, Step, agent_batches};

/// Adds the frontier system after mapping.
pub struct FrontierPlugin;

impl Plugin for FrontierPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Step, extract_frontiers.in_set(MapSet::Derive));
    }
}

/// What `extract_frontiers` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct ExtractFrontiersQuery {
    frame: &'static MapFrame,
    explored: &'static ExploredMap,
    obstacle: &'static ObstacleMap,
    changes: &'static MapChanges,
    config: &'static FrontierConfig,
    frontiers: &'static mut Frontiers,
}

/// Updates an agent's frontiers around what its maps changed this step (Map set, after
/// projection).
pub fn extract_frontiers(mut agents: Query<ExtractFrontiersQuery, Stepping>) {
    agents
        .par_iter_mut()
        .batching_strategy(agent_batches())
        .for_each(
            |ExtractFrontiersQueryItem {
                 frame,
                 explored,
                 obstacle,
                 changes,
                 config,
                 mut frontiers,
             }| {
                if changes.cells == 0 {
                    return;
                }
                let changed = changes.bounds.window();
                update_frontiers(
                    &mut frontiers,
                    &explored.0,
                    &obstacle.0,
                    &frame.0,
                    changed,
                    config,
                );
            },
        );
}

/// How far (cells) a changed cell can move the frontier test: an explored cell through the
/// closing (dilation then erosion) and the 4-neighbour check, an obstacle through its dilation.
fn reach(config: &FrontierConfig) -> i32 {
    (2 * (config.close_explored / 2) + 1).max(config.dilate_obstacle / 2)
}

/// `w` grown by `k` cells on every side.
fn grown(w: GridWindow, k: i32) -> GridWindow {
    GridWindow {
        r0: w.r0 - k,
        c0: w.c0 - k,
        rows: w.rows + 2 * k,
        cols: w.cols + 2 * k,
    }
}

/// Re-derives the frontier cells of `changed` (grown by the filters' reach) and the clusters
/// that touch them; clusters elsewhere are kept as they are.
pub fn update_frontiers(
    frontiers: &mut Frontiers,
    explored: &TiledGrid<bool>,
    obstacle: &TiledGrid<bool>,
    frame: &GridFrame,
    changed: GridWindow,
    config: &FrontierConfig,
) {
    let dirty = grown(changed, reach(config));
    let mask = frontier_mask(explored, obstacle, dirty, config);
    let mut seeds = Vec::new();
    mask.for_each_set(|k| seeds.push(dirty.cell(k)));
    // The layer's cells that changed: the words' differences.
    let before = frontiers.layer.bit_window(&dirty);
    for (k, (&m, &was)) in mask.words.iter().zip(&before.words).enumerate() {
        let (r, j) = (k / mask.stride, k % mask.stride);
        let mut diff = m ^ was;
        while diff != 0 {
            let b = diff.trailing_zeros();
            diff &= diff - 1;
            let cell = Cell::new(dirty.r0 + r as i32, dirty.c0 + 64 * j as i32 + b as i32);
            frontiers.layer.set(cell, m >> b & 1 == 1);
        }
    }
    // A cluster with a cell next to the dirty window may have been cut or joined there.
    let touch = grown(dirty, 1);
    let (cut, kept): (Vec<_>, Vec<_>) = std::mem::take(&mut frontiers.clusters)
        .into_iter()
        .partition(|f| f.members.iter().any(|&c| touch.contains(c)));
    frontiers.clusters = kept;
    seeds.extend(cut.into_iter().flat_map(|f| f.members));
    seeds.sort_unstable();
    seeds.dedup();
    // The old members outside the dirty window are unchanged, and were not 8-adjacent to a
    // kept cluster, so the flood below never leaves the seeds' bounds grown by one.
    if let Some(area) = bounds_of(&seeds) {
        let area = grown(area, 1);
        let layer = frontiers.layer.dense(&area);
        let mut seen = vec![false; area.area()];
        for &s in &seeds {
            let Some(start) = area.index(s) else { continue };
            if !layer[start] || seen[start] {
                continue;
            }
            let members = flood8(&layer, &mut seen, area, start);
            if members.len() as u32 >= config.min_cells {
                frontiers.clusters.push(cluster_of(members, frame));
            }
        }
    }
    frontiers
        .clusters
        .sort_by(|a, b| b.cells.cmp(&a.cells).then(a.waypoint.cmp(&b.waypoint)));
    frontiers.recomputed += 1;
}

/// Frontier clusters of the explored and obstacle layers over a window, from scratch.
pub fn frontier_clusters(
    explored: &TiledGrid<bool>,
    obstacle: &TiledGrid<bool>,
    frame: &GridFrame,
    window: GridWindow,
    config: &FrontierConfig,
) -> Vec<FrontierCluster> {
    let mut frontiers = Frontiers::default();
    update_frontiers(&mut frontiers, explored, obstacle, frame, window, config);
    frontiers.clusters
}

/// The bounding window of some cells.
fn bounds_of(cells: &[Cell]) -> Option<GridWindow> {
    let first = cells.first()?;
    let (mut r0, mut r1, mut c0, mut c1) = (first.r, first.r, first.c, first.c);
    for c in cells {
        (r0, r1, c0, c1) = (r0.min(c.r), r1.max(c.r), c0.min(c.c), c1.max(c.c));
    }
    Some(GridWindow {
        r0,
        c0,
        rows: r1 - r0 + 1,
        cols: c1 - c0 + 1,
    })
}

/// Frontier cells of a window: free explored cells (after closing the explored layer and
/// removing dilated obstacles) with a 4-neighbour outside the closed explored set. The
/// filters run on the window grown by their reach, so every cell of it is exact.
pub fn frontier_mask(
    explored: &TiledGrid<bool>,
    obstacle: &TiledGrid<bool>,
    window: GridWindow,
    config: &FrontierConfig,
) -> BitWindow {
    let mut out = BitWindow::new(window);
    if window.rows <= 0 || window.cols <= 0 {
        return out;
    }
    let pad = reach(config);
    let w = grown(window, pad);
    let dilated = box_filter(&explored.bit_window(&w), config.close_explored, true);
    let closed = box_filter(&dilated, config.close_explored, false);
    let blocked = box_filter(&obstacle.bit_window(&w), config.dilate_obstacle, true);
    // Per row of the grown window (the padding keeps every 4-neighbour inside it), then
    // shifted down to the window's columns.
    let pad = pad as usize;
    let mut frontier = vec![0u64; closed.stride];
    for r in 0..window.rows as usize {
        let row = r + pad;
        let (here, above, below) = (closed.row(row), closed.row(row - 1), closed.row(row + 1));
        let blocked = blocked.row(row);
        for (j, f) in frontier.iter_mut().enumerate() {
            let open_next = !shifted(here, 1, j) | !shifted(here, -1, j) | !above[j] | !below[j];
            *f = here[j] & !blocked[j] & open_next;
        }
        for j in 0..out.stride {
            out.words[r * out.stride + j] = shifted(&frontier, -(pad as i32), j) & out.word_mask(j);
        }
    }
    out
}

/// Word `j` of a row of words shifted by `s` cells towards higher columns (`s` < 0: lower);
/// cells shifted in from outside the row are clear.
fn shifted(row: &[u64], s: i32, j: usize) -> u64 {
    let from = 64 * j as i64 - s as i64;
    let (q, o) = (from.div_euclid(64), from.rem_euclid(64) as u32);
    let word = |i: i64| {
        usize::try_from(i)
            .ok()
            .and_then(|i| row.get(i))
            .copied()
            .unwrap_or(0)
    };
    if o == 0 {
        word(q)
    } else {
        word(q) >> o | word(q + 1) << (64 - o)
    }
}

/// Binary dilation (any set) or erosion (all set) with a k × k box, separable, on words.
/// Outside the window counts as not set for dilation and as set for erosion (the erosion
/// is the complement's dilation, complemented).
fn box_filter(m: &BitWindow, k: i32, dilate: bool) -> BitWindow {
    let h = (k / 2).max(0) as usize;
    let complement = |b: &BitWindow| {
        let mut c = b.clone();
        for (k, w) in c.words.iter_mut().enumerate() {
            *w = !*w & b.word_mask(k % b.stride.max(1));
        }
        c
    };
    if !dilate {
        return complement(&box_filter(&complement(m), k, true));
    }
    let (stride, rows) = (m.stride, m.window.rows.max(0) as usize);
    // Along rows: each word ORed with the row shifted by up to h cells either way.
    let mut along_rows = BitWindow::new(m.window);
    for r in 0..rows {
        let row = m.row(r);
        for j in 0..stride {
            let mut acc = row[j];
            for s in 1..=h as i32 {
                acc |= shifted(row, s, j) | shifted(row, -s, j);
            }
            along_rows.words[r * stride + j] = acc & m.word_mask(j);
        }
    }
    // Along columns: each word ORed over the rows within h.
    let mut out = BitWindow::new(m.window);
    for r in 0..rows {
        let (lo, hi) = (r.saturating_sub(h), (r + h).min(rows - 1));
        for j in 0..stride {
            out.words[r * stride + j] =
                (lo..=hi).fold(0, |acc, rr| acc | along_rows.words[rr * stride + j]);
        }
    }
    out
}

/// The 8-connected component of `start` among the set cells of a window's dense layer, as
/// sorted cells; marks them seen.
fn flood8(layer: &[bool], seen: &mut [bool], w: GridWindow, start: usize) -> Vec<Cell> {
    let mut members = vec![start];
    seen[start] = true;
    let mut i = 0;
    while i < members.len() {
        let k = members[i];
        i += 1;
        for m in neighbours8(k, w.rows as usize, w.cols as usize) {
            if layer[m] && !seen[m] {
                seen[m] = true;
                members.push(m);
            }
        }
    }
    members.sort_unstable();
    members.into_iter().map(|k| w.cell(k)).collect()
}

/// A cluster's size, centroid, waypoint and arc midpoint from its sorted cells.
fn cluster_of(members: Vec<Cell>, frame: &GridFrame) -> FrontierCluster {
    let centres: Vec<Vec2> = members.iter().map(|&c| frame.centre_xz(c)).collect();
    let centroid = centres.iter().copied().sum::<Vec2>() / centres.len() as f32;
    let nearest = (0..members.len())
        .min_by(|&a, &b| {
            centres[a]
                .distance_squared(centroid)
                .total_cmp(&centres[b].distance_squared(centroid))
        })
        .unwrap_or(0);
    FrontierCluster {
        cells: members.len() as u32,
        centroid,
        waypoint: members[nearest],
        midpoint: members[arc_midpoint(&members)],
        members,
    }
}

/// The 8-neighbours of cell `k` inside a `rows × cols` window (row-major indices).
fn neighbours8(k: usize, rows: usize, cols: usize) -> impl Iterator<Item = usize> {
    let (r, c) = ((k / cols) as i32, (k % cols) as i32);
    (-1..=1i32)
        .flat_map(move |dr| (-1..=1i32).map(move |dc| (r + dr, c + dc)))
        .filter(move |&(rr, cc)| {
            (rr, cc) != (r, c) && rr >= 0 && cc >= 0 && rr < rows as i32 && cc < cols as i32
        })
        .map(move |(rr, cc)| rr as usize * cols + cc as usize)
}

/// The index of the member halfway along a cluster (sorted cells): BFS to find its two ends,
/// then the member whose distances to both are most nearly equal.
fn arc_midpoint(members: &[Cell]) -> usize {
    let Some((first, last)) = members.first().zip(members.last()) else {
        return 0;
    };
    // Where each row's members start: a neighbour is looked up in its row only.
    let r0 = first.r;
    let mut row_start = vec![0usize; (last.r - r0 + 2) as usize];
    for m in members {
        row_start[(m.r - r0) as usize + 1] += 1;
    }
    for k in 1..row_start.len() {
        row_start[k] += row_start[k - 1];
    }
    let find = |cell: Cell| {
        let k = usize::try_from(cell.r - r0)
            .ok()
            .filter(|&k| k + 1 < row_start.len())?;
        let row = row_start[k]..row_start[k + 1];
        let i = members[row.clone()]
            .binary_search_by_key(&cell.c, |m| m.c)
            .ok()?;
        Some(row.start + i)
    };
    let bfs = |from: usize| -> Vec<u32> {
        let mut dist = vec![u32::MAX; members.len()];
        dist[from] = 0;
        let mut queue = VecDeque::from([from]);
        while let Some(i) = queue.pop_front() {
            let at = members[i];
            for dr in -1..=1 {
                for dc in -1..=1 {
                    if let Some(j) = find(Cell::new(at.r + dr, at.c + dc))
                        && dist[j] == u32::MAX
                    {
                        dist[j] = dist[i] + 1;
                        queue.push_back(j);
                    }
                }
            }
        }
        dist
    };
    let far = |d: &[u32]| {
        (0..members.len())
            .max_by_key(|&i| (d[i], usize::MAX - i))
            .unwrap_or(0)
    };
    let a = far(&bfs(0));
    let da = bfs(a);
    let b = far(&da);
    let db = bfs(b);
    (0..members.len())
        .min_by_key(|&i| (da[i].abs_diff(db[i]), i))
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn rect(g: &mut TiledGrid<bool>, r0: i32, r1: i32, c0: i32, c1: i32) {
        for r in r0..r1 {
            for c in c0..c1 {
                g.set(Cell::new(r, c), true);
            }
        }
    }

    #[test]
    fn arc_midpoint_is_halfway_along_a_bent_cluster() {
        // An L: row 0 from column 0 to 10, then column 10 down to row 10 (8-connected, the
        // corner cut by one diagonal step). Its ends are (0, 0) and (10, 10), 19 steps apart.
        let mut members: Vec<Cell> = (0..=10).map(|c| Cell::new(0, c)).collect();
        members.extend((1..=10).map(|r| Cell::new(r, 10)));
        members.push(Cell::new(5, 11));
        members.sort_unstable();
        let mid = members[arc_midpoint(&members)];
        let steps = |a: Cell, b: Cell| (a.r - b.r).abs().max((a.c - b.c).abs());
        // Along the arc: 9 steps to (0, 9), one diagonal, then down column 10.
        let along = |m: Cell| if m.r == 0 { m.c } else { 9 + m.r };
        assert!(
            (along(mid) - (19 - along(mid))).abs() <= 1,
            "{mid:?} is not halfway"
        );
        assert!(steps(mid, Cell::new(0, 0)) > 5 && steps(mid, Cell::new(10, 10)) > 5);
        assert_eq!(arc_midpoint(&[Cell::new(3, 4)]), 0);
    }

    #[test]
    fn box_filter_matches_the_box_by_definition() {
        // Wider than a word, so shifts carry across words.
        let (rows, cols) = (13, 150);
        let to_bits = |m: &[bool]| {
            let mut grid = TiledGrid::<bool>::new();
            for (k, _) in m.iter().enumerate().filter(|(_, v)| **v) {
                grid.set(
                    Cell::new((k / cols) as i32 - 7, (k % cols) as i32 - 40),
                    true,
                );
            }
            let window = GridWindow {
                r0: -7,
                c0: -40,
                rows: rows as i32,
                cols: cols as i32,
            };
            grid.bit_window(&window)
        };
        let mut state = 12345u32;
        let m: Vec<bool> = (0..rows * cols)
            .map(|_| {
                state = state.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                (state >> 16) % 3 == 0
            })
            .collect();
        for k in [1, 3, 4, 5, 9, 31] {
            for dilate in [true, false] {
                let h = (k / 2) as isize;
                let by_definition: Vec<bool> = (0..rows * cols)
                    .map(|i| {
                        let (r, c) = ((i / cols) as isize, (i % cols) as isize);
                        let mut cells = (-h..=h).flat_map(|dr| (-h..=h).map(move |dc| (dr, dc)));
                        let at = |(dr, dc): (isize, isize)| {
                            let (rr, cc) = (r + dr, c + dc);
                            let inside =
                                rr >= 0 && cc >= 0 && rr < rows as isize && cc < cols as isize;
                            inside.then(|| m[rr as usize * cols + cc as usize])
                        };
                        if dilate {
                            cells.any(|o| at(o) == Some(true))
                        } else {
                            cells.all(|o| at(o) != Some(false))
                        }
                    })
                    .collect();
                let bits = box_filter(&to_bits(&m), k, dilate);
                let got: Vec<bool> = (0..rows * cols)
                    .map(|i| bits.get(i / cols, i % cols))
                    .collect();
                assert_eq!(got, by_definition, "k {k}");
                let mut past_the_columns = (0..rows).map(|r| bits.row(r)[bits.stride - 1]);
                assert!(past_the_columns.all(|w| w & !bits.word_mask(bits.stride - 1) == 0));
            }
        }
    }

    #[test]
    fn frontiers_of_a_hand_drawn_map() {
        // An explored 20 × 30 block with walls on its left and right: frontiers are its top
        // and bottom edges, each minus the cells next to the dilated walls.
        let frame = GridFrame {
            origin: Vec2::ZERO,
            cell_m: 0.05,
        };
        let (mut explored, mut obstacle) = (TiledGrid::new(), TiledGrid::new());
        rect(&mut explored, 0, 20, 0, 30);
        rect(&mut obstacle, 0, 20, 0, 1);
        rect(&mut obstacle, 0, 20, 29, 30);
        let clusters = frontier_clusters(
            &explored,
            &obstacle,
            &frame,
            GridWindow {
                r0: -4,
                c0: -4,
                rows: 28,
                cols: 38,
            },
            &FrontierConfig::default(),
        );
        assert_eq!(clusters.len(), 2, "{clusters:?}");
        for cl in &clusters {
            // Columns 2..=27: the dilated walls cover columns 0–1 and 28–29.
            assert_eq!(cl.cells, 26, "{cl:?}");
            assert!(cl.waypoint.r == 0 || cl.waypoint.r == 19);
            assert!(
                (cl.centroid.x - 14.5 * 0.05 - 0.025).abs() < 1e-4,
                "{}",
                cl.centroid
            );
            assert!((13..=15).contains(&cl.midpoint.c), "{:?}", cl.midpoint);
        }
        // Opening the right wall joins the two edges into one cluster around the open side.
        let mut obstacle = TiledGrid::new();
        rect(&mut obstacle, 0, 20, 0, 1);
        let clusters = frontier_clusters(
            &explored,
            &obstacle,
            &frame,
            GridWindow {
                r0: -4,
                c0: -4,
                rows: 28,
                cols: 38,
            },
            &FrontierConfig::default(),
        );
        assert_eq!(clusters.len(), 1);
        assert_eq!(clusters[0].cells, 28 + 28 + 18);
    }

    #[test]
    fn updating_near_each_change_gives_the_clusters_of_a_full_extraction() {
        // Grow a random map in small patches; after each patch the incrementally kept
        // clusters equal the ones extracted from scratch over the whole map.
        let frame = GridFrame {
            origin: Vec2::ZERO,
            cell_m: 0.05,
        };
        let config = FrontierConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mut explored, mut obstacle) = (TiledGrid::new(), TiledGrid::new());
        let mut frontiers = Frontiers::default();
        let mut touched_somewhere_else = false;
        for step in 0..60 {
            let (r, c) = (rng.random_range(0..80), rng.random_range(0..80));
            let (h, w) = (rng.random_range(2..14), rng.random_range(2..14));
            let wall = rng.random_bool(0.3);
            let layer = if wall { &mut obstacle } else { &mut explored };
            rect(layer, r, r + h, c, c + w);
            let changed = GridWindow {
                r0: r,
                c0: c,
                rows: h,
                cols: w,
            };
            let before = frontiers.clusters.clone();
            update_frontiers(
                &mut frontiers,
                &explored,
                &obstacle,
                &frame,
                changed,
                &config,
            );
            let full = frontier_clusters(
                &explored,
                &obstacle,
                &frame,
                GridWindow {
                    r0: -10,
                    c0: -10,
                    rows: 110,
                    cols: 110,
                },
                &config,
            );
            assert_eq!(frontiers.clusters, full, "after patch {step}");
            // Some clusters must survive untouched, or nothing incremental was tested.
            touched_somewhere_else |=
                !before.is_empty() && before.iter().any(|b| frontiers.clusters.contains(b));
        }
        assert!(touched_somewhere_else);
        assert!(frontiers.clusters.len() > 2, "{}", frontiers.clusters.len());
    }
}
