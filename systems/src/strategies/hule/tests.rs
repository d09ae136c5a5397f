//! HuLE-Nav's equations and observation points against hand-worked values.

use super::*;
use ferret_components::grid::TiledGrid;

fn hule() -> HuleNav {
    HuleNav::default()
}

#[test]
fn eq7_picks_the_frontier_the_equations_say() {
    // Frontier a: a scan scored its direction 0.5, the agent lingered 6 cells from it
    // (10 steps), no object near. Frontier b: direction 0.3, an object of relevance 0.8
    // 3 cells away, far from the path, twice as far by FMM.
    let (a, b) = (Cell::new(0, 50), Cell::new(0, 120));
    let mut layers = ValueLayers::default();
    add_direction_score(&mut layers, &[a], 0.5);
    add_direction_score(&mut layers, &[b], 0.3);
    let path = vec![Cell::new(0, 44); 10];
    let objects = vec![(0.8, vec![Cell::new(3, 120), Cell::new(4, 120)])];
    let r = 30.0;
    let terms = |w: Cell, d: f32| HuleTerms {
        direction: direction_value(&layers, w),
        trajectory: trajectory_value(&path, w, r, 10.0),
        object: object_value(&objects, w, r),
        distance: d,
    };
    let (ta, tb) = (terms(a, 0.5), terms(b, 1.0));
    // S_t(a) = −(1 − 6/30)·10/20 = −0.4; S_o(b) = 0.8·(1 − 3/30) = 0.72.
    assert!((ta.trajectory + 0.4).abs() < 1e-6, "{ta:?}");
    assert!((tb.object - 0.72).abs() < 1e-6, "{tb:?}");
    assert_eq!((ta.object, tb.trajectory), (0.0, 0.0));
    // Eq. 7: a = 0.5 − 0.5·0.4 − 0.1·0.5 = 0.25; b = 0.3 + 0.3·0.72 − 0.1 = 0.416.
    let h = hule();
    assert!((h.score(&ta) - 0.25).abs() < 1e-6);
    assert!((h.score(&tb) - 0.416).abs() < 1e-6);
    assert_eq!(choose_long_term_goal(&h, &[(a, ta), (b, tb)]), Some(b));
    // Without the object map b scores 0.2 and a wins; without the trajectory map a scores
    // 0.45 and wins too.
    let no_object = HuleNav {
        object_map: false,
        ..hule()
    };
    assert_eq!(
        choose_long_term_goal(&no_object, &[(a, ta), (b, tb)]),
        Some(a)
    );
    let no_trajectory = HuleNav {
        trajectory_map: false,
        ..hule()
    };
    assert_eq!(
        choose_long_term_goal(&no_trajectory, &[(a, ta), (b, tb)]),
        Some(a)
    );
}

#[test]
fn the_object_value_keeps_the_strongest_term_and_its_sign() {
    let p = Cell::new(0, 0);
    // A toilet (R = −0.6) 3 cells away outweighs a towel (R = 0.5) 15 cells away.
    let objects = vec![(0.5, vec![Cell::new(0, 15)]), (-0.6, vec![Cell::new(0, 3)])];
    let v = object_value(&objects, p, 30.0);
    assert!((v + 0.6 * 0.9).abs() < 1e-6, "{v}");
    assert_eq!(object_value(&[(0.9, vec![Cell::new(0, 31)])], p, 30.0), 0.0);
}

#[test]
fn trajectory_value_saturates_with_lingering() {
    let p = Cell::new(0, 0);
    let once = trajectory_value(&[Cell::new(0, 0)], p, 30.0, 10.0);
    let often = trajectory_value(&vec![Cell::new(0, 0); 90], p, 30.0, 10.0);
    assert!((once + 1.0 / 11.0).abs() < 1e-6);
    assert!((often + 0.9).abs() < 1e-6);
    assert_eq!(trajectory_value(&[Cell::new(0, 40)], p, 30.0, 10.0), 0.0);
}

#[test]
fn overlapping_views_average_their_direction_scores() {
    let mut layers = ValueLayers::default();
    let (shared, alone) = (Cell::new(0, 0), Cell::new(0, 3));
    add_direction_score(&mut layers, &[shared, alone], 0.6);
    add_direction_score(&mut layers, &[shared], 0.2);
    assert!((direction_value(&layers, shared) - 0.4).abs() < 1e-6);
    assert!((direction_value(&layers, alone) - 0.6).abs() < 1e-6);
    // An unscanned cell takes the mean of the scanned ones within 5 cells.
    assert!((direction_value(&layers, Cell::new(0, 6)) - 0.6).abs() < 1e-6);
    assert!((direction_value(&layers, Cell::new(0, 2)) - 0.5).abs() < 1e-6);
    assert_eq!(direction_value(&layers, Cell::new(0, 20)), 0.0);
}

#[test]
fn observation_points_need_a_new_frontier_in_sight() {
    let mut obstacle = TiledGrid::new();
    for r in -50..50 {
        obstacle.set(Cell::new(r, 30), true);
    }
    let agent = Cell::new(0, 0);
    let open = Cell::new(0, -60);
    let walled = Cell::new(0, 60);
    assert!(is_observation_point(agent, &[], &[open], &obstacle));
    assert!(!is_observation_point(agent, &[], &[walled], &obstacle));
    // An earlier point that saw the frontier, or one closer than 2 m, rules it out.
    assert!(!is_observation_point(
        agent,
        &[Cell::new(0, -100)],
        &[open],
        &obstacle
    ));
    assert!(!is_observation_point(
        agent,
        &[Cell::new(20, 0)],
        &[Cell::new(0, -60)],
        &obstacle
    ));
    // Farther than 100 cells is out of sight.
    assert!(!is_observation_point(
        agent,
        &[],
        &[Cell::new(0, -101)],
        &obstacle
    ));
}
