//! The top-view map picture with visual prompts (TopV-Nav's adaptive visual prompts): unknown
//! space, explored floor and obstacles from an agent's layers, coloured areas, object boxes with
//! text labels, numbered key-area markers, the agent, and a coordinate frame of pixel ticks
//! along the top and left edges. The legend of what was drawn goes with it.

use ferret_components::grid::{Cell, GridFrame, GridWindow, TiledGrid};
use ferret_components::vlm::{MapMarker, MapObject, TopViewMap};
use ferret_scenes::Category;
use ferret_scenes::render::draw_label;
use image::{Rgb, RgbImage};

/// Colour of unexplored space (docs/METHODS.md §2.8 palette: white).
pub const UNKNOWN: [u8; 3] = [0xFF, 0xFF, 0xFF];
/// Colour of explored navigable floor (pale green).
pub const FREE: [u8; 3] = [0xCD, 0xE8, 0xC4];
/// Colour of obstacles (dark grey).
pub const OBSTACLE: [u8; 3] = [0x3C, 0x3C, 0x3C];
/// Colour of key-area markers (black discs with their number).
pub const MARKER: [u8; 3] = [0, 0, 0];
/// Colour of object boxes and of the agent (red).
pub const OBJECT: [u8; 3] = [0xD6, 0x27, 0x28];
/// Colour of the agent.
pub const AGENT: [u8; 3] = OBJECT;

/// What to draw, in map cells.
pub struct TopViewSpec<'a> {
    /// Explored layer.
    pub explored: &'a TiledGrid<bool>,
    /// Obstacle layer.
    pub obstacle: &'a TiledGrid<bool>,
    /// The map's frame (for the scale).
    pub frame: &'a GridFrame,
    /// The map cells the picture shows (row = picture y, column = picture x).
    pub window: GridWindow,
    /// Picture pixels per map cell.
    pub px_per_cell: u32,
    /// The agent's cell.
    pub agent: Cell,
    /// Areas tinted with a colour (e.g. a room or a value region), drawn under the objects.
    pub areas: &'a [(Vec<Cell>, [u8; 3])],
    /// Objects: a labelled box around their cells.
    pub objects: &'a [(Category, Vec<Cell>)],
    /// Key-area markers: number, centre cell, frontier cells of the area.
    pub markers: &'a [(u32, Cell, u32)],
}

/// Draws the picture and its legend.
pub fn draw_top_view(spec: &TopViewSpec) -> TopViewMap {
    let s = spec.px_per_cell.max(1);
    let w = spec.window;
    let (width, height) = (w.cols.max(0) as u32 * s, w.rows.max(0) as u32 * s);
    let mut img = RgbImage::from_pixel(width, height, Rgb(UNKNOWN));
    let mut unknown = vec![true; (width * height) as usize];
    let px_of = |c: Cell| -> [f32; 2] {
        [
            ((c.c - w.c0) as f32 + 0.5) * s as f32,
            ((c.r - w.r0) as f32 + 0.5) * s as f32,
        ]
    };
    let fill = |img: &mut RgbImage, unknown: &mut [bool], c: Cell, colour: [u8; 3], known| {
        if !w.contains(c) {
            return;
        }
        let (x0, y0) = ((c.c - w.c0) as u32 * s, (c.r - w.r0) as u32 * s);
        for y in y0..y0 + s {
            for x in x0..x0 + s {
                img.put_pixel(x, y, Rgb(colour));
                if known {
                    unknown[(y * width + x) as usize] = false;
                }
            }
        }
    };
    spec.explored.for_each_in_window(&w, |c, v| {
        if v {
            fill(&mut img, &mut unknown, c, FREE, true);
        }
    });
    for (cells, colour) in spec.areas {
        for &c in cells {
            fill(&mut img, &mut unknown, c, *colour, true);
        }
    }
    spec.obstacle.for_each_in_window(&w, |c, v| {
        if v {
            fill(&mut img, &mut unknown, c, OBSTACLE, true);
        }
    });
    let mut objects = Vec::new();
    for (category, cells) in spec.objects {
        let Some(first) = cells.first() else { continue };
        let (mut r0, mut r1, mut c0, mut c1) = (first.r, first.r, first.c, first.c);
        for c in cells {
            (r0, r1, c0, c1) = (r0.min(c.r), r1.max(c.r), c0.min(c.c), c1.max(c.c));
        }
        let colour = OBJECT;
        let (a, b) = (px_of(Cell::new(r0, c0)), px_of(Cell::new(r1, c1)));
        let half = s as f32 / 2.0;
        rectangle(
            &mut img,
            a[0] - half,
            a[1] - half,
            b[0] + half,
            b[1] + half,
            colour,
        );
        let label = category.name().replace('_', " ");
        draw_label(
            &mut img,
            (a[0] - half) as i64,
            (a[1] - half) as i64 - 10,
            &label,
        );
        objects.push(MapObject {
            category: *category,
            px: [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0],
        });
    }
    let mut markers = Vec::new();
    for &(id, cell, frontier_cells) in spec.markers {
        let p = px_of(cell);
        disc(&mut img, p, 9.0, MARKER);
        let text = id.to_string();
        draw_label(
            &mut img,
            p[0] as i64 - 4 * text.len() as i64,
            p[1] as i64 - 4,
            &text,
        );
        markers.push(MapMarker {
            id,
            px: p,
            frontier_cells,
        });
    }
    let agent_px = px_of(spec.agent);
    disc(&mut img, agent_px, 5.0, AGENT);
    // The coordinate frame: pixel ticks every 50 px along the top and left edges.
    for x in (0..width).step_by(50) {
        for y in 0..6.min(height) {
            img.put_pixel(x, y, Rgb([0, 0, 0]));
        }
        if x > 0 {
            draw_label(&mut img, x as i64 + 2, 0, &x.to_string());
        }
    }
    for y in (0..height).step_by(50) {
        for x in 0..6.min(width) {
            img.put_pixel(x, y, Rgb([0, 0, 0]));
        }
        if y > 0 {
            draw_label(&mut img, 0, y as i64 + 2, &y.to_string());
        }
    }
    TopViewMap {
        width,
        height,
        rgb: img.into_raw(),
        metres_per_px: spec.frame.cell_m / s as f32,
        agent_px,
        markers,
        objects,
        unknown,
    }
}

/// A 2-pixel rectangle outline from `(x0, y0)` to `(x1, y1)` (pixels).
fn rectangle(img: &mut RgbImage, x0: f32, y0: f32, x1: f32, y1: f32, colour: [u8; 3]) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let mut put = |x: i64, y: i64| {
        if x >= 0 && y >= 0 && x < w && y < h {
            img.put_pixel(x as u32, y as u32, Rgb(colour));
        }
    };
    let (x0, y0, x1, y1) = (x0 as i64, y0 as i64, x1 as i64, y1 as i64);
    for t in 0..2 {
        for x in x0..=x1 {
            put(x, y0 + t);
            put(x, y1 - t);
        }
        for y in y0..=y1 {
            put(x0 + t, y);
            put(x1 - t, y);
        }
    }
}

/// A filled disc of radius `r` pixels.
fn disc(img: &mut RgbImage, c: [f32; 2], r: f32, colour: [u8; 3]) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    for y in (c[1] - r) as i64..=(c[1] + r) as i64 {
        for x in (c[0] - r) as i64..=(c[0] + r) as i64 {
            let (dx, dy) = (x as f32 + 0.5 - c[0], y as f32 + 0.5 - c[1]);
            if dx * dx + dy * dy <= r * r && x >= 0 && y >= 0 && x < w && y < h {
                img.put_pixel(x as u32, y as u32, Rgb(colour));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    #[test]
    fn the_picture_shows_the_layers_and_its_legend_matches() {
        let frame = GridFrame {
            origin: Vec2::ZERO,
            cell_m: 0.05,
        };
        let (mut explored, mut obstacle) = (TiledGrid::new(), TiledGrid::new());
        for r in 0..40 {
            for c in 0..30 {
                explored.set(Cell::new(r, c), true);
            }
            obstacle.set(Cell::new(r, 29), true);
        }
        let window = GridWindow {
            r0: 0,
            c0: 0,
            rows: 60,
            cols: 60,
        };
        let objects = [(Category::Bed, vec![Cell::new(10, 10), Cell::new(14, 16)])];
        let markers = [(1, Cell::new(20, 40), 30)];
        let map = draw_top_view(&TopViewSpec {
            explored: &explored,
            obstacle: &obstacle,
            frame: &frame,
            window,
            px_per_cell: 4,
            agent: Cell::new(30, 5),
            areas: &[],
            objects: &objects,
            markers: &markers,
        });
        assert_eq!((map.width, map.height), (240, 240));
        assert!((map.metres_per_px - 0.0125).abs() < 1e-6);
        let at = |x: u32, y: u32| {
            let k = 3 * (y * map.width + x) as usize;
            [map.rgb[k], map.rgb[k + 1], map.rgb[k + 2]]
        };
        // Explored floor, an obstacle column, unknown space beyond, as the legend says.
        assert_eq!(at(4 * 20 + 1, 4 * 35 + 1), FREE);
        assert_eq!(at(4 * 29 + 1, 4 * 35 + 1), OBSTACLE);
        assert_eq!(at(4 * 50 + 1, 4 * 55 + 1), UNKNOWN);
        assert!(map.unknown[(4 * 55 * 240 + 4 * 50) as usize]);
        assert!(!map.unknown[(4 * 35 * 240 + 4 * 20) as usize]);
        assert_eq!(map.markers[0].px, [162.0, 82.0]);
        assert_eq!(at(162, 82 + 5), MARKER);
        assert_eq!(map.objects[0].category, Category::Bed);
        assert_eq!(at(4 * 10, 4 * 12), OBJECT);
        assert_eq!(map.agent_px, [22.0, 122.0]);
    }
}
