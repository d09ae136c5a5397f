//! Map: frontier clusters between explored free space and unexplored space (METHODS.md §1.4,
//! ferret default), recomputed only when the agent's maps changed.

use std::collections::VecDeque;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::episode::EpisodeEnded;
use ferret_components::grid::{GridFrame, GridWindow, TiledGrid};
use ferret_components::maps::{
    ExploredMap, FrontierCluster, FrontierConfig, Frontiers, MapChanges, MapFrame, ObstacleMap,
};
use glam::Vec2;

use crate::mapping::project_depth;
use crate::schedule::{Step, StepSet};

/// Adds the frontier system after mapping.
pub struct FrontierPlugin;

impl Plugin for FrontierPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(
            Step,
            extract_frontiers.in_set(StepSet::Map).after(project_depth),
        );
    }
}

/// Binary dilation (max) or erosion (min) with a k × k box, separable.
fn box_filter(m: &[bool], rows: usize, cols: usize, k: i32, dilate: bool) -> Vec<bool> {
    let h = k / 2;
    let pass = |src: &[bool], along_rows: bool| -> Vec<bool> {
        let mut out = vec![false; src.len()];
        for r in 0..rows {
            for c in 0..cols {
                let mut acc = !dilate;
                for d in -h..=h {
                    let (rr, cc) = if along_rows {
                        (r as i32, c as i32 + d)
                    } else {
                        (r as i32 + d, c as i32)
                    };
                    // Outside the window counts as "not set" for dilation and "set" for erosion.
                    let v = if rr < 0 || cc < 0 || rr >= rows as i32 || cc >= cols as i32 {
                        !dilate
                    } else {
                        src[rr as usize * cols + cc as usize]
                    };
                    acc = if dilate { acc || v } else { acc && v };
                }
                out[r * cols + c] = acc;
            }
        }
        out
    };
    pass(&pass(m, true), false)
}

/// Frontier clusters of the explored and obstacle layers over a window.
pub fn frontier_clusters(
    explored: &TiledGrid<bool>,
    obstacle: &TiledGrid<bool>,
    frame: &GridFrame,
    window: (i32, i32, i32, i32),
    config: &FrontierConfig,
) -> Vec<FrontierCluster> {
    let (r0, r1, c0, c1) = window;
    let w = GridWindow {
        r0,
        c0,
        rows: (r1 - r0).max(0),
        cols: (c1 - c0).max(0),
    };
    let (rows, cols) = (w.rows as usize, w.cols as usize);
    if rows < 5 || cols < 5 {
        return Vec::new();
    }
    let e = explored.dense(&w);
    let closed = box_filter(
        &box_filter(&e, rows, cols, config.close_explored, true),
        rows,
        cols,
        config.close_explored,
        false,
    );
    let blocked = box_filter(
        &obstacle.dense(&w),
        rows,
        cols,
        config.dilate_obstacle,
        true,
    );
    // Frontier: free explored cells with a 4-neighbour outside the explored set, 2 cells off the border.
    let mut frontier = vec![false; rows * cols];
    for r in 2..rows - 2 {
        for c in 2..cols - 2 {
            let k = r * cols + c;
            if closed[k]
                && !blocked[k]
                && (!closed[k - 1] || !closed[k + 1] || !closed[k - cols] || !closed[k + cols])
            {
                frontier[k] = true;
            }
        }
    }
    // 8-connected components.
    let mut label = vec![u32::MAX; rows * cols];
    let mut clusters = Vec::new();
    for start in 0..rows * cols {
        if !frontier[start] || label[start] != u32::MAX {
            continue;
        }
        let id = clusters.len() as u32;
        let mut members = vec![start];
        label[start] = id;
        let mut i = 0;
        while i < members.len() {
            let k = members[i];
            i += 1;
            for m in neighbours8(k, rows, cols) {
                if frontier[m] && label[m] == u32::MAX {
                    label[m] = id;
                    members.push(m);
                }
            }
        }
        clusters.push(members);
    }
    let mut out: Vec<FrontierCluster> = clusters
        .into_iter()
        .filter(|m| m.len() as u32 >= config.min_cells)
        .map(|members| {
            let centres: Vec<Vec2> = members
                .iter()
                .map(|&k| frame.centre_xz(w.cell(k)))
                .collect();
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
                waypoint: w.cell(members[nearest]),
                midpoint: w.cell(arc_midpoint(&members, &label, cols, rows)),
            }
        })
        .collect();
    out.sort_by(|a, b| b.cells.cmp(&a.cells).then(a.waypoint.cmp(&b.waypoint)));
    out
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

/// The member halfway along the cluster: BFS to find its two ends, then the member whose
/// distances to both are most nearly equal.
fn arc_midpoint(members: &[usize], label: &[u32], cols: usize, rows: usize) -> usize {
    let id = label[members[0]];
    let bfs = |from: usize| -> std::collections::HashMap<usize, u32> {
        let mut dist = std::collections::HashMap::from([(from, 0u32)]);
        let mut queue = VecDeque::from([from]);
        while let Some(k) = queue.pop_front() {
            for m in neighbours8(k, rows, cols) {
                if label[m] == id && !dist.contains_key(&m) {
                    dist.insert(m, dist[&k] + 1);
                    queue.push_back(m);
                }
            }
        }
        dist
    };
    let far = |d: &std::collections::HashMap<usize, u32>| {
        members
            .iter()
            .copied()
            .max_by_key(|m| (d[m], usize::MAX - m))
            .unwrap_or(members[0])
    };
    let a = far(&bfs(members[0]));
    let da = bfs(a);
    let b = far(&da);
    let db = bfs(b);
    members
        .iter()
        .copied()
        .min_by_key(|m| (da[m].abs_diff(db[m]), *m))
        .unwrap_or(members[0])
}

/// Margin of unexplored cells kept around the explored area's bounds (cells).
const WINDOW_MARGIN: i32 = 4;

/// Recomputes an agent's frontiers when its maps changed (Map set, after projection).
#[allow(clippy::type_complexity)]
pub fn extract_frontiers(
    mut agents: Query<
        (
            &MapFrame,
            &ExploredMap,
            &ObstacleMap,
            &MapChanges,
            &FrontierConfig,
            &mut Frontiers,
        ),
        Without<EpisodeEnded>,
    >,
) {
    agents.par_iter_mut().for_each(
        |(frame, explored, obstacle, changes, config, mut frontiers)| {
            if changes.cells == 0 && frontiers.recomputed > 0 {
                return;
            }
            let Some((r0, r1, c0, c1)) = explored.bounds() else {
                return;
            };
            let window = (
                r0 - WINDOW_MARGIN,
                r1 + 1 + WINDOW_MARGIN,
                c0 - WINDOW_MARGIN,
                c1 + 1 + WINDOW_MARGIN,
            );
            frontiers.clusters =
                frontier_clusters(&explored.0, &obstacle.0, &frame.0, window, config);
            frontiers.recomputed += 1;
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferret_components::grid::Cell;

    fn rect(g: &mut TiledGrid<bool>, r0: i32, r1: i32, c0: i32, c1: i32) {
        for r in r0..r1 {
            for c in c0..c1 {
                g.set(Cell::new(r, c), true);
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
            (-4, 24, -4, 34),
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
            (-4, 24, -4, 34),
            &FrontierConfig::default(),
        );
        assert_eq!(clusters.len(), 1);
        assert_eq!(clusters[0].cells, 28 + 28 + 18);
    }
}
