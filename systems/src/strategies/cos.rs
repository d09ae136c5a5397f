//! `chain_of_search`: Chain-of-Search (METHODS.md §2.7). The optimal-benefit multi-map — a
//! semantic map from the view score (eqs. 1–2), its cos² confidence map (eqs. 3–4), a cost map
//! 1/(dist^k + C) (eq. 5) — scores each frontier by S = s̄ × cs̄ over the cells within r (eq. 6),
//! after a first full turn; the reflection-guided destination verifier (RDV) asks VerifyTarget
//! while approaching a detection, returns to exploring on a "no", and after a "yes" drives to
//! the centroid of the nearest 25 % of the object's points and STOPs within 0.9 m.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::agent::Stepping;
use ferret_components::agent::{Action, AgentPose, CameraPitch, NextAction, Odometry};
use ferret_components::episode::Episode;
use ferret_components::grid::{Cell, GridFrame};
use ferret_components::maps::{
    ConeConfidence, ExploredMode, Frontiers, MapFrame, MapScratch, MappingConfig, ValueFusion,
    ValueLayers, ViewScoring,
};
use ferret_components::objects::RejectedTargets;
use ferret_components::perception::Detections;
use ferret_components::planning::NavGoal;
use ferret_components::scene_library::SceneLibrary;
use ferret_components::sensors::CameraRig;
use ferret_components::strategy::{StrategyRegistry, parse_params};
use ferret_components::vlm::{VlmAnswer, VlmQuery, VlmReply, VlmRequest};
use glam::{Vec2, Vec3};
use serde::Deserialize;

use crate::planning::planner_components;
use crate::schedule::{Step, StepSet};
use crate::vlm::views::capture_view;

/// Cost map constant C (CoS eq. 5).
const COST_C: f32 = 1e-5;
/// Distances under this count as this in the cost map (m, our choice: cells at the agent would
/// dominate).
const COST_MIN_DIST_M: f32 = 0.5;
/// A destination is kept unless another frontier beats it by more than this share (ours).
const KEEP_SHARE: f32 = 0.10;

/// How a frontier's score combines the maps (CoS eq. 6 and our variants).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrontierScore {
    /// s̄ × cs̄ (default: the paper's "sc" read as the cost map).
    SemTimesCost,
    /// s̄ × c̄.
    SemTimesConf,
    /// s̄ × c̄ × cs̄.
    SemTimesConfTimesCost,
}

/// Chain-of-Search parameters and state.
#[derive(Component, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ChainOfSearch {
    /// Detector profile (`noisy` or `ground_truth`).
    pub detector: String,
    /// TURN_LEFTs at the start (12 = a full turn).
    pub initial_turns: u32,
    /// `"cos2"` (eq. 3) or `"uniform"` (ablation "w/o confidence map, averaged").
    pub confidence: String,
    /// Use the cost map (off: S = s̄).
    pub cost_map: bool,
    /// Use the semantic map (off: S = cs̄, nearest-frontier-like).
    pub semantic_map: bool,
    /// Verify candidates with the VLM (off: accept the first detection).
    pub rdv: bool,
    /// `"sem_times_cost"`, `"sem_times_conf"` or `"sem_times_conf_times_cost"`.
    pub fusion: String,
    /// Cost map exponent k (eq. 5; our choice 1).
    pub k: f32,
    /// Frontier radius r (m; our choice 0.5).
    pub radius_m: f32,
    /// Steps between verifications while the candidate stays in view.
    pub verify_every: u32,
    /// The destination frontier and its score.
    #[serde(skip)]
    pub destination: Option<(Cell, f32)>,
    /// Verification in flight.
    #[serde(skip)]
    pub asking: Option<Entity>,
    /// Step of the last verification.
    #[serde(skip)]
    pub verified_at: Option<u32>,
    /// The candidate the VLM said yes to (its goal point, world x, z).
    #[serde(skip)]
    pub confirmed: Option<Vec2>,
}

impl Default for ChainOfSearch {
    fn default() -> Self {
        ChainOfSearch {
            detector: "noisy".into(),
            initial_turns: 12,
            confidence: "cos2".into(),
            cost_map: true,
            semantic_map: true,
            rdv: true,
            fusion: "sem_times_cost".into(),
            k: 1.0,
            radius_m: 0.5,
            verify_every: 5,
            destination: None,
            asking: None,
            verified_at: None,
            confirmed: None,
        }
    }
}

impl ChainOfSearch {
    fn score_rule(&self) -> Result<FrontierScore, String> {
        match self.fusion.as_str() {
            "sem_times_cost" => Ok(FrontierScore::SemTimesCost),
            "sem_times_conf" => Ok(FrontierScore::SemTimesConf),
            "sem_times_conf_times_cost" => Ok(FrontierScore::SemTimesConfTimesCost),
            f => Err(format!(
                "fusion: `{f}` is not sem_times_cost, sem_times_conf or sem_times_conf_times_cost"
            )),
        }
    }
}

/// Registers `chain_of_search` and its systems.
pub struct ChainOfSearchPlugin;

impl Plugin for ChainOfSearchPlugin {
    fn build(&self, app: &mut App) {
        app.world_mut().resource_mut::<StrategyRegistry>().register(
            "chain_of_search",
            |agent, params| {
                let cos = parse_params::<ChainOfSearch>(params)?;
                cos.score_rule()?;
                let confidence = match cos.confidence.as_str() {
                    "cos2" => ConeConfidence::Cos2,
                    "uniform" => ConeConfidence::Uniform,
                    c => return Err(format!("confidence: `{c}` is not cos2 or uniform")),
                };
                let detector = cos.detector.clone();
                let scoring = ViewScoring {
                    confidence,
                    fusion: ValueFusion::Weighted,
                    asking: None,
                };
                agent.insert((
                    cos,
                    scoring,
                    ValueLayers::default(),
                    RejectedTargets::default(),
                ));
                let mapping = MappingConfig {
                    explored: ExploredMode::FogOfWar,
                    ..MappingConfig::default()
                };
                super::insert_perception(agent, &detector, None, mapping, true)?;
                agent.insert(planner_components(super::point_goal_planner()));
                Ok(())
            },
        );
        app.add_systems(
            Step,
            (verify_cos_candidate, decide_cos)
                .chain()
                .in_set(StepSet::Decide),
        );
    }
}

/// The score of a frontier waypoint from the mean semantic value, confidence and cost over the
/// cells within `radius` cells (CoS eq. 6); `agent` in world (x, z).
#[allow(clippy::too_many_arguments)]
pub fn frontier_score(
    layers: &ValueLayers,
    frame: &GridFrame,
    waypoint: Cell,
    radius: i32,
    agent: Vec2,
    k: f32,
    rule: FrontierScore,
    (semantic_map, cost_map): (bool, bool),
) -> f32 {
    let (mut s, mut c, mut cs, mut n) = (0.0f32, 0.0f32, 0.0f32, 0usize);
    for dr in -radius..=radius {
        for dc in -radius..=radius {
            if dr * dr + dc * dc > radius * radius {
                continue;
            }
            let cell = Cell::new(waypoint.r + dr, waypoint.c + dc);
            s += layers.value.get(cell);
            c += layers.confidence.get(cell);
            let d = frame.centre_xz(cell).distance(agent).max(COST_MIN_DIST_M);
            cs += 1.0 / (d.powf(k) + COST_C);
            n += 1;
        }
    }
    let n = n.max(1) as f32;
    let (s, c, cs) = (s / n, c / n, cs / n);
    let sem = if semantic_map { s } else { 1.0 };
    let cost = if cost_map { cs } else { 1.0 };
    if !semantic_map {
        return cost;
    }
    match rule {
        FrontierScore::SemTimesCost => sem * cost,
        FrontierScore::SemTimesConf => sem * c,
        FrontierScore::SemTimesConfTimesCost => sem * c * cost,
    }
}

/// The destination among scored frontiers: the best, unless the previous one (still there,
/// within 0.5 m) is beaten by no more than 10 %.
pub fn choose_destination(
    scored: &[(Cell, f32)],
    previous: Option<(Cell, f32)>,
) -> Option<(Cell, f32)> {
    let best = scored
        .iter()
        .copied()
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))?;
    if let Some((p, _)) = previous
        && let Some(&kept) = scored.iter().find(|(w, _)| super::still_there([*w], p))
        && best.1 <= kept.1 * (1.0 + KEEP_SHARE)
    {
        return Some(kept);
    }
    Some(best)
}

/// The target's points this frame, with the box of the largest confident target detection.
fn target_points(
    episode: &Episode,
    detections: &Detections,
    scratch: &MapScratch,
    frame: &GridFrame,
    rejected: &[Vec2],
) -> (Vec<Vec2>, Option<[u32; 4]>) {
    let points = super::detected_target_points(episode, detections, scratch, frame, rejected);
    let bbox = detections
        .list
        .iter()
        .filter(|d| d.category == episode.spec.category && d.confidence >= super::COCO_CONFIDENCE)
        .max_by_key(|d| d.pixels)
        .map(|d| d.bbox);
    (points, bbox)
}

/// The XZ centroid of the nearest quarter of the points to `at` (RDV's goal).
pub fn nearest_quarter_centroid(points: &[Vec2], at: Vec2) -> Option<Vec2> {
    if points.is_empty() {
        return None;
    }
    let mut sorted = points.to_vec();
    sorted.sort_by(|a, b| a.distance_squared(at).total_cmp(&b.distance_squared(at)));
    let n = sorted.len().div_ceil(4);
    Some(sorted[..n].iter().copied().sum::<Vec2>() / n as f32)
}

/// RDV (Decide, before `decide_cos`): reads a verification reply; while a candidate is in view
/// and unconfirmed, asks VerifyTarget on its first frame and then every few steps.
#[allow(clippy::type_complexity)]
pub fn verify_cos_candidate(
    mut commands: Commands,
    library: Res<SceneLibrary>,
    replies: Query<&VlmReply>,
    mut agents: Query<
        (
            Entity,
            &mut ChainOfSearch,
            &Episode,
            (&CameraRig, &CameraPitch, &AgentPose, &Odometry),
            (&Detections, &MapScratch, &MapFrame),
            &mut RejectedTargets,
        ),
        Stepping,
    >,
) {
    for (
        entity,
        mut cos,
        episode,
        (rig, pitch, pose, odometry),
        (detections, scratch, frame),
        mut rejected,
    ) in &mut agents
    {
        if !cos.rdv || odometry.steps < cos.initial_turns {
            continue;
        }
        let at = Vec2::new(pose.position.x, pose.position.z);
        let (points, bbox) = target_points(episode, detections, scratch, &frame.0, &rejected.0);
        if cos.asking.is_some() {
            let Some(answer) = super::take_reply(&mut commands, &replies, cos.asking) else {
                continue;
            };
            cos.asking = None;
            match answer {
                Some(VlmAnswer::Verify { yes: false, .. }) => {
                    // Back to exploring; the candidate's cells are blacklisted.
                    if let Some(c) = nearest_quarter_centroid(&points, at) {
                        rejected.0.push(c);
                    }
                    cos.confirmed = None;
                }
                // "yes", or no usable answer: trust the detection.
                _ => cos.confirmed = nearest_quarter_centroid(&points, at).or(cos.confirmed),
            }
            continue;
        }
        if points.is_empty() {
            continue;
        }
        let due = cos
            .verified_at
            .is_none_or(|s| odometry.steps >= s + cos.verify_every);
        if cos.confirmed.is_some() || !due {
            continue;
        }
        let scene = library.get(episode.spec.scene);
        let request = commands
            .spawn(VlmRequest::new(
                entity,
                episode,
                odometry.steps,
                VlmQuery::VerifyTarget {
                    target: episode.spec.category,
                    view: capture_view(scene, rig, pose, pitch.0),
                    region: bbox,
                },
            ))
            .id();
        cos.asking = Some(request);
        cos.verified_at = Some(odometry.steps);
    }
}

/// The start turns, the point goal of a verified (or, without RDV, any) detection, else the
/// best frontier by the multi-map score (Decide).
#[allow(clippy::type_complexity)]
pub fn decide_cos(
    mut agents: Query<
        (
            &mut ChainOfSearch,
            &Episode,
            (&MapFrame, &AgentPose, &Odometry),
            (&Detections, &MapScratch, &Frontiers, &ValueLayers),
            &RejectedTargets,
            &mut NavGoal,
            &mut NextAction,
        ),
        Stepping,
    >,
) {
    agents.par_iter_mut().for_each(
        |(
            mut cos,
            episode,
            (frame, pose, odometry),
            (detections, scratch, frontiers, layers),
            rejected,
            mut goal,
            mut next,
        )| {
            if odometry.steps < cos.initial_turns {
                next.0 = Some(Action::TurnLeft);
                return;
            }
            let at = Vec2::new(pose.position.x, pose.position.z);
            if !cos.rdv {
                let (points, _) = target_points(episode, detections, scratch, &frame.0, &[]);
                if let Some(c) = nearest_quarter_centroid(&points, at) {
                    cos.confirmed = Some(c);
                }
            } else if cos.asking.is_some() {
                // Approach the candidate while the verifier thinks.
                let (points, _) =
                    target_points(episode, detections, scratch, &frame.0, &rejected.0);
                if let Some(c) = nearest_quarter_centroid(&points, at) {
                    goal.set(vec![frame.0.cell_of(Vec3::new(c.x, 0.0, c.y))], false);
                    return;
                }
            }
            if let Some(g) = cos.confirmed {
                if at.distance(g) < super::POINT_GOAL_STOP_M {
                    next.0 = Some(Action::Stop);
                    return;
                }
                goal.set(vec![frame.0.cell_of(Vec3::new(g.x, 0.0, g.y))], false);
                return;
            }
            let Ok(rule) = cos.score_rule() else {
                return;
            };
            let radius = (cos.radius_m / frame.0.cell_m).round() as i32;
            let scored: Vec<(Cell, f32)> = frontiers
                .clusters
                .iter()
                .map(|f| {
                    let s = frontier_score(
                        layers,
                        &frame.0,
                        f.waypoint,
                        radius,
                        at,
                        cos.k,
                        rule,
                        (cos.semantic_map, cos.cost_map),
                    );
                    (f.waypoint, s)
                })
                .collect();
            match choose_destination(&scored, cos.destination) {
                Some(d) => {
                    cos.destination = Some(d);
                    goal.set(vec![d.0], false);
                }
                None => next.0 = Some(Action::TurnLeft),
            }
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferret_components::grid::TiledGrid;

    #[test]
    fn frontier_scores_follow_the_multi_map_and_its_ablations() {
        let frame = GridFrame {
            origin: Vec2::ZERO,
            cell_m: 0.05,
        };
        let mut layers = ValueLayers {
            value: TiledGrid::new(),
            confidence: TiledGrid::new(),
        };
        // A high-value frontier far away and a low-value one near the agent.
        let (far, near) = (Cell::new(0, 100), Cell::new(0, 20));
        for dc in -10..=10 {
            layers.value.set(Cell::new(0, far.c + dc), 0.9);
            layers.value.set(Cell::new(0, near.c + dc), 0.3);
            layers.confidence.set(Cell::new(0, far.c + dc), 0.5);
            layers.confidence.set(Cell::new(0, near.c + dc), 1.0);
        }
        let agent = frame.centre_xz(Cell::new(0, 0));
        let score = |w, rule, maps| frontier_score(&layers, &frame, w, 10, agent, 1.0, rule, maps);
        let full = (true, true);
        // S = s̄ × cs̄: value 3× higher but 4× farther (5 m vs 1 m): the near one wins.
        assert!(
            score(near, FrontierScore::SemTimesCost, full)
                > score(far, FrontierScore::SemTimesCost, full)
        );
        // Without the cost map the value decides.
        let no_cost = (true, false);
        assert!(
            score(far, FrontierScore::SemTimesCost, no_cost)
                > score(near, FrontierScore::SemTimesCost, no_cost)
        );
        // Without the semantic map only the cost counts, whatever the values.
        let no_sem = (false, true);
        assert!(
            score(near, FrontierScore::SemTimesCost, no_sem)
                > score(far, FrontierScore::SemTimesCost, no_sem)
        );
        // s̄ × c̄: the near frontier's confidence (1.0 vs 0.5) does not make up for its value.
        assert!(
            score(far, FrontierScore::SemTimesConf, full)
                > score(near, FrontierScore::SemTimesConf, full)
        );
        // Exact value at the near waypoint: 21 of the 317 disk cells hold 0.3.
        let s = score(near, FrontierScore::SemTimesConf, full);
        let n = 317.0;
        assert!((s - (21.0 * 0.3 / n) * (21.0 / n)).abs() < 1e-6, "{s}");
    }

    #[test]
    fn the_destination_holds_unless_beaten_by_ten_percent() {
        let (a, b) = (Cell::new(0, 0), Cell::new(40, 40));
        assert_eq!(
            choose_destination(&[(a, 1.0), (b, 1.05)], None),
            Some((b, 1.05))
        );
        assert_eq!(
            choose_destination(&[(a, 1.0), (b, 1.05)], Some((a, 1.0))),
            Some((a, 1.0))
        );
        assert_eq!(
            choose_destination(&[(a, 1.0), (b, 1.2)], Some((a, 1.0))),
            Some((b, 1.2))
        );
        assert_eq!(choose_destination(&[], Some((a, 1.0))), None);
    }

    #[test]
    fn the_goal_is_the_centroid_of_the_nearest_quarter() {
        let pts: Vec<Vec2> = (0..8).map(|k| Vec2::new(k as f32, 0.0)).collect();
        assert_eq!(
            nearest_quarter_centroid(&pts, Vec2::ZERO),
            Some(Vec2::new(0.5, 0.0))
        );
        assert_eq!(nearest_quarter_centroid(&[], Vec2::ZERO), None);
    }
}
