//! The tiled grid every map layer is stored in: 5 cm cells in 64 × 64 tiles allocated when
//! first written, so memory grows with the area seen, not with the house bounds.
//!
//! Cell `(r, c)`: r = ⌊(z − z₀)/cell⌋, c = ⌊(x − x₀)/cell⌋ on the world floor plane
//! (docs/METHODS.md §0); `GridFrame` is the one place metres become cells.

use std::collections::HashMap;

use glam::{Vec2, Vec3};

/// Tiles by (tile row, tile column). FxHash: the keys are small integer pairs, and SipHash
/// showed in every layer's lookups.
type TileMap<V> = HashMap<(i32, i32), V, std::hash::BuildHasherDefault<rustc_hash::FxHasher>>;

/// Map cell side (m), docs/METHODS.md §0.
pub const MAP_CELL_M: f32 = 0.05;
/// Cells per tile side.
pub const TILE: i32 = 64;
const TILE_CELLS: usize = (TILE * TILE) as usize;

/// A map cell: row along +z, column along +x (may be negative: maps have no fixed bounds).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Cell {
    /// Row (z).
    pub r: i32,
    /// Column (x).
    pub c: i32,
}

impl Cell {
    /// The cell at row `r`, column `c`.
    pub const fn new(r: i32, c: i32) -> Cell {
        Cell { r, c }
    }

    /// Squared Euclidean distance to `other` (cells²).
    pub const fn distance_sq(self, other: Cell) -> i32 {
        let (dr, dc) = (self.r - other.r, self.c - other.c);
        dr * dr + dc * dc
    }
}

/// World ↔ cell conversion of an agent's maps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridFrame {
    /// World `(x, z)` of the min corner of cell (0, 0) (m).
    pub origin: Vec2,
    /// Cell side (m).
    pub cell_m: f32,
}

impl GridFrame {
    /// A frame whose full map of `full_cells` × `full_cells` is centred on `start` (the SemExp
    /// convention), with 5 cm cells.
    pub fn centred_on(start: Vec3, full_cells: i32) -> GridFrame {
        let half = (full_cells / 2) as f32 * MAP_CELL_M;
        GridFrame {
            origin: Vec2::new(start.x - half, start.z - half),
            cell_m: MAP_CELL_M,
        }
    }

    /// The cell containing a world point.
    pub fn cell_of(&self, p: Vec3) -> Cell {
        let g = (Vec2::new(p.x, p.z) - self.origin) / self.cell_m;
        Cell {
            r: floor_i32(g.y),
            c: floor_i32(g.x),
        }
    }

    /// World `(x, z)` of a cell centre (m).
    pub fn centre_xz(&self, cell: Cell) -> Vec2 {
        self.origin + (Vec2::new(cell.c as f32, cell.r as f32) + 0.5) * self.cell_m
    }

    /// World point at a cell centre at height `y` (m).
    pub fn centre(&self, cell: Cell, y: f32) -> Vec3 {
        let xz = self.centre_xz(cell);
        Vec3::new(xz.x, y, xz.y)
    }

    /// Length in cells of a distance in metres, rounded.
    pub fn cells(&self, metres: f32) -> i32 {
        (metres / self.cell_m).round() as i32
    }
}

/// A rectangular window of map cells: rows `[r0, r0 + rows)` × columns `[c0, c0 + cols)`,
/// indexed row-major for dense per-window arrays (planning fields, morphology).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridWindow {
    /// First row.
    pub r0: i32,
    /// First column.
    pub c0: i32,
    /// Rows.
    pub rows: i32,
    /// Columns.
    pub cols: i32,
}

impl GridWindow {
    /// The square window of side `len` centred on `at`.
    pub fn centred(at: Cell, len: i32) -> GridWindow {
        GridWindow {
            r0: at.r - len / 2,
            c0: at.c - len / 2,
            rows: len,
            cols: len,
        }
    }

    /// Cells in the window.
    pub fn area(&self) -> usize {
        (self.rows.max(0) * self.cols.max(0)) as usize
    }

    /// Whether a map cell is inside.
    pub fn contains(&self, cell: Cell) -> bool {
        self.index(cell).is_some()
    }

    /// Row-major index of a map cell, if inside.
    pub fn index(&self, cell: Cell) -> Option<usize> {
        let (r, c) = (cell.r - self.r0, cell.c - self.c0);
        (r >= 0 && c >= 0 && r < self.rows && c < self.cols).then(|| (r * self.cols + c) as usize)
    }

    /// The map cell of a row-major index.
    pub fn cell(&self, k: usize) -> Cell {
        Cell::new(
            self.r0 + k as i32 / self.cols,
            self.c0 + k as i32 % self.cols,
        )
    }

    /// Whether the inclusive cell bounds overlap the window.
    pub fn overlaps(&self, b: CellBounds) -> bool {
        b.r1 >= self.r0
            && b.r0 < self.r0 + self.rows
            && b.c1 >= self.c0
            && b.c0 < self.c0 + self.cols
    }
}

/// Inclusive cell bounds: rows `r0..=r1`, columns `c0..=c1`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CellBounds {
    /// First row.
    pub r0: i32,
    /// Last row.
    pub r1: i32,
    /// First column.
    pub c0: i32,
    /// Last column.
    pub c1: i32,
}

impl CellBounds {
    /// The bounds of one cell.
    pub fn of(cell: Cell) -> CellBounds {
        CellBounds {
            r0: cell.r,
            r1: cell.r,
            c0: cell.c,
            c1: cell.c,
        }
    }

    /// `bounds` (none yet: `None`) grown to contain `cell`.
    pub fn grown(bounds: Option<CellBounds>, cell: Cell) -> CellBounds {
        match bounds {
            None => CellBounds::of(cell),
            Some(b) => CellBounds {
                r0: b.r0.min(cell.r),
                r1: b.r1.max(cell.r),
                c0: b.c0.min(cell.c),
                c1: b.c1.max(cell.c),
            },
        }
    }

    /// The window these bounds cover.
    pub fn window(&self) -> GridWindow {
        GridWindow {
            r0: self.r0,
            c0: self.c0,
            rows: self.r1 - self.r0 + 1,
            cols: self.c1 - self.c0 + 1,
        }
    }
}

/// `x.floor() as i32` for |x| < 2³¹, without the libm call `f32::floor` becomes on baseline
/// x86-64 nor the saturation checks of `as` (the projection calls it for every depth pixel,
/// and the checks cost more than the arithmetic). Beyond that range the result is clamped to
/// [−2³¹, 2³¹ − 128], and NaN gives −2³¹.
#[inline]
// Not `clamp`: it keeps NaN, which `to_int_unchecked` must not see.
#[allow(clippy::manual_clamp)]
fn floor_i32(x: f32) -> i32 {
    let x = x.max(-2147483648.0).min(2147483520.0);
    // SAFETY: clamped into i32's range, NaN mapped to the low end (f32::max drops NaN).
    let t = unsafe { x.to_int_unchecked::<i32>() };
    t - (((t as f32) > x) as i32)
}

/// A window of a bit layer as rows of 64-bit words: bit i of word j of row r is the cell at
/// window row r, column 64 j + i; bits past the window's last column are 0.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BitWindow {
    /// The window.
    pub window: GridWindow,
    /// Words per row.
    pub stride: usize,
    /// The rows' words, row after row.
    pub words: Vec<u64>,
}

/// The word with bits `lo..lo + len` set (`len` in 1..=64, `lo + len` ≤ 64): a run of
/// columns within one tile row or one window word.
pub fn bit_run(lo: u32, len: u32) -> u64 {
    (u64::MAX >> (64 - len)) << lo
}

/// The valid bits of word `j` of a row `cols` cells long.
fn valid_bits(cols: usize, j: usize) -> u64 {
    bit_run(0, (cols - 64 * j).min(64) as u32)
}

impl BitWindow {
    /// A window with every cell clear.
    pub fn new(window: GridWindow) -> BitWindow {
        let stride = (window.cols.max(0) as usize).div_ceil(64);
        BitWindow {
            window,
            stride,
            words: vec![0; stride * window.rows.max(0) as usize],
        }
    }

    /// The words of window row `r`.
    pub fn row(&self, r: usize) -> &[u64] {
        &self.words[r * self.stride..(r + 1) * self.stride]
    }

    /// The valid bits of word `j` of a row (all but the last word's columns past the window).
    pub fn word_mask(&self, j: usize) -> u64 {
        valid_bits(self.window.cols as usize, j)
    }

    /// Sets the cell of row-major window index `k`.
    pub fn set(&mut self, k: usize) {
        let cols = self.window.cols as usize;
        let (r, c) = (k / cols, k % cols);
        self.words[r * self.stride + c / 64] |= 1 << (c % 64);
    }

    /// Whether the cell at window row `r`, column `c` is set.
    pub fn get(&self, r: usize, c: usize) -> bool {
        self.words[r * self.stride + c / 64] >> (c % 64) & 1 == 1
    }

    /// Calls `f(k)` for every set cell, `k` its row-major window index, in index order.
    pub fn for_each_set(&self, mut f: impl FnMut(usize)) {
        let cols = self.window.cols.max(0) as usize;
        for (r, row) in self.words.chunks_exact(self.stride.max(1)).enumerate() {
            for (j, &word) in row.iter().enumerate() {
                let mut word = word;
                while word != 0 {
                    f(r * cols + 64 * j + word.trailing_zeros() as usize);
                    word &= word - 1;
                }
            }
        }
    }
}

/// How a cell type is stored in a tile.
pub trait CellValue: Copy + PartialEq + Send + Sync + 'static {
    /// A tile of 64 × 64 cells.
    type Tile: Clone + Send + Sync;
    /// The value of never-written cells.
    const EMPTY: Self;
    /// A tile of empty cells.
    fn new_tile() -> Box<Self::Tile>;
    /// Reads cell `k` (row-major in the tile).
    fn read(tile: &Self::Tile, k: usize) -> Self;
    /// Writes cell `k`.
    fn write(tile: &mut Self::Tile, k: usize, v: Self);
}

/// One bit per cell: 64 words of 64 bits per tile (512 bytes).
impl CellValue for bool {
    type Tile = [u64; TILE as usize];
    const EMPTY: bool = false;
    fn new_tile() -> Box<Self::Tile> {
        Box::new([0; TILE as usize])
    }
    fn read(tile: &Self::Tile, k: usize) -> bool {
        tile[k / 64] >> (k % 64) & 1 == 1
    }
    fn write(tile: &mut Self::Tile, k: usize, v: bool) {
        let bit = 1u64 << (k % 64);
        if v {
            tile[k / 64] |= bit
        } else {
            tile[k / 64] &= !bit
        }
    }
}

macro_rules! plain_cells {
    ($($t:ty = $empty:expr),*) => {$(
        impl CellValue for $t {
            type Tile = [$t; TILE_CELLS];
            const EMPTY: $t = $empty;
            fn new_tile() -> Box<Self::Tile> {
                Box::new([$empty; TILE_CELLS])
            }
            fn read(tile: &Self::Tile, k: usize) -> $t {
                tile[k]
            }
            fn write(tile: &mut Self::Tile, k: usize, v: $t) {
                tile[k] = v;
            }
        }
    )*};
}

plain_cells!(u8 = 0, u16 = 0, f32 = 0.0);

/// A sparse map layer of `T` cells; unwritten cells read `T::EMPTY`.
#[derive(Clone)]
pub struct TiledGrid<T: CellValue> {
    tiles: TileMap<Box<T::Tile>>,
}

impl<T: CellValue> Default for TiledGrid<T> {
    fn default() -> Self {
        TiledGrid {
            tiles: TileMap::default(),
        }
    }
}

fn split(cell: Cell) -> ((i32, i32), usize) {
    let (tr, tc) = (cell.r.div_euclid(TILE), cell.c.div_euclid(TILE));
    let (lr, lc) = (cell.r.rem_euclid(TILE), cell.c.rem_euclid(TILE));
    ((tr, tc), (lr * TILE + lc) as usize)
}

impl<T: CellValue> TiledGrid<T> {
    /// An empty layer.
    pub fn new() -> Self {
        Self::default()
    }

    /// The value of a cell.
    pub fn get(&self, cell: Cell) -> T {
        let (t, k) = split(cell);
        self.tiles.get(&t).map_or(T::EMPTY, |tile| T::read(tile, k))
    }

    /// Sets a cell, allocating its tile on first write of a non-empty value.
    pub fn set(&mut self, cell: Cell, v: T) {
        let (t, k) = split(cell);
        if v == T::EMPTY {
            if let Some(tile) = self.tiles.get_mut(&t) {
                T::write(tile, k, v);
            }
            return;
        }
        T::write(self.tiles.entry(t).or_insert_with(T::new_tile), k, v);
    }

    /// Applies `f` to a cell's value and stores the result.
    pub fn update(&mut self, cell: Cell, f: impl FnOnce(T) -> T) {
        let v = f(self.get(cell));
        self.set(cell, v);
    }

    /// Calls `f(cell, value)` for every cell of the window `[r0, r1) × [c0, c1)`, row by row;
    /// tiles are looked up once per run of cells that share one.
    pub fn for_each_in(&self, r0: i32, r1: i32, c0: i32, c1: i32, mut f: impl FnMut(Cell, T)) {
        for r in r0..r1 {
            let mut c = c0;
            while c < c1 {
                let (t, k0) = split(Cell { r, c });
                let run_end = ((t.1 + 1) * TILE).min(c1);
                match self.tiles.get(&t) {
                    Some(tile) => {
                        for (i, cc) in (c..run_end).enumerate() {
                            f(Cell { r, c: cc }, T::read(tile, k0 + i));
                        }
                    }
                    None => {
                        for cc in c..run_end {
                            f(Cell { r, c: cc }, T::EMPTY);
                        }
                    }
                }
                c = run_end;
            }
        }
    }

    /// Calls `f(cell, value)` for every written (non-empty) cell of the window
    /// `[r0, r1) × [c0, c1)`, tile by tile; tiles never written cost nothing.
    pub fn for_each_nonempty_in(
        &self,
        r0: i32,
        r1: i32,
        c0: i32,
        c1: i32,
        mut f: impl FnMut(Cell, T),
    ) {
        if r0 >= r1 || c0 >= c1 {
            return;
        }
        for tr in r0.div_euclid(TILE)..=(r1 - 1).div_euclid(TILE) {
            for tc in c0.div_euclid(TILE)..=(c1 - 1).div_euclid(TILE) {
                let Some(tile) = self.tiles.get(&(tr, tc)) else {
                    continue;
                };
                for r in r0.max(tr * TILE)..r1.min((tr + 1) * TILE) {
                    for c in c0.max(tc * TILE)..c1.min((tc + 1) * TILE) {
                        let k = ((r - tr * TILE) * TILE + (c - tc * TILE)) as usize;
                        let v = T::read(tile, k);
                        if v != T::EMPTY {
                            f(Cell { r, c }, v);
                        }
                    }
                }
            }
        }
    }

    /// Calls `f(cell, value)` for every cell of a window (see [`TiledGrid::for_each_in`]).
    pub fn for_each_in_window(&self, w: &GridWindow, f: impl FnMut(Cell, T)) {
        self.for_each_in(w.r0, w.r0 + w.rows, w.c0, w.c0 + w.cols, f);
    }

    /// The window's cells as a dense row-major array.
    pub fn dense(&self, w: &GridWindow) -> Vec<T> {
        let mut out = Vec::with_capacity(w.area());
        // Visited row by row, so each value lands at the next row-major index.
        self.for_each_in_window(w, |_, v| out.push(v));
        out
    }

    /// Raises the cells of row `r` from column `c0` on to `values` where those are larger
    /// (max-fusion), calling `raised` for each cell that changed; one tile lookup per tile.
    pub fn raise_row(&mut self, r: i32, c0: i32, values: &[T], mut raised: impl FnMut(Cell))
    where
        T: PartialOrd,
    {
        let (mut c, mut rest) = (c0, values);
        while !rest.is_empty() {
            let (t, k0) = split(Cell { r, c });
            let len = ((t.1 + 1) * TILE - c).min(rest.len() as i32) as usize;
            let (run, tail) = rest.split_at(len);
            if run.iter().any(|&v| v > T::EMPTY) {
                let tile = self.tiles.entry(t).or_insert_with(T::new_tile);
                for (i, &v) in run.iter().enumerate() {
                    if v > T::read(tile, k0 + i) {
                        T::write(tile, k0 + i, v);
                        raised(Cell { r, c: c + i as i32 });
                    }
                }
            }
            (c, rest) = (c + len as i32, tail);
        }
    }

    /// Tiles allocated.
    pub fn tile_count(&self) -> usize {
        self.tiles.len()
    }

    /// Heap bytes held by the tiles (approximate: tile payloads only).
    pub fn memory_bytes(&self) -> usize {
        self.tiles.len() * std::mem::size_of::<T::Tile>()
    }
}

impl TiledGrid<bool> {
    /// Calls `f(cell)` for every set cell of the window `[r0, r1) × [c0, c1)`, tile by tile;
    /// a tile row is one 64-bit word, so empty stretches cost one load per 64 cells.
    pub fn for_each_set_in(&self, r0: i32, r1: i32, c0: i32, c1: i32, mut f: impl FnMut(Cell)) {
        if r0 >= r1 || c0 >= c1 {
            return;
        }
        let (tr0, tr1) = (r0.div_euclid(TILE), (r1 - 1).div_euclid(TILE));
        let (tc0, tc1) = (c0.div_euclid(TILE), (c1 - 1).div_euclid(TILE));
        for tr in tr0..=tr1 {
            let rows = (r0.max(tr * TILE), r1.min((tr + 1) * TILE));
            for tc in tc0..=tc1 {
                let Some(tile) = self.tiles.get(&(tr, tc)) else {
                    continue;
                };
                // Columns of this tile inside the window, as a bit mask.
                let (lo, hi) = (
                    c0.max(tc * TILE) - tc * TILE,
                    c1.min((tc + 1) * TILE) - tc * TILE,
                );
                let mask = bit_run(lo as u32, (hi - lo) as u32);
                for r in rows.0..rows.1 {
                    let mut word = tile[(r - tr * TILE) as usize] & mask;
                    while word != 0 {
                        let lc = word.trailing_zeros() as i32;
                        word &= word - 1;
                        f(Cell {
                            r,
                            c: tc * TILE + lc,
                        });
                    }
                }
            }
        }
    }

    /// Sets the cells of row `r` whose bits are set in `bits` (bit k: column 64·`tc` + k, one
    /// tile's row) and returns the bits that were not set before; allocates a tile only when
    /// a cell in it becomes set.
    pub fn set_tile_row(&mut self, r: i32, tc: i32, bits: u64) -> u64 {
        if bits == 0 {
            return 0;
        }
        let (tr, lr) = (r.div_euclid(TILE), r.rem_euclid(TILE) as usize);
        let word = &mut self
            .tiles
            .entry((tr, tc))
            .or_insert_with(<bool as CellValue>::new_tile)[lr];
        let new = bits & !*word;
        *word |= bits;
        new
    }

    /// The window's cells as rows of words (one tile lookup per tile and window row band).
    pub fn bit_window(&self, w: &GridWindow) -> BitWindow {
        let mut out = BitWindow::new(*w);
        if out.words.is_empty() {
            return out;
        }
        // Word j of a row starts at column c0 + 64 j: bits from tile column tc0 + j, shifted
        // down by the window's offset in its tile, and from the next tile column.
        let (tc0, off) = (w.c0.div_euclid(TILE), w.c0.rem_euclid(TILE) as u32);
        let stride = out.stride;
        let mut tiles: Vec<Option<&[u64; TILE as usize]>> = vec![None; stride + 1];
        let mut band = None;
        for (r, row) in (w.r0..).zip(out.words.chunks_exact_mut(stride)) {
            let (tr, lr) = (r.div_euclid(TILE), r.rem_euclid(TILE) as usize);
            if band != Some(tr) {
                band = Some(tr);
                for (j, t) in tiles.iter_mut().enumerate() {
                    *t = self.tiles.get(&(tr, tc0 + j as i32)).map(|t| &**t);
                }
            }
            let word = |j: usize| tiles[j].map_or(0, |t| t[lr]);
            for (j, out) in row.iter_mut().enumerate() {
                *out = if off == 0 {
                    word(j)
                } else {
                    word(j) >> off | word(j + 1) << (64 - off)
                };
            }
            row[stride - 1] &= valid_bits(w.cols as usize, stride - 1);
        }
        out
    }

    /// [`TiledGrid::for_each_set_in`] over a window.
    pub fn for_each_set_in_window(&self, w: &GridWindow, f: impl FnMut(Cell)) {
        self.for_each_set_in(w.r0, w.r0 + w.rows, w.c0, w.c0 + w.cols, f);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_converts_metres_and_cells_both_ways() {
        let f = GridFrame::centred_on(Vec3::new(3.0, 0.0, -2.0), 480);
        let start = f.cell_of(Vec3::new(3.0, 0.0, -2.0));
        assert_eq!(start, Cell::new(240, 240));
        let p = Vec3::new(4.03, 0.0, -1.01);
        let cell = f.cell_of(p);
        assert_eq!(cell, Cell::new(240 + 19, 240 + 20));
        let back = f.centre_xz(cell);
        assert!(
            (back.x - 4.025).abs() < 1e-4 && (back.y + 1.025).abs() < 1e-4,
            "{back}"
        );
        assert_eq!(f.cells(1.0), 20);
    }

    #[test]
    fn tiles_are_allocated_on_first_write_and_values_round_trip() {
        let mut bits = TiledGrid::<bool>::new();
        let mut bytes = TiledGrid::<u8>::new();
        let mut floats = TiledGrid::<f32>::new();
        assert!(!bits.get(Cell::new(-5, 7)));
        bits.set(Cell::new(-5, 7), false);
        assert_eq!(
            bits.tile_count(),
            0,
            "writing the empty value allocates nothing"
        );
        for (k, cell) in [
            Cell::new(-5, 7),
            Cell::new(0, 0),
            Cell::new(63, 64),
            Cell::new(-64, -65),
        ]
        .into_iter()
        .enumerate()
        {
            bits.set(cell, true);
            bytes.set(cell, k as u8 + 1);
            floats.update(cell, |v| v + 0.5 * k as f32 + 0.25);
        }
        assert_eq!(bits.tile_count(), 4);
        assert!(bits.get(Cell::new(63, 64)) && !bits.get(Cell::new(63, 63)));
        assert_eq!(bytes.get(Cell::new(-64, -65)), 4);
        assert_eq!(floats.get(Cell::new(0, 0)), 0.75);
        assert_eq!(bits.memory_bytes(), 4 * 512);
        bits.set(Cell::new(0, 0), false);
        assert!(!bits.get(Cell::new(0, 0)));
    }

    #[test]
    fn floor_i32_is_floor() {
        for x in [
            -2.5f32,
            -2.0,
            -1e-7,
            -0.0,
            0.0,
            0.3,
            1.0,
            7.999,
            1e9,
            -1e9,
            2147483520.0,
            -2147483648.0,
        ] {
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
        }
        assert_eq!(floor_i32(3e9), 2147483520);
        assert_eq!(floor_i32(-3e9), i32::MIN);
        assert_eq!(floor_i32(f32::NAN), i32::MIN);
    }

    #[test]
    fn set_cell_iteration_finds_exactly_the_set_cells_of_a_window() {
        let mut g = TiledGrid::<bool>::new();
        for k in 0..400 {
            let cell = Cell::new((k * 37) % 300 - 150, (k * 91) % 290 - 140);
            g.set(cell, true);
        }
        g.set(Cell::new(-64, 63), true);
        g.set(Cell::new(0, -1), true);
        for (r0, r1, c0, c1) in [
            (-150, 150, -140, 150),
            (-70, 3, -1, 64),
            (0, 1, -1, 0),
            (5, 5, 0, 9),
        ] {
            let mut slow = Vec::new();
            g.for_each_in(r0, r1, c0, c1, |cell, v| {
                if v {
                    slow.push(cell)
                }
            });
            let mut fast = Vec::new();
            g.for_each_set_in(r0, r1, c0, c1, |cell| fast.push(cell));
            fast.sort_unstable_by_key(|c| (c.r, c.c));
            slow.sort_unstable_by_key(|c| (c.r, c.c));
            assert_eq!(fast, slow, "window {r0}..{r1} × {c0}..{c1}");
        }
    }

    #[test]
    fn raising_a_row_keeps_the_larger_values_across_tiles() {
        let mut g = TiledGrid::<u8>::new();
        g.set(Cell::new(5, -1), 9);
        g.set(Cell::new(5, 1), 2);
        let values: Vec<u8> = (0..140).map(|i| (i % 7) as u8).collect();
        let mut raised = Vec::new();
        g.raise_row(5, -3, &values, |c| raised.push(c));
        for (i, &v) in values.iter().enumerate() {
            let c = -3 + i as i32;
            let old = match c {
                -1 => 9,
                1 => 2,
                _ => 0,
            };
            assert_eq!(g.get(Cell::new(5, c)), v.max(old), "column {c}");
            assert_eq!(raised.contains(&Cell::new(5, c)), v > old, "column {c}");
        }
        assert_eq!(g.get(Cell::new(4, 0)), 0);
        assert_eq!(g.tile_count(), 4, "columns −3..=136 touch four tiles");
        let mut none = TiledGrid::<u8>::new();
        none.raise_row(0, 0, &[0; 70], |_| panic!("nothing raised"));
        assert_eq!(none.tile_count(), 0, "all-empty values allocate nothing");
    }

    #[test]
    fn a_bit_window_holds_the_cells_of_the_layer_across_tiles() {
        let mut grid = TiledGrid::<bool>::new();
        let mut state = 7u32;
        for r in -70..90 {
            for c in -130..75 {
                state = state.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                if (state >> 16) % 5 == 0 {
                    grid.set(Cell::new(r, c), true);
                }
            }
        }
        // Windows at every offset within a tile, narrower and wider than a word.
        for (r0, c0, rows, cols) in [
            (-70, -130, 160, 205),
            (-3, -65, 9, 64),
            (5, 1, 70, 63),
            (-1, 63, 2, 1),
        ] {
            let w = GridWindow { r0, c0, rows, cols };
            let bits = grid.bit_window(&w);
            assert_eq!(bits.stride, (cols as usize).div_ceil(64));
            let mut set = Vec::new();
            bits.for_each_set(|k| set.push(k));
            let expected: Vec<usize> = (0..w.area()).filter(|&k| grid.get(w.cell(k))).collect();
            assert_eq!(set, expected, "window {w:?}");
            for r in 0..rows as usize {
                let last = bits.row(r)[bits.stride - 1];
                assert_eq!(
                    last & !bits.word_mask(bits.stride - 1),
                    0,
                    "bits past the columns"
                );
            }
        }
    }

    #[test]
    fn tile_rows_set_their_cells_and_report_the_new_ones() {
        let mut g = TiledGrid::<bool>::new();
        g.set(Cell::new(-3, -62), true);
        assert_eq!(g.set_tile_row(-3, -1, 0), 0);
        assert_eq!(g.tile_count(), 1);
        // Tile column −1 holds columns −64..−1: bit 2 is column −62 (already set).
        let new = g.set_tile_row(-3, -1, 0b1110 | 1 << 63);
        assert_eq!(new, 0b1010 | 1 << 63);
        for c in -64..0 {
            let expect = matches!(c, -63 | -62 | -61 | -1);
            assert_eq!(g.get(Cell::new(-3, c)), expect, "column {c}");
        }
        assert!(!g.get(Cell::new(-2, -62)) && !g.get(Cell::new(-3, 0)));
        assert_eq!(g.set_tile_row(70, 2, 1), 1);
        assert!(g.get(Cell::new(70, 128)));
        assert_eq!(g.tile_count(), 2);
    }

    #[test]
    fn window_iteration_visits_every_cell_once_across_tiles() {
        let mut g = TiledGrid::<u16>::new();
        for r in -70..70 {
            for c in -70..70 {
                if (r + c) % 3 == 0 {
                    g.set(Cell::new(r, c), (r * 1000 + c).unsigned_abs() as u16 + 1);
                }
            }
        }
        let mut seen = 0;
        g.for_each_in(-66, 66, -130, 3, |cell, v| {
            seen += 1;
            let expect = if (cell.r + cell.c) % 3 == 0 && cell.c >= -70 {
                (cell.r * 1000 + cell.c).unsigned_abs() as u16 + 1
            } else {
                0
            };
            assert_eq!(v, expect, "{cell:?}");
        });
        assert_eq!(seen, 132 * 133);
    }
}
