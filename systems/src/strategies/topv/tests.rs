//! TopV-Nav's markers, position score, object prompts and crops.

use std::collections::BTreeMap;

use super::prompts::*;
use super::*;
use crate::kit::cells::tests::blob;
use ferret_components::grid::GridWindow;

#[test]
fn markers_are_snapped_and_numbered_by_distance() {
    let topv = TopvNav::default();
    let mut pts = blob(Cell::new(40, 40), 5);
    pts.extend(blob(Cell::new(20, 20), 5));
    let frontier = {
        let mut f = blob(Cell::new(40, 40), 5);
        f.sort_unstable();
        f
    };
    // Navigable everywhere but the first blob's mean, which snaps one cell off.
    let navigable = |c: Cell| c != Cell::new(42, 42);
    let markers = key_area_markers(&topv, &pts, &frontier, Cell::new(0, 0), &[], navigable);
    assert_eq!(markers.len(), 2);
    assert_eq!(markers[0], (1, Cell::new(22, 22), 0));
    assert_eq!(markers[1].0, 2);
    assert_eq!(markers[1].2, 25);
    let m = markers[1].1;
    assert_eq!((m.r - 42).abs().max((m.c - 42).abs()), 1, "{m:?}");
    // Within 1 m of the agent, or of a dropped moving location, an area is not offered.
    let near = key_area_markers(&topv, &pts, &frontier, Cell::new(15, 15), &[], navigable);
    assert_eq!(near.len(), 1);
    let dropped = [Cell::new(40, 45)];
    let left = key_area_markers(&topv, &pts, &frontier, Cell::new(0, 0), &dropped, navigable);
    assert_eq!(left, vec![(1, Cell::new(22, 22), 0)]);
}

#[test]
fn the_position_score_is_a_gaussian_of_sigma_100_cells() {
    let g = Cell::new(0, 0);
    assert!((position_score(g, g, 100.0, false) - 1.0).abs() < 1e-6);
    let one_sigma = position_score(Cell::new(0, 100), g, 100.0, false);
    assert!((one_sigma - (-0.5f32).exp()).abs() < 1e-6);
    let literal = position_score(g, g, 100.0, true);
    assert!((literal - 1.0 / (2.0 * std::f32::consts::PI * 1e4)).abs() < 1e-9);
    // TGN: layout 0.5 vs 0.6, but the first marker lies at the predicted target.
    let markers = [(1, Cell::new(0, 0), 10), (2, Cell::new(0, 200), 10)];
    let layout = BTreeMap::from([(1, 0.5), (2, 0.6)]);
    let pick = |target, literal| {
        choose_marker(&marker_scores(&markers, &layout, target, 100.0, literal)).map(|m| m.0)
    };
    assert_eq!(pick(Some(g), false), Some(1));
    // Without TGN (no target), or with the literal factor, the layout decides.
    assert_eq!(pick(None, false), Some(2));
    assert_eq!(pick(Some(g), true), Some(2));
    // A marker the VLM left unscored counts layout 0.
    let scored = marker_scores(&markers, &BTreeMap::new(), Some(g), 100.0, false);
    assert!((scored[1].2 - (-2.0f32).exp()).abs() < 1e-6);
}

#[test]
fn objects_are_shown_by_confidence_and_similarity() {
    let topv = TopvNav::default();
    let r = BTreeMap::from([(Category::Sink, 0.6), (Category::Sofa, -0.4)]);
    // Target always at conf ≥ 0: 0.6·1 ≥ 0.6.
    assert!(object_shown(
        &topv,
        &r,
        (Category::Toilet, Category::Toilet),
        0.0
    ));
    // Sink: s = 0.8, 0.48 + 0.4·conf ≥ 0.6 from conf 0.3.
    assert!(object_shown(
        &topv,
        &r,
        (Category::Sink, Category::Toilet),
        0.31
    ));
    assert!(!object_shown(
        &topv,
        &r,
        (Category::Sink, Category::Toilet),
        0.29
    ));
    // Sofa: s = 0.3, 0.18 + 0.4 = 0.58 < 0.6 even at conf 1.
    assert!(!object_shown(
        &topv,
        &r,
        (Category::Sofa, Category::Toilet),
        1.0
    ));
}

#[test]
fn a_crop_is_centred_on_the_agent_and_clamped_to_the_map() {
    let full = GridWindow::centred(Cell::new(0, 0), 800);
    let d = DrawnMap::around(full, Cell::new(0, 0), 0.5);
    let c = d.window;
    assert_eq!((c.rows, c.r0, c.c0, d.px_per_cell), (400, -200, -200, 2));
    let edge = DrawnMap::around(full, Cell::new(-390, 390), 0.2).window;
    assert_eq!(
        (edge.r0, edge.c0 + edge.cols),
        (full.r0, full.c0 + full.cols)
    );
    // Ratio 1 is the full map at one pixel a cell.
    assert_eq!(
        DrawnMap::around(full, Cell::new(100, -50), 1.0),
        DrawnMap {
            window: full,
            px_per_cell: 1
        }
    );
    assert_eq!(d.cell_at([401.0, 3.0]), Cell::new(-199, 0));
}
