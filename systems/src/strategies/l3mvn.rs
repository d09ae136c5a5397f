//! `l3mvn`: L3MVN-like, zero-shot (docs/METHODS.md §2.5). SemExp mapping with a semantic layer per
//! map category; up to 4 frontiers in cost order, each scored by the objects mapped within 4 m
//! of it through the VLM's object-relevance answers (standing in for its language model:
//! softmax over the goal labels of Σ R(label, object), the target's entry), with L3MVN's
//! thresholds; once the target is mapped, its largest component is the goal.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::{Action, NextAction, Odometry, Stepping};
use ferret_components::episode::{Episode, EpisodeEnded, EpisodeRng};
use ferret_components::grid::{Cell, GridWindow};
use ferret_components::maps::{Frontiers, MAP_CATEGORIES, MappingConfig, SemanticMaps};
use ferret_components::perception::Detector;
use ferret_components::planning::{NavGoal, PlannerConfig};
use ferret_components::strategy::{StrategyRegistry, by_name};
use ferret_components::vlm::ObjectRelevance;
use ferret_scenes::Category;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::kit::frontier_choice::{FrontierChoice, Keep, MIN_FRONTIER_CELLS, PlanView, Reach};
use crate::kit::perception::insert_perception;
use crate::kit::requests::{Asker, Asking};
use crate::kit::target_check::{target_cells, target_goal};
use crate::planning::planner_components;
use crate::schedule::{ReasonSet, Step, StepSet, agent_batches};

/// Frontiers scored per decision (L3MVN).
const MAX_FRONTIERS: usize = 4;
/// Objects count for a frontier within this window around its waypoint (cells; 4 m).
const OBJECT_WINDOW_CELLS: i32 = 80;
/// L3MVN's thresholds: take the best above this …
const TAKE_BEST_ABOVE: f32 = 0.3;
/// … else the first (cost order) above this.
const TAKE_FIRST_ABOVE: f32 = 0.1;

/// L3MVN's parameters.
#[derive(Component, Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct L3mvn {
    /// Detector profile (its paper's detector, docs/METHODS.md §1.8).
    #[serde(deserialize_with = "by_name")]
    pub detector: Detector,
    /// Steps between frontier choices (the global step).
    #[serde(deserialize_with = "ferret_scenes::limits::steps")]
    pub reselect_every: u32,
}

impl Default for L3mvn {
    fn default() -> Self {
        L3mvn {
            detector: Detector::MaskRcnn,
            reselect_every: 25,
        }
    }
}

/// L3MVN's state between steps.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct L3mvnState {
    /// Whether the start questions were asked.
    pub asked: bool,
    /// R(label, object) per goal label, once answered (failed labels stay empty), by label.
    pub relevance: Vec<(Category, Vec<(Category, f32)>)>,
}

/// Registers `l3mvn` and its systems.
pub struct L3mvnPlugin;

impl Plugin for L3mvnPlugin {
    fn build(&self, app: &mut App) {
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register_params::<L3mvn>("l3mvn", |agent, l3mvn| {
                let mapping = MappingConfig::default();
                insert_perception(agent, l3mvn.detector, Some(&MAP_CATEGORIES), mapping, false)?;
                let choice =
                    FrontierChoice::new(Keep::UntilDue, l3mvn.reselect_every, MIN_FRONTIER_CELLS);
                agent.insert((l3mvn, L3mvnState::default(), choice));
                agent.insert(Asking::<ObjectRelevance>::default());
                agent.insert(planner_components(PlannerConfig::default()));
                Ok(())
            });
        app.add_systems(
            Step,
            (
                read_relevance_l3mvn.in_set(ReasonSet::Read),
                decide_l3mvn.in_set(StepSet::Decide),
            ),
        );
    }
}

/// Stores the relevance answers as they come back (a failed label scores every object 0).
pub fn read_relevance_l3mvn(
    mut agents: Query<(&mut L3mvnState, &mut Asking<ObjectRelevance>), Without<EpisodeEnded>>,
) {
    for (mut state, mut slot) in &mut agents {
        let mut landed = false;
        while let Some(a) = slot.take() {
            let scores = a
                .answer
                .map(|r| r.into_iter().collect())
                .unwrap_or_default();
            state.relevance.push((a.target, scores));
            landed = true;
        }
        if landed {
            state.relevance.sort_by_key(|(c, _)| *c as u8);
        }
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

/// What `decide_l3mvn` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct DecideL3mvnQuery {
    entity: Entity,
    state: &'static mut L3mvnState,
    slot: &'static mut Asking<ObjectRelevance>,
    episode: &'static Episode,
    odometry: &'static Odometry,
    maps: &'static SemanticMaps,
    frontiers: &'static mut Frontiers,
    choice: &'static mut FrontierChoice,
    rng: &'static mut EpisodeRng,
    goal: &'static mut NavGoal,
    next: &'static mut NextAction,
    plan: PlanView,
}

/// At the first step the relevance of every map category to each goal label is asked (the
/// agent turns while the answers are out); then the target's largest mapped component, else
/// a frontier by L3MVN's rule (Decide).
pub fn decide_l3mvn(mut agents: Query<DecideL3mvnQuery, (With<L3mvn>, Stepping)>) {
    agents
        .par_iter_mut()
        .batching_strategy(agent_batches())
        .for_each(
            |DecideL3mvnQueryItem {
                 entity,
                 mut state,
                 mut slot,
                 episode,
                 odometry,
                 maps,
                 mut frontiers,
                 mut choice,
                 mut rng,
                 mut goal,
                 mut next,
                 plan,
             }| {
                if !state.asked {
                    state.asked = true;
                    for label in Category::GOALS {
                        let question = ObjectRelevance {
                            target: label,
                            categories: MAP_CATEGORIES.to_vec(),
                        };
                        slot.ask(Asker::new(entity, episode, odometry.steps), question);
                    }
                }
                if slot.is_waiting() {
                    // Waiting for the start answers: look around meanwhile.
                    next.0 = Some(Action::TurnLeft);
                    return;
                }
                let (agent, window) = (plan.agent(), plan.window());
                let target = episode.spec.category;
                let comp = target_goal(target_cells(maps, target, &window, &plan.frame.0, &[]));
                if !comp.is_empty() {
                    goal.set(comp, true);
                    return;
                }
                let steps = odometry.steps;
                if !choice.should_choose(&goal, &frontiers, plan.state, steps) {
                    return;
                }
                let mut by_cost = choice.candidates(&mut frontiers, &goal, &plan, Reach::All);
                by_cost.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
                by_cost.truncate(MAX_FRONTIERS);
                let max_cost = by_cost.iter().map(|c| c.1).fold(0.0f32, f32::max).max(1e-6);
                let scored: Vec<(Cell, f32)> = by_cost
                    .iter()
                    .map(|&(w, cost)| {
                        let objects = objects_near(maps, w);
                        let s = if objects.is_empty() || state.relevance.is_empty() {
                            0.1 + 0.1 * cost / max_cost
                        } else {
                            frontier_text_score(&state.relevance, &objects, target)
                        };
                        (w, s)
                    })
                    .collect();
                // No frontier: a random cell of the window (L3MVN).
                let half = plan.config.window_cells / 2;
                let random_cell = || {
                    let (dr, dc) = (
                        rng.0.random_range(-half..half),
                        rng.0.random_range(-half..half),
                    );
                    Cell::new(agent.r + dr, agent.c + dc)
                };
                choice.commit(&mut goal, steps, choose_l3mvn(&scored), random_cell);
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
