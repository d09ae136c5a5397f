//! PEANUT's target: when it counts as seen on the map, and what a "no" from the VLM does
//! (PEANUT-LLM's validation, docs/METHODS.md §2.9).

use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::{AgentPose, Odometry};
use ferret_components::episode::{Episode, EpisodeEnded};
use ferret_components::grid::{Cell, GridFrame, GridWindow};
use ferret_components::maps::{MapFrame, SemanticMaps};
use ferret_components::objects::RejectedTargets;
use ferret_components::vlm::VerifyTarget;
use ferret_scenes::Category;
use glam::Vec2;

use super::{PeanutState, REASK_AWAY_M};
use crate::kit::cells::{dilate, erode};
use crate::kit::requests::Asking;
use crate::kit::target_check::{TargetCheck, target_cells, target_goal};

/// PEANUT's target-seen rule over the window (its `agent_state.update_goal_map`): the target's
/// cells away from rejections still in force, eroded three times and dilated once by the cross
/// (not for tv, too thin), without cells that hold another goal category; the largest
/// component.
pub fn seen_target(
    semantic: &SemanticMaps,
    target: Category,
    window: &GridWindow,
    frame: &GridFrame,
    rejected: &[Vec2],
) -> Vec<Cell> {
    let mut cells = target_cells(semantic, target, window, frame, rejected);
    if target != Category::TvMonitor {
        cells = dilate(erode(cells, 3), 1);
    }
    // agent_state.update_goal_map: cells that hold another goal category are not the target.
    cells.retain(|&c| {
        semantic
            .classes
            .iter()
            .zip(&semantic.layers)
            .all(|(&k, layer)| k == target || k.goal_id().is_none() || layer.get(c) == 0)
    });
    target_goal(cells)
}

/// What `read_peanut_verdict` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct ReadPeanutVerdictQuery {
    state: &'static mut PeanutState,
    check: &'static mut TargetCheck,
    slot: &'static mut Asking<VerifyTarget>,
    rejected: &'static mut RejectedTargets,
    semantic: &'static mut SemanticMaps,
    episode: &'static Episode,
    frame: &'static MapFrame,
    pose: &'static AgentPose,
    odometry: &'static Odometry,
}

/// Books a validation's verdict (Reason, Read): "no" clears the target's cells within 1 m of
/// the asked candidate and blacklists them (METHODS §2.9, our choice).
pub fn read_peanut_verdict(mut agents: Query<ReadPeanutVerdictQuery, Without<EpisodeEnded>>) {
    for ReadPeanutVerdictQueryItem {
        mut state,
        mut check,
        mut slot,
        mut rejected,
        mut semantic,
        episode,
        frame,
        pose,
        odometry,
    } in &mut agents
    {
        let steps = odometry.steps;
        if check.read(&mut slot, &mut rejected, steps, || None) != Some(false) {
            continue;
        }
        let Some(&centre) = rejected.0.last() else {
            continue;
        };
        state
            .rejections
            .push((Vec2::new(pose.position.x, pose.position.z), steps));
        let target = episode.spec.category;
        let Some(k) = semantic.classes.iter().position(|&c| c == target) else {
            continue;
        };
        let frame = frame.0;
        let reach = frame.cells(REASK_AWAY_M);
        let at = frame.cell_of(glam::Vec3::new(centre.x, 0.0, centre.y));
        let window = GridWindow::centred(at, 2 * reach + 1);
        let mut doomed = Vec::new();
        semantic.layers[k].for_each_in_window(&window, |c, v| {
            if v > 0 && frame.centre_xz(c).distance(centre) <= REASK_AWAY_M {
                doomed.push(c);
            }
        });
        for c in doomed {
            semantic.layers[k].set(c, 0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kit::cells::tests::blob;

    #[test]
    fn the_target_is_seen_once_its_layer_survives_three_erosions_tv_excepted() {
        let frame = GridFrame::centred_on(glam::Vec3::ZERO, 480);
        let window = GridWindow::centred(Cell::new(240, 240), 480);
        let mut maps = SemanticMaps::new(&[Category::Chair, Category::TvMonitor, Category::Bed]);
        let paint = |maps: &mut SemanticMaps, k: usize, cells: Vec<Cell>| {
            for c in cells {
                maps.layers[k].set(c, 255);
            }
        };
        // A 6 × 6 chair blob does not survive three erosions; a 9 × 9 one leaves 3 × 3, dilated
        // by the cross to 21 cells.
        paint(&mut maps, 0, blob(Cell::new(100, 100), 6));
        assert!(seen_target(&maps, Category::Chair, &window, &frame, &[]).is_empty());
        paint(&mut maps, 0, blob(Cell::new(200, 200), 9));
        let seen = seen_target(&maps, Category::Chair, &window, &frame, &[]);
        assert_eq!(seen.len(), 21);
        assert!(seen.contains(&Cell::new(202, 204)) && !seen.contains(&Cell::new(202, 202)));
        // Cells that also hold a bed (a goal category) are not the chair.
        paint(&mut maps, 2, vec![Cell::new(204, 204)]);
        let seen = seen_target(&maps, Category::Chair, &window, &frame, &[]);
        assert_eq!(seen.len(), 20);
        // A rejection in force near it hides it.
        let centre = frame.centre_xz(Cell::new(204, 204));
        assert!(seen_target(&maps, Category::Chair, &window, &frame, &[centre]).is_empty());
        // A tv is thin: kept as mapped.
        paint(&mut maps, 1, blob(Cell::new(50, 50), 2));
        assert_eq!(
            seen_target(&maps, Category::TvMonitor, &window, &frame, &[]),
            blob(Cell::new(50, 50), 2)
        );
    }
}
