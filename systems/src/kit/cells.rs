//! Cell sets: 8-connected components (an object instance on a semantic layer is one), binary
//! erosion and dilation by the cross (PEANUT's target-seen rule) and DBSCAN (TopV-Nav's key
//! areas).

use ferret_components::grid::{Cell, GridWindow, TiledGrid};

/// The 8-connected components of a layer's set cells in a window (each row-major), in order of
/// their first cell; an object instance on a semantic layer is one component.
pub fn components(layer: &TiledGrid<u8>, window: &GridWindow) -> Vec<Vec<Cell>> {
    let mut cells = Vec::new();
    layer.for_each_in_window(window, |c, v| {
        if v > 0 {
            cells.push(c);
        }
    });
    components_of(cells)
}

/// The 8-connected components of a set of cells (each row-major), in order of their first cell.
pub fn components_of(mut cells: Vec<Cell>) -> Vec<Vec<Cell>> {
    cells.sort_unstable();
    cells.dedup();
    let mut seen = vec![false; cells.len()];
    let mut out = Vec::new();
    for start in 0..cells.len() {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        let mut comp = vec![cells[start]];
        let mut i = 0;
        while i < comp.len() {
            let at = comp[i];
            i += 1;
            for dr in -1..=1 {
                for dc in -1..=1 {
                    if let Ok(j) = cells.binary_search(&Cell::new(at.r + dr, at.c + dc))
                        && !seen[j]
                    {
                        seen[j] = true;
                        comp.push(cells[j]);
                    }
                }
            }
        }
        comp.sort_unstable();
        out.push(comp);
    }
    out
}

/// The largest of some components (the first of equals; empty if none).
pub fn largest(components: Vec<Vec<Cell>>) -> Vec<Cell> {
    components.into_iter().fold(
        Vec::new(),
        |best, c| if c.len() > best.len() { c } else { best },
    )
}

/// The largest 8-connected component of a layer's set cells in a window (the first of equals).
pub fn largest_component(layer: &TiledGrid<u8>, window: &GridWindow) -> Vec<Cell> {
    largest(components(layer, window))
}

/// A cell and its four edge neighbours: skimage's default footprint (connectivity 1), the one
/// PEANUT's target-seen rule erodes and dilates with.
const CROSS: [(i32, i32); 5] = [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)];

/// The cells of a sorted set whose cross (the cell and its four edge neighbours) lies wholly in
/// the set, `times` over (binary erosion); sorted.
pub fn erode(mut cells: Vec<Cell>, times: u32) -> Vec<Cell> {
    for _ in 0..times {
        let inside = |c: Cell| {
            CROSS
                .iter()
                .all(|&(dr, dc)| cells.binary_search(&Cell::new(c.r + dr, c.c + dc)).is_ok())
        };
        cells = cells.iter().copied().filter(|&c| inside(c)).collect();
    }
    cells
}

/// The cells within the cross of a set's cells, `times` over (binary dilation); sorted.
pub fn dilate(mut cells: Vec<Cell>, times: u32) -> Vec<Cell> {
    for _ in 0..times {
        cells = cells
            .iter()
            .flat_map(|c| {
                CROSS
                    .iter()
                    .map(move |&(dr, dc)| Cell::new(c.r + dr, c.c + dc))
            })
            .collect();
        cells.sort_unstable();
        cells.dedup();
    }
    cells
}

/// DBSCAN over cells (Euclidean, `eps` cells; a core point has ≥ `min_points` neighbours, itself
/// included). Returns the clusters, each sorted; noise is dropped. Deterministic: points are
/// visited in row-major order.
pub fn dbscan(points: &[Cell], eps: f32, min_points: usize) -> Vec<Vec<Cell>> {
    let mut pts = points.to_vec();
    pts.sort_unstable();
    pts.dedup();
    let k = eps.floor() as i32;
    let neighbours = |p: Cell| -> Vec<usize> {
        let mut out = Vec::new();
        for dr in -k..=k {
            for dc in -k..=k {
                if (dr * dr + dc * dc) as f32 <= eps * eps
                    && let Ok(j) = pts.binary_search(&Cell::new(p.r + dr, p.c + dc))
                {
                    out.push(j);
                }
            }
        }
        out
    };
    const UNSEEN: usize = usize::MAX;
    const NOISE: usize = usize::MAX - 1;
    let mut label = vec![UNSEEN; pts.len()];
    let mut clusters: Vec<Vec<Cell>> = Vec::new();
    for i in 0..pts.len() {
        if label[i] != UNSEEN {
            continue;
        }
        let n = neighbours(pts[i]);
        if n.len() < min_points {
            label[i] = NOISE;
            continue;
        }
        let id = clusters.len();
        let mut members = vec![pts[i]];
        label[i] = id;
        let mut queue = n;
        while let Some(j) = queue.pop() {
            if label[j] == NOISE {
                // A border point: it joins but does not expand.
                label[j] = id;
                members.push(pts[j]);
                continue;
            }
            if label[j] != UNSEEN {
                continue;
            }
            label[j] = id;
            members.push(pts[j]);
            let nj = neighbours(pts[j]);
            if nj.len() >= min_points {
                queue.extend(
                    nj.into_iter()
                        .filter(|&x| label[x] == UNSEEN || label[x] == NOISE),
                );
            }
        }
        members.sort_unstable();
        clusters.push(members);
    }
    clusters
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A k × k square of cells with its corner at `at`.
    pub(crate) fn blob(at: Cell, k: i32) -> Vec<Cell> {
        (0..k)
            .flat_map(|dr| (0..k).map(move |dc| Cell::new(at.r + dr, at.c + dc)))
            .collect()
    }

    #[test]
    fn dbscan_finds_dense_areas_and_drops_noise() {
        // Two 4 × 4 blobs 30 cells apart, a line of frontier cells joining nothing, a lone cell.
        let mut pts = blob(Cell::new(0, 0), 4);
        pts.extend(blob(Cell::new(0, 30), 4));
        pts.push(Cell::new(50, 50));
        let clusters = dbscan(&pts, 7.0, 5);
        assert_eq!(clusters.len(), 2);
        assert_eq!(clusters[0].len(), 16);
        assert_eq!(clusters[1][0], Cell::new(0, 30));
        // Four cells in reach of each other are not a core with minPts 5 (it counts itself).
        let four: Vec<Cell> = (0..4).map(|k| Cell::new(0, 3 * k)).collect();
        assert!(dbscan(&four, 7.0, 5).is_empty());
        let five: Vec<Cell> = (0..5).map(|k| Cell::new(0, k)).collect();
        assert_eq!(dbscan(&five, 7.0, 5).len(), 1);
        // A chain of cells 7 apart links; 8 apart does not.
        let chain: Vec<Cell> = (0..5).map(|k| Cell::new(0, 7 * k)).collect();
        assert_eq!(dbscan(&chain, 7.0, 2).len(), 1);
        let gaps: Vec<Cell> = (0..5).map(|k| Cell::new(0, 8 * k)).collect();
        assert!(dbscan(&gaps, 7.0, 2).is_empty());
    }

    #[test]
    fn components_are_eight_connected_and_the_largest_is_the_first_of_equals() {
        // A diagonal pair touches; a cell two columns away does not.
        let cells = vec![
            Cell::new(1, 1),
            Cell::new(0, 0),
            Cell::new(0, 3),
            Cell::new(5, 5),
        ];
        let comps = components_of(cells);
        assert_eq!(
            comps,
            vec![
                vec![Cell::new(0, 0), Cell::new(1, 1)],
                vec![Cell::new(0, 3)],
                vec![Cell::new(5, 5)],
            ]
        );
        assert_eq!(largest(comps), vec![Cell::new(0, 0), Cell::new(1, 1)]);
        let singles = components_of(vec![Cell::new(9, 9), Cell::new(0, 9)]);
        assert_eq!(largest(singles), vec![Cell::new(0, 9)]);
        assert!(largest(Vec::new()).is_empty());
    }

    #[test]
    fn erosion_peels_a_square_and_dilation_grows_it_back_by_the_cross() {
        let square = blob(Cell::new(0, 0), 9);
        let eroded = erode(square.clone(), 3);
        assert_eq!(eroded, blob(Cell::new(3, 3), 3));
        // Dilating by the cross rounds the corners: a 5 × 5 square without them.
        let grown = dilate(eroded, 1);
        assert_eq!(grown.len(), 21);
        assert!(!grown.contains(&Cell::new(2, 2)) && grown.contains(&Cell::new(2, 3)));
        // A 6 × 6 square does not survive three erosions; a line none; a plus leaves its centre.
        assert!(erode(blob(Cell::new(0, 0), 6), 3).is_empty());
        assert!(erode(vec![Cell::new(0, 0), Cell::new(0, 1)], 1).is_empty());
        let mut plus: Vec<Cell> = CROSS.iter().map(|&(r, c)| Cell::new(r, c)).collect();
        plus.sort_unstable();
        assert_eq!(erode(plus, 1), vec![Cell::new(0, 0)]);
    }
}
