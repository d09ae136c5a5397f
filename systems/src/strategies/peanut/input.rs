//! The prediction model's input and target layout: the agent's map over the 480-cell planning
//! window, pooled to 40 cm pixels (docs/METHODS.md §2.9; PEANUT's map channels without its
//! "other" class).
//!
//! Channels, each 0..=255 over [`INPUT_SIDE`]² pixels, row-major, row = map row:
//! 0 obstacle (any cell of the pixel), 1 explored (share of the pixel's cells), 2 the agent's
//! pixel, 3 past locations (the trajectory line), 4.. one per [`PEANUT_CLASSES`] category (any
//! cell). Targets: one channel per ObjectNav goal ([`Category::GOALS`] order), 1 where a cell
//! of that category lies in the pixel.

use ferret_components::grid::{Cell, GridFrame, GridWindow, TiledGrid};
use ferret_components::maps::SemanticMaps;
use ferret_scenes::Category;

use super::PEANUT_CLASSES;

/// Map cells per input pixel along each axis (5 cm cells → 40 cm pixels): the resolution at
/// which one inference fits PEANUT's 1 ms per agent-step budget on one core (our choice).
pub const CELLS_PER_PIXEL: i32 = 8;
/// The model's input side (pixels): PEANUT's 480-cell window (24 m) at 40 cm.
pub const INPUT_SIDE: usize = 60;
/// The planning window the input covers (cells).
pub const WINDOW_CELLS: i32 = INPUT_SIDE as i32 * CELLS_PER_PIXEL;
/// Input channels: obstacle, explored, agent, past locations, then the mapped categories.
pub const INPUT_CHANNELS: usize = 4 + PEANUT_CLASSES.len();
/// Output channels: the six ObjectNav goals in [`Category::GOALS`] order.
pub const OUTPUT_CHANNELS: usize = Category::GOALS.len();
/// A pixel counts as explored when at least this share of its cells is (out of 255).
pub const EXPLORED_PIXEL: u8 = 128;

/// The maps the input is built from.
#[derive(Clone, Copy)]
pub struct MapLayers<'a> {
    /// Obstacle layer.
    pub obstacle: &'a TiledGrid<bool>,
    /// Explored layer.
    pub explored: &'a TiledGrid<bool>,
    /// The trajectory line (past locations).
    pub visited: &'a TiledGrid<bool>,
    /// Semantic layers (PEANUT's classes).
    pub semantic: &'a SemanticMaps,
}

/// One model input with where it lies: its channels (see the module) over `window`, cells of
/// the map `frame`.
#[derive(Clone, Copy)]
pub struct MapInput<'a> {
    /// [`INPUT_CHANNELS`] × [`INPUT_SIDE`]² bytes.
    pub channels: &'a [u8],
    /// The input window (cells).
    pub window: GridWindow,
    /// The map's frame (world placement of the cells).
    pub frame: &'a GridFrame,
}

impl MapInput<'_> {
    /// World (x, z) of the centre of pixel `p` (row-major index), m.
    pub fn pixel_xz(&self, p: usize) -> glam::Vec2 {
        let half = CELLS_PER_PIXEL / 2;
        let (pr, pc) = ((p / INPUT_SIDE) as i32, (p % INPUT_SIDE) as i32);
        let cell = Cell::new(
            self.window.r0 + pr * CELLS_PER_PIXEL + half,
            self.window.c0 + pc * CELLS_PER_PIXEL + half,
        );
        // The pixel's centre is the corner shared by its four middle cells.
        self.frame.centre_xz(cell) - glam::Vec2::splat(self.frame.cell_m / 2.0)
    }
}

/// The input window: [`WINDOW_CELLS`] centred on the agent's cell.
pub fn input_window(agent: Cell) -> GridWindow {
    GridWindow::centred(agent, WINDOW_CELLS)
}

/// The pixel (row-major index) holding window cell `cell`; `None` outside the window.
pub fn pixel_of(window: &GridWindow, cell: Cell) -> Option<usize> {
    let (r, c) = (cell.r - window.r0, cell.c - window.c0);
    if r < 0 || c < 0 || r >= window.rows || c >= window.cols {
        return None;
    }
    Some((r / CELLS_PER_PIXEL) as usize * INPUT_SIDE + (c / CELLS_PER_PIXEL) as usize)
}

/// The model input for an agent at `agent`: [`INPUT_CHANNELS`] × [`INPUT_SIDE`]² bytes over
/// [`input_window`]`(agent)`.
pub fn input_channels(maps: MapLayers, agent: Cell) -> Vec<u8> {
    let window = input_window(agent);
    let plane = INPUT_SIDE * INPUT_SIDE;
    let mut out = vec![0u8; INPUT_CHANNELS * plane];
    let (r1, c1) = (window.r0 + window.rows, window.c0 + window.cols);
    let mark_any = |grid: &TiledGrid<bool>, channel: usize, out: &mut [u8]| {
        grid.for_each_set_in(window.r0, r1, window.c0, c1, |cell| {
            if let Some(p) = pixel_of(&window, cell) {
                out[channel * plane + p] = 255;
            }
        });
    };
    mark_any(maps.obstacle, 0, &mut out);
    mark_any(maps.visited, 3, &mut out);
    let mut explored = vec![0u16; plane];
    maps.explored
        .for_each_set_in(window.r0, r1, window.c0, c1, |cell| {
            if let Some(p) = pixel_of(&window, cell) {
                explored[p] += 1;
            }
        });
    let per_pixel = (CELLS_PER_PIXEL * CELLS_PER_PIXEL) as u32;
    for (o, &n) in out[plane..2 * plane].iter_mut().zip(&explored) {
        *o = ((n as u32 * 255 + per_pixel / 2) / per_pixel) as u8;
    }
    if let Some(p) = pixel_of(&window, agent) {
        out[2 * plane + p] = 255;
    }
    for (i, &k) in PEANUT_CLASSES.iter().enumerate() {
        if let Some(layer) = maps.semantic.layer(k) {
            mark_layer(
                layer,
                &window,
                &mut out[(4 + i) * plane..(5 + i) * plane],
                255,
            );
        }
    }
    out
}

/// The target of a map over `window`: [`OUTPUT_CHANNELS`] × [`INPUT_SIDE`]² bytes, 1 where a
/// cell of that goal category is mapped.
pub fn goal_targets(semantic: &SemanticMaps, window: &GridWindow) -> Vec<u8> {
    let plane = INPUT_SIDE * INPUT_SIDE;
    let mut out = vec![0u8; OUTPUT_CHANNELS * plane];
    for (i, &k) in Category::GOALS.iter().enumerate() {
        if let Some(layer) = semantic.layer(k) {
            mark_layer(layer, window, &mut out[i * plane..(i + 1) * plane], 1);
        }
    }
    out
}

/// Sets `value` on every pixel of `plane` holding a non-zero cell of `layer`.
fn mark_layer(layer: &TiledGrid<u8>, window: &GridWindow, plane: &mut [u8], value: u8) {
    let (r1, c1) = (window.r0 + window.rows, window.c0 + window.cols);
    layer.for_each_nonempty_in(window.r0, r1, window.c0, c1, |cell, _| {
        if let Some(p) = pixel_of(window, cell) {
            plane[p] = value;
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(window: &GridWindow, pr: usize, pc: usize) -> Cell {
        Cell::new(
            window.r0 + pr as i32 * CELLS_PER_PIXEL,
            window.c0 + pc as i32 * CELLS_PER_PIXEL,
        )
    }

    /// A known map: every channel holds exactly what was drawn, in the pixel it was drawn.
    #[test]
    fn every_channel_holds_its_layer() {
        let agent = Cell::new(500, 400);
        let window = input_window(agent);
        assert_eq!((window.rows, window.cols), (480, 480));
        let (mut obstacle, mut explored, mut visited) =
            (TiledGrid::new(), TiledGrid::new(), TiledGrid::new());
        let mut semantic = SemanticMaps::new(&PEANUT_CLASSES);
        obstacle.set(at(&window, 1, 2), true);
        // Half of pixel (3, 4) explored: 32 of its 64 cells.
        let corner = at(&window, 3, 4);
        for k in 0..32 {
            explored.set(Cell::new(corner.r + k / 8, corner.c + k % 8), true);
        }
        // Pixel (5, 6) wholly explored.
        let corner = at(&window, 5, 6);
        for k in 0..64 {
            explored.set(Cell::new(corner.r + k / 8, corner.c + k % 8), true);
        }
        visited.set(at(&window, 7, 8), true);
        // One cell of each class, class i at pixel (10 + i, 20 + i), at the pixel's far corner.
        for i in 0..PEANUT_CLASSES.len() {
            let c = at(&window, 10 + i, 20 + i);
            semantic.layers[i].set(Cell::new(c.r + 7, c.c + 7), 3);
        }
        // Outside the window: ignored.
        obstacle.set(Cell::new(window.r0 - 1, window.c0), true);
        let maps = MapLayers {
            obstacle: &obstacle,
            explored: &explored,
            visited: &visited,
            semantic: &semantic,
        };
        let input = input_channels(maps, agent);
        assert_eq!(input.len(), INPUT_CHANNELS * INPUT_SIDE * INPUT_SIDE);
        let plane = INPUT_SIDE * INPUT_SIDE;
        let px = |r: usize, c: usize| r * INPUT_SIDE + c;
        let mut expected = vec![0u8; input.len()];
        expected[px(1, 2)] = 255;
        expected[plane + px(3, 4)] = 128;
        expected[plane + px(5, 6)] = 255;
        expected[2 * plane + px(30, 30)] = 255;
        expected[3 * plane + px(7, 8)] = 255;
        for i in 0..PEANUT_CLASSES.len() {
            expected[(4 + i) * plane + px(10 + i, 20 + i)] = 255;
        }
        for (k, (&got, &want)) in input.iter().zip(&expected).enumerate() {
            assert_eq!(got, want, "channel {} pixel {}", k / plane, k % plane);
        }
        // Targets: the goal classes only, in GOALS order.
        let target = goal_targets(&semantic, &window);
        for (g, &k) in Category::GOALS.iter().enumerate() {
            let i = PEANUT_CLASSES.iter().position(|&c| c == k).unwrap();
            let p = px(10 + i, 20 + i);
            for q in 0..plane {
                assert_eq!(
                    target[g * plane + q],
                    u8::from(q == p),
                    "goal {k:?} pixel {q}"
                );
            }
        }
    }
}
