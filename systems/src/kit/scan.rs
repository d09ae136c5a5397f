//! Circular scan: turn left in place and capture, every two 30° turns, the map cells the view
//! sees (and the picture, when it is to be asked about) — six views 60° apart (HuLE-Nav §3.2).

use ferret_components::grid::Cell;
use ferret_components::vlm::VlmView;

/// Views in a circular scan, 60° apart.
pub const SCAN_VIEWS: usize = 6;

/// A circular scan under way: the views captured so far and the map cells each one saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scan {
    /// Turns taken so far (two between captures).
    pub turns: u32,
    /// Captured pictures, in scan order.
    pub views: Vec<VlmView>,
    /// The cells each view saw.
    pub cells: Vec<Vec<Cell>>,
}

/// A finished scan: the pictures (empty when none were taken) and each view's cells.
pub type ScanResult = (Vec<VlmView>, Vec<Vec<Cell>>);

impl Scan {
    /// One step of the scan at the agent's pose: on every second turn, captures the cells the
    /// view sees (`see`) and the picture (`picture`, when given). `None` while the scan goes on
    /// (the agent turns left this step), the result once all views are in.
    pub fn step(
        &mut self,
        see: impl FnOnce() -> Vec<Cell>,
        picture: Option<impl FnOnce() -> VlmView>,
    ) -> Option<ScanResult> {
        if self.turns.is_multiple_of(2) {
            self.cells.push(see());
            if let Some(picture) = picture {
                self.views.push(picture());
            }
        }
        if self.cells.len() < SCAN_VIEWS {
            self.turns += 1;
            return None;
        }
        Some((
            std::mem::take(&mut self.views),
            std::mem::take(&mut self.cells),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scan_captures_six_views_two_turns_apart() {
        let mut scan = Scan::default();
        let mut turns = 0;
        let result = loop {
            let at = scan.turns;
            let see = || vec![Cell::new(0, at as i32)];
            match scan.step(see, Some(VlmView::default)) {
                Some(done) => break done,
                None => turns += 1,
            }
        };
        // Captures at turns 0, 2, …, 10: ten turns between the first and the last view.
        assert_eq!(turns, 10);
        assert_eq!(result.0.len(), SCAN_VIEWS);
        let at: Vec<i32> = result.1.iter().map(|c| c[0].c).collect();
        assert_eq!(at, [0, 2, 4, 6, 8, 10]);
        // Without pictures only the cells are kept.
        let mut cells_only = Scan::default();
        let none: Option<fn() -> VlmView> = None;
        while cells_only.step(Vec::new, none).is_none() {}
        assert!(cells_only.views.is_empty() && cells_only.turns == 10);
    }
}
