//! `l3mvn`: L3MVN-like, zero-shot (METHODS.md §2.5). SemExp mapping with a semantic layer per
//! map category; up to 4 frontiers in cost order, each scored by the objects mapped within 4 m
//! of it through the VLM's object-relevance answers (standing in for its language model:
//! softmax over the goal labels of Σ R(label, object), the target's entry), with L3MVN's
//! thresholds; once the target is mapped, its largest component is the goal.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::agent::Stepping;
use ferret_components::agent::{Action, AgentPose, NextAction, Odometry};
use ferret_components::episode::{Episode, EpisodeEnded, EpisodeRng};
use ferret_components::grid::{Cell, GridWindow};
use ferret_components::maps::{Frontiers, MapFrame, MappingConfig, ObstacleMap, SemanticMaps};
use ferret_components::planning::{CollisionMap, NavGoal, PlannerConfig, PlannerState, VisitedMap};
use ferret_components::strategy::{StrategyRegistry, parse_params};
use ferret_components::vlm::{VlmAnswer, VlmQuery, VlmReply, VlmRequest};
use ferret_scenes::Category;
use ferret_scenes::geodesic::Until;
use rand::Rng;
use serde::Deserialize;

use crate::planning::{PlanMaps, goal_field, planner_components, traversable};
use crate::schedule::{Step, StepSet};

/// The map categories of L3MVN and HuLE-Nav that ferret has (METHODS.md §2.6 table).
pub const MAP_CATEGORIES: [Category; 17] = [
    Category::Chair,
    Category::Sofa,
    Category::Plant,
    Category::Bed,
    Category::Toilet,
    Category::TvMonitor,
    Category::Bathtub,
    Category::Shower,
    Category::Fireplace,
    Category::Refrigerator,
    Category::Oven,
    Category::Microwave,
    Category::Washer,
    Category::Towel,
    Category::Sink,
    Category::ChestOfDrawers,
    Category::Table,
];

/// Frontiers scored per decision (L3MVN).
const MAX_FRONTIERS: usize = 4;
/// Objects count for a frontier within this window around its waypoint (cells; 4 m).
const OBJECT_WINDOW_CELLS: i32 = 80;
/// L3MVN's thresholds: take the best above this …
const TAKE_BEST_ABOVE: f32 = 0.3;
/// … else the first (cost order) above this.
const TAKE_FIRST_ABOVE: f32 = 0.1;

/// L3MVN parameters and state.
#[derive(Component, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct L3mvn {
    /// Detector profile (`noisy` or `ground_truth`).
    pub detector: String,
    /// Steps between frontier choices (the global step).
    pub reselect_every: u32,
    /// The relevance requests in flight, one per goal label.
    #[serde(skip)]
    pub asking: Vec<(Category, Entity)>,
    /// R(label, object) per goal label, once answered (failed labels stay empty).
    #[serde(skip)]
    pub relevance: Vec<(Category, Vec<(Category, f32)>)>,
    /// Whether the start questions were asked.
    #[serde(skip)]
    pub asked: bool,
    /// Step of the last frontier choice.
    #[serde(skip)]
    pub chosen_at: u32,
}

impl Default for L3mvn {
    fn default() -> Self {
        L3mvn {
            detector: "noisy".into(),
            reselect_every: 25,
            asking: Vec::new(),
            relevance: Vec::new(),
            asked: false,
            chosen_at: 0,
        }
    }
}

/// Registers `l3mvn` and its systems.
pub struct L3mvnPlugin;

impl Plugin for L3mvnPlugin {
    fn build(&self, app: &mut App) {
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register("l3mvn", |agent, params| {
                let l3mvn = parse_params::<L3mvn>(params)?;
                let detector = l3mvn.detector.clone();
                agent.insert(l3mvn);
                super::insert_perception(
                    agent,
                    &detector,
                    Some(&MAP_CATEGORIES),
                    MappingConfig::default(),
                    false,
                )?;
                agent.insert(planner_components(PlannerConfig::default()));
                Ok(())
            });
        app.add_systems(
            Step,
            (ask_relevance_l3mvn, read_relevance_l3mvn, decide_l3mvn)
                .chain()
                .in_set(StepSet::Decide),
        );
    }
}

/// At the first step, asks the relevance of every map category to each goal label.
#[allow(clippy::type_complexity)]
pub fn ask_relevance_l3mvn(
    mut commands: Commands,
    mut agents: Query<(Entity, &mut L3mvn, &Episode, &Odometry), Stepping>,
) {
    for (entity, mut l3mvn, episode, odometry) in &mut agents {
        if l3mvn.asked {
            continue;
        }
        l3mvn.asked = true;
        for label in Category::GOALS {
            let request = commands
                .spawn(VlmRequest::new(
                    entity,
                    episode,
                    odometry.steps,
                    VlmQuery::ObjectRelevance {
                        target: label,
                        categories: MAP_CATEGORIES.to_vec(),
                    },
                ))
                .id();
            l3mvn.asking.push((label, request));
        }
    }
}

/// Stores the relevance answers as they come back (a failed label scores every object 0).
pub fn read_relevance_l3mvn(
    mut commands: Commands,
    replies: Query<&VlmReply>,
    mut agents: Query<&mut L3mvn, Without<EpisodeEnded>>,
) {
    for mut l3mvn in &mut agents {
        let mut waiting = Vec::new();
        for (label, request) in std::mem::take(&mut l3mvn.asking) {
            match super::take_reply(&mut commands, &replies, Some(request)) {
                Some(answer) => {
                    let scores = match answer {
                        Some(VlmAnswer::Relevance(r)) => r.into_iter().collect(),
                        _ => Vec::new(),
                    };
                    l3mvn.relevance.push((label, scores));
                }
                None => waiting.push((label, request)),
            }
        }
        l3mvn.asking = waiting;
        l3mvn.relevance.sort_by_key(|(c, _)| *c as u8);
    }
}

/// The categories with a mapped cell in the 80 × 80-cell window around a waypoint.
pub fn objects_near(maps: &SemanticMaps, waypoint: Cell) -> Vec<Category> {
    let window = GridWindow::centred(waypoint, OBJECT_WINDOW_CELLS);
    maps.classes
        .iter()
        .zip(&maps.layers)
        .filter(|(_, layer)| {
            let mut any = false;
            layer.for_each_in_window(&window, |_, v| any |= v > 0);
            any
        })
        .map(|(c, _)| *c)
        .collect()
}

/// The target's softmax probability over the goal labels of Σ_objects R(label, object).
pub fn frontier_text_score(
    relevance: &[(Category, Vec<(Category, f32)>)],
    objects: &[Category],
    target: Category,
) -> f32 {
    let logits: Vec<(Category, f32)> = relevance
        .iter()
        .map(|(label, r)| {
            let s: f32 = objects
                .iter()
                .map(|o| r.iter().find(|(c, _)| c == o).map_or(0.0, |x| x.1))
                .sum();
            (*label, s)
        })
        .collect();
    let m = logits.iter().map(|l| l.1).fold(f32::NEG_INFINITY, f32::max);
    let sum: f32 = logits.iter().map(|l| (l.1 - m).exp()).sum();
    logits
        .iter()
        .find(|(c, _)| *c == target)
        .map_or(0.0, |l| (l.1 - m).exp() / sum)
}

/// L3MVN's choice among frontiers in cost order with their scores: the best above 0.3, else
/// the first above 0.1, else the first.
pub fn choose_l3mvn(scored: &[(Cell, f32)]) -> Option<Cell> {
    let best = scored
        .iter()
        .copied()
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))?;
    if best.1 > TAKE_BEST_ABOVE {
        return Some(best.0);
    }
    scored
        .iter()
        .find(|(_, s)| *s > TAKE_FIRST_ABOVE)
        .or(scored.first())
        .map(|(c, _)| *c)
}

/// The target's largest mapped component, else a frontier by L3MVN's rule (Decide).
#[allow(clippy::type_complexity)]
pub fn decide_l3mvn(
    mut agents: Query<
        (
            &mut L3mvn,
            &Episode,
            (&MapFrame, &AgentPose, &Odometry),
            (&SemanticMaps, &mut Frontiers),
            (&ObstacleMap, &CollisionMap, &VisitedMap),
            (&PlannerConfig, &PlannerState),
            &mut EpisodeRng,
            &mut NavGoal,
            &mut NextAction,
        ),
        Stepping,
    >,
) {
    agents.par_iter_mut().for_each(
        |(
            mut l3mvn,
            episode,
            (frame, pose, odometry),
            (maps, mut frontiers),
            (obstacle, collision, visited),
            (config, state),
            mut rng,
            mut goal,
            mut next,
        )| {
            if !l3mvn.asking.is_empty() {
                // Waiting for the start answers: look around meanwhile.
                next.0 = Some(Action::TurnLeft);
                return;
            }
            let agent = frame.0.cell_of(pose.position);
            let window = GridWindow::centred(agent, config.window_cells);
            let target = episode.spec.category;
            if let Some(layer) = maps.layer(target) {
                let comp = super::largest_component(layer, &window);
                if !comp.is_empty() {
                    goal.set(comp, true);
                    return;
                }
            }
            let due = odometry.steps >= l3mvn.chosen_at + l3mvn.reselect_every;
            if !goal.cells.is_empty() && !due && !state.at_goal && !state.unreachable {
                return;
            }
            l3mvn.chosen_at = odometry.steps;
            super::note_reached(&mut frontiers, &goal, state);
            let plan = PlanMaps::of(obstacle, collision, None, visited);
            let trav = traversable(window, &plan, true, config, agent);
            let field = goal_field(window, &trav, &[agent], 0, Until::Done);
            let mut by_cost: Vec<(f32, Cell)> = frontiers
                .clusters
                .iter()
                .filter(|f| super::unreached(&frontiers, f.waypoint))
                .filter_map(|f| {
                    let d = field[window.index(f.waypoint)?];
                    (d.is_finite() && d >= super::MIN_FRONTIER_CELLS).then_some((d, f.waypoint))
                })
                .collect();
            by_cost.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            by_cost.truncate(MAX_FRONTIERS);
            let max_cost = by_cost.iter().map(|c| c.0).fold(0.0f32, f32::max).max(1e-6);
            let scored: Vec<(Cell, f32)> = by_cost
                .iter()
                .map(|&(cost, w)| {
                    let objects = objects_near(maps, w);
                    let s = if objects.is_empty() || l3mvn.relevance.is_empty() {
                        0.1 + 0.1 * cost / max_cost
                    } else {
                        frontier_text_score(&l3mvn.relevance, &objects, target)
                    };
                    (w, s)
                })
                .collect();
            match choose_l3mvn(&scored) {
                Some(w) => goal.set(vec![w], false),
                None => {
                    // No frontier: a random cell of the window (L3MVN).
                    let half = config.window_cells / 2;
                    let c = Cell::new(
                        agent.r + rng.0.random_range(-half..half),
                        agent.c + rng.0.random_range(-half..half),
                    );
                    goal.set(vec![c], false);
                }
            }
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferret_components::priors::Priors;

    fn relevance() -> Vec<(Category, Vec<(Category, f32)>)> {
        let p = Priors::embedded();
        Category::GOALS
            .iter()
            .map(|&l| {
                (
                    l,
                    MAP_CATEGORIES
                        .iter()
                        .map(|&o| (o, p.relevance(l, o)))
                        .collect(),
                )
            })
            .collect()
    }

    #[test]
    fn frontier_scores_follow_the_objects_near_them() {
        let r = relevance();
        // Near a sink and a towel the toilet is the likely label; near a sofa and a table it is
        // not.
        let bathroom =
            frontier_text_score(&r, &[Category::Sink, Category::Towel], Category::Toilet);
        let living = frontier_text_score(&r, &[Category::Sofa, Category::Table], Category::Toilet);
        assert!(
            bathroom > TAKE_BEST_ABOVE && living < TAKE_FIRST_ABOVE,
            "{bathroom} {living}"
        );
        let total: f32 = Category::GOALS
            .iter()
            .map(|&t| frontier_text_score(&r, &[Category::Sink], t))
            .sum();
        assert!((total - 1.0).abs() < 1e-5);
    }

    #[test]
    fn the_choice_applies_l3mvns_thresholds() {
        let (a, b, c) = (Cell::new(0, 0), Cell::new(0, 10), Cell::new(0, 20));
        assert_eq!(choose_l3mvn(&[(a, 0.2), (b, 0.5), (c, 0.4)]), Some(b));
        assert_eq!(choose_l3mvn(&[(a, 0.05), (b, 0.2), (c, 0.25)]), Some(b));
        assert_eq!(choose_l3mvn(&[(a, 0.05), (b, 0.08)]), Some(a));
        assert_eq!(choose_l3mvn(&[]), None);
    }

    #[test]
    fn objects_are_the_categories_mapped_within_four_metres() {
        let mut maps = SemanticMaps::new(&MAP_CATEGORIES);
        let sink = MAP_CATEGORIES
            .iter()
            .position(|&c| c == Category::Sink)
            .unwrap();
        let sofa = MAP_CATEGORIES
            .iter()
            .position(|&c| c == Category::Sofa)
            .unwrap();
        maps.layers[sink].set(Cell::new(30, 0), 200);
        maps.layers[sofa].set(Cell::new(90, 0), 200);
        assert_eq!(objects_near(&maps, Cell::new(0, 0)), vec![Category::Sink]);
    }
}
