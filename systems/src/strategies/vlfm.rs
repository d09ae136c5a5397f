//! `vlfm`: VLFM-like (METHODS.md §2.4). A value map fed every step by the VLM's view score
//! ("Seems like there is a <target> ahead.") over the visible cone, each cell weighted by the
//! cos² confidence of its angle off the heading and fused with the confidence rule; frontiers
//! valued by the median value near their waypoint; keep-last-frontier hysteresis and the cycle
//! guard; 12 turns at the start; the point-goal routine once the target is detected.

use std::collections::BTreeSet;
use std::sync::Arc;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::agent::{Action, AgentPose, AwaitingVlm, NextAction, Odometry};
use ferret_components::episode::{Episode, EpisodeEnded};
use ferret_components::grid::{Cell, GridWindow, TiledGrid};
use ferret_components::maps::{
    ExploredMode, Frontiers, MapFrame, MapScratch, MappingConfig, ObstacleMap, ValueLayers,
};
use ferret_components::objects::KnownObjects;
use ferret_components::perception::{Detections, Detector, DetectorProfile};
use ferret_components::planning::{CollisionMap, NavGoal, PlannerConfig, VisitedMap};
use ferret_components::scene_library::SceneLibrary;
use ferret_components::sensors::{
    CameraRig, DepthFrame, RgbFrame, RgbRequest, SemanticFrame, SuiteCamera,
};
use ferret_components::strategy::{StrategyRegistry, parse_params};
use ferret_components::vlm::{VlmAnswer, VlmQuery, VlmReply, VlmRequest};
use ferret_scenes::geodesic::Until;
use glam::{Vec2, Vec3};
use serde::Deserialize;

use crate::mapping::{ColumnCut, map_components, visible_cells};
use crate::planning::{PlanMaps, goal_field, planner_components, signed_angle, traversable};
use crate::schedule::{Step, StepSet};
use crate::vlm::views::view_from_frames;
use crate::vlm::{collect_vlm_replies, dispatch_vlm_requests};

/// A new reading below this confidence never lowers a better-seen cell (VLFM value_map.py).
const LOW_CONFIDENCE: f32 = 0.35;
/// Frontier value: cells within this radius of the waypoint (cells; 0.5 m).
const FRONTIER_RADIUS_CELLS: i32 = 10;
/// The previous frontier is kept while its value has not dropped by more than this.
const KEEP_MARGIN: f32 = 0.01;
/// A frontier is "still there" while a waypoint lies within this many cells (0.5 m).
const STILL_THERE_CELLS: i32 = 10;
/// Point goal: STOP closer than this (m, VLFM `pointnav_stop_radius`).
const STOP_RADIUS_M: f32 = 0.9;
/// Detections of COCO classes count from this confidence (METHODS.md §1.8, YOLOv7).
const DETECTION_CONFIDENCE: f32 = 0.8;

/// How a new view-score reading is fused into a cell (METHODS.md §2.4 step 4).
#[derive(Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Fusion {
    /// Confidence-weighted average (VLFM's default).
    #[default]
    Weighted,
    /// Replace when the new confidence is higher.
    MaxConfidence,
}

/// VLFM parameters and state.
#[derive(Component, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Vlfm {
    /// Detector profile (`noisy` or `ground_truth`).
    pub detector: String,
    /// TURN_LEFTs at the start (12 = a full turn).
    pub initial_turns: u32,
    /// `"weighted"` or `"max_confidence"`.
    pub fusion: String,
    /// The view-score request in flight and the pose it was asked from.
    #[serde(skip)]
    pub asking: Option<(Entity, AgentPose)>,
    /// The frontier chosen last and its value then.
    #[serde(skip)]
    pub last: Option<(Cell, f32)>,
    /// Cycle guard: hashes of (agent cell, frontier, top-two values) already chosen.
    #[serde(skip)]
    pub guard: BTreeSet<u64>,
    /// The point goal once the target was detected (world x, z).
    #[serde(skip)]
    pub point_goal: Option<Vec2>,
}

impl Default for Vlfm {
    fn default() -> Self {
        Vlfm {
            detector: "noisy".into(),
            initial_turns: 12,
            fusion: "weighted".into(),
            asking: None,
            last: None,
            guard: BTreeSet::new(),
            point_goal: None,
        }
    }
}

impl Vlfm {
    fn fusion(&self) -> Fusion {
        if self.fusion == "max_confidence" {
            Fusion::MaxConfidence
        } else {
            Fusion::Weighted
        }
    }
}

/// Registers `vlfm` and its systems.
pub struct VlfmPlugin;

impl Plugin for VlfmPlugin {
    fn build(&self, app: &mut App) {
        app.world_mut()
            .resource_mut::<StrategyRegistry>()
            .register("vlfm", |agent, params| {
                let vlfm = parse_params::<Vlfm>(params)?;
                if !["weighted", "max_confidence"].contains(&vlfm.fusion.as_str()) {
                    return Err(format!(
                        "fusion: `{}` is not \"weighted\" or \"max_confidence\"",
                        vlfm.fusion
                    ));
                }
                let profile = DetectorProfile::builtin(&vlfm.detector).ok_or_else(|| {
                    format!(
                        "detector: unknown profile `{}` (known: ground_truth, noisy)",
                        vlfm.detector
                    )
                })?;
                let rig = agent.world().resource::<SuiteCamera>().0;
                let start = agent
                    .get::<AgentPose>()
                    .ok_or("agent has no pose")?
                    .position;
                let target = agent
                    .get::<Episode>()
                    .ok_or("agent has no episode")?
                    .spec
                    .category;
                agent.insert((
                    vlfm,
                    rig,
                    DepthFrame::default(),
                    SemanticFrame::default(),
                    RgbFrame::default(),
                    RgbRequest,
                    Detector(Arc::new(profile)),
                    Detections::default(),
                    KnownObjects::default(),
                    ferret_components::maps::SemanticMaps::new(&[target]),
                    ValueLayers::default(),
                ));
                let mapping = MappingConfig {
                    explored: ExploredMode::FogOfWar,
                    ..MappingConfig::default()
                };
                agent.insert(map_components(start, mapping));
                // METHODS.md §1.8 plans to a disk(2) goal, but a detected point lies on the
                // object, inside the obstacles dilated by disk(3): disk(2) would never reach free
                // space. disk(3 + 2) does (our correction).
                let planner = PlannerConfig::default();
                agent.insert(planner_components(PlannerConfig {
                    goal_disk: planner.obstacle_disk + 2,
                    ..planner
                }));
                Ok(())
            });
        app.add_systems(
            Step,
            (
                ask_view_score_vlfm.before(dispatch_vlm_requests),
                fuse_view_scores_vlfm.after(collect_vlm_replies),
            )
                .in_set(StepSet::Reason),
        );
        app.add_systems(Step, decide_vlfm.in_set(StepSet::Decide));
    }
}

/// Asks the view score of this step's RGB frame (Reason, before dispatch).
#[allow(clippy::type_complexity)]
pub fn ask_view_score_vlfm(
    mut commands: Commands,
    library: Res<SceneLibrary>,
    mut agents: Query<
        (
            Entity,
            &mut Vlfm,
            &Episode,
            &CameraRig,
            &AgentPose,
            &Odometry,
            (&DepthFrame, &SemanticFrame, &RgbFrame),
        ),
        (Without<AwaitingVlm>, Without<EpisodeEnded>),
    >,
) {
    for (entity, mut vlfm, episode, rig, pose, odometry, (depth, ids, rgb)) in &mut agents {
        if vlfm.asking.is_some() || depth.0.len() != rig.pixels() || rgb.0.len() != 3 * rig.pixels()
        {
            continue;
        }
        let scene = library.get(episode.spec.scene);
        let view = view_from_frames(scene, rig, pose.yaw, &depth.0, &ids.0, &rgb.0);
        let request = commands
            .spawn(VlmRequest {
                agent: entity,
                query: VlmQuery::ViewScore {
                    target: episode.spec.category,
                    view,
                },
                issued_at_step: odometry.steps,
                seed: episode.seed,
            })
            .id();
        vlfm.asking = Some((request, *pose));
    }
}

/// Confidence of a cell `theta` rad off the heading of a camera with horizontal field of view
/// `hfov` rad: 0.25 + 0.75·cos²((θ / (hfov/2))·π/2) inside the view, 0 outside (§2.4 step 3).
pub fn view_confidence(theta: f32, hfov: f32) -> f32 {
    let t = theta.abs() / (0.5 * hfov);
    if t > 1.0 {
        return 0.0;
    }
    let c = (t * std::f32::consts::FRAC_PI_2).cos();
    0.25 + 0.75 * c * c
}

/// Fuses a reading `(v_new, c_new)` into a cell holding `(v_old, c_old)` (§2.4 step 4).
pub fn fuse(old: (f32, f32), new: (f32, f32), fusion: Fusion) -> (f32, f32) {
    let ((v_old, c_old), (v_new, c_new)) = (old, new);
    match fusion {
        Fusion::MaxConfidence => {
            if c_new > c_old {
                new
            } else {
                old
            }
        }
        Fusion::Weighted => {
            if c_new < LOW_CONFIDENCE && c_new < c_old {
                return old;
            }
            let sum = c_old + c_new;
            if sum <= 0.0 {
                return (0.0, 0.0);
            }
            let w = c_new / sum;
            (
                (1.0 - w) * v_old + w * v_new,
                (c_old * c_old + c_new * c_new) / sum,
            )
        }
    }
}

/// Projects a view-score reply onto the cone seen from the pose it was asked at (Reason, after
/// the replies are collected).
#[allow(clippy::type_complexity)]
pub fn fuse_view_scores_vlfm(
    mut commands: Commands,
    replies: Query<&VlmReply>,
    mut agents: Query<
        (
            &mut Vlfm,
            &CameraRig,
            &DepthFrame,
            &MappingConfig,
            &MapFrame,
            &ObstacleMap,
            &mut ValueLayers,
        ),
        Without<EpisodeEnded>,
    >,
) {
    for (mut vlfm, rig, depth, mapping, frame, obstacle, mut layers) in &mut agents {
        let Some((request, pose)) = vlfm.asking else {
            continue;
        };
        let Ok(reply) = replies.get(request) else {
            continue;
        };
        vlfm.asking = None;
        commands.entity(request).despawn();
        // A failed call leaves the map as it was (the value is unknown, not zero).
        let Some(VlmAnswer::ViewScore(v)) = reply.answer else {
            continue;
        };
        let stride = (rig.width / mapping.target_width.max(1)).max(1);
        let mut cells = Vec::new();
        visible_cells(
            rig,
            &depth.0,
            &pose,
            stride,
            ColumnCut::Farthest,
            &frame.0,
            &obstacle.0,
            |c| cells.push(c),
        );
        cells.sort_unstable();
        cells.dedup();
        let at = Vec2::new(pose.position.x, pose.position.z);
        let hfov = rig.hfov_deg.to_radians();
        let fusion = vlfm.fusion();
        for cell in cells {
            let d = frame.0.centre_xz(cell) - at;
            let theta = if d.length_squared() > 1e-9 {
                signed_angle(pose.yaw, d)
            } else {
                0.0
            };
            let c = view_confidence(theta, hfov);
            let old = (layers.value.get(cell), layers.confidence.get(cell));
            let (nv, nc) = fuse(old, (v, c), fusion);
            layers.value.set(cell, nv);
            layers.confidence.set(cell, nc);
        }
    }
}

/// Median of the nonzero value cells within 0.5 m of a waypoint; −1 if none (§2.4 step 5).
pub fn frontier_value(value: &TiledGrid<f32>, waypoint: Cell) -> f32 {
    let k = FRONTIER_RADIUS_CELLS;
    let mut v = Vec::new();
    for dr in -k..=k {
        for dc in -k..=k {
            if dr * dr + dc * dc <= k * k {
                let x = value.get(Cell::new(waypoint.r + dr, waypoint.c + dc));
                if x != 0.0 {
                    v.push(x);
                }
            }
        }
    }
    if v.is_empty() {
        return -1.0;
    }
    v.sort_by(f32::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The frontier VLFM goes to: the previous one while it is still there and its value has not
/// dropped; else the best valued one the cycle guard has not seen in this state; if every one
/// is flagged, the nearest (§2.4 step 6). `valued` is sorted best first; `nearest` picks by FMM.
pub fn choose_frontier(
    valued: &[(Cell, f32)],
    last: Option<(Cell, f32)>,
    guard: &mut BTreeSet<u64>,
    agent: Cell,
    nearest: impl FnOnce(&[(Cell, f32)]) -> Option<Cell>,
) -> Option<(Cell, f32)> {
    if let Some((prev, prev_value)) = last
        && let Some(&(w, v)) = valued.iter().find(|(w, _)| {
            let (dr, dc) = (w.r - prev.r, w.c - prev.c);
            dr * dr + dc * dc <= STILL_THERE_CELLS * STILL_THERE_CELLS
        })
        && v + KEEP_MARGIN > prev_value
    {
        return Some((w, v));
    }
    let top: Vec<u32> = valued.iter().take(2).map(|(_, v)| v.to_bits()).collect();
    let state = |w: Cell| {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        for x in [agent.r, agent.c, w.r, w.c]
            .iter()
            .map(|&x| x as u32)
            .chain(top.iter().copied())
        {
            h = (h ^ x as u64).wrapping_mul(0x0100_0000_01b3);
        }
        h
    };
    if let Some(&(w, v)) = valued.iter().find(|(w, _)| !guard.contains(&state(*w))) {
        guard.insert(state(w));
        return Some((w, v));
    }
    let w = nearest(valued)?;
    valued.iter().find(|(c, _)| *c == w).copied()
}

/// The start turns, the point-goal routine on a detection, else the frontier choice (Decide).
#[allow(clippy::type_complexity)]
pub fn decide_vlfm(
    mut agents: Query<
        (
            &mut Vlfm,
            &Episode,
            (&MapFrame, &AgentPose, &Odometry),
            (&Detections, &MapScratch, &Frontiers, &ValueLayers),
            (&ObstacleMap, &CollisionMap, &VisitedMap),
            &PlannerConfig,
            &mut NavGoal,
            &mut NextAction,
        ),
        (Without<AwaitingVlm>, Without<EpisodeEnded>),
    >,
) {
    agents.par_iter_mut().for_each(
        |(
            mut vlfm,
            episode,
            (frame, pose, odometry),
            (detections, scratch, frontiers, layers),
            (obstacle, collision, visited),
            config,
            mut goal,
            mut next,
        )| {
            if odometry.steps < vlfm.initial_turns {
                next.0 = Some(Action::TurnLeft);
                return;
            }
            let at = Vec2::new(pose.position.x, pose.position.z);
            // Point goal: the nearest detected target point, moved only when it shifts enough.
            let nearest_point = scratch
                .detected
                .iter()
                .filter(|(label, _)| {
                    let d = detections.list[*label as usize - 1];
                    d.category == episode.spec.category && d.confidence >= DETECTION_CONFIDENCE
                })
                .map(|(_, cell)| frame.0.centre_xz(*cell))
                .min_by(|a, b| a.distance_squared(at).total_cmp(&b.distance_squared(at)));
            if let Some(p) = nearest_point {
                let moved = vlfm.point_goal.is_none_or(|g| {
                    let shift = g.distance(p);
                    shift > 0.1 || (shift > 0.5 && at.distance(g) > 2.0)
                });
                if moved {
                    vlfm.point_goal = Some(p);
                }
            }
            if let Some(g) = vlfm.point_goal {
                if at.distance(g) < STOP_RADIUS_M {
                    next.0 = Some(Action::Stop);
                    return;
                }
                goal.set(vec![frame.0.cell_of(Vec3::new(g.x, 0.0, g.y))], false);
                return;
            }
            let agent = frame.0.cell_of(pose.position);
            let mut valued: Vec<(Cell, f32)> = frontiers
                .clusters
                .iter()
                .map(|f| (f.waypoint, frontier_value(&layers.value, f.waypoint)))
                .collect();
            valued.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            let last = vlfm.last;
            let chosen = choose_frontier(&valued, last, &mut vlfm.guard, agent, |valued| {
                let window = GridWindow::centred(agent, config.window_cells);
                let maps = PlanMaps::of(obstacle, collision, None, visited);
                let trav = traversable(window, &maps, true, config, agent);
                let field = goal_field(window, &trav, &[agent], 0, Until::Done);
                valued
                    .iter()
                    .filter_map(|(w, _)| Some((field[window.index(*w)?], *w)))
                    .filter(|(d, _)| d.is_finite())
                    .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                    .map(|(_, w)| w)
            });
            match chosen {
                Some((w, v)) => {
                    vlfm.last = Some((w, v));
                    goal.set(vec![w], false);
                }
                None => {
                    // Nothing to explore in reach: turn and wait for the map to grow.
                    next.0 = Some(Action::TurnLeft);
                }
            }
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confidence_is_cos_squared_across_the_view_and_zero_outside() {
        let hfov = 79f32.to_radians();
        assert!((view_confidence(0.0, hfov) - 1.0).abs() < 1e-6);
        assert!((view_confidence(0.5 * hfov, hfov) - 0.25).abs() < 1e-6);
        assert!((view_confidence(0.25 * hfov, hfov) - 0.625).abs() < 1e-5);
        assert_eq!(view_confidence(0.51 * hfov, hfov), 0.0);
    }

    #[test]
    fn two_overlapping_views_fuse_by_confidence() {
        // A cell seen head-on (c = 1) with value 0.8, then at the view's edge (c = 0.25) with
        // 0.2: the edge reading is ignored (below 0.35 and below the old confidence).
        let first = fuse((0.0, 0.0), (0.8, 1.0), Fusion::Weighted);
        assert_eq!(first, (0.8, 1.0));
        assert_eq!(fuse(first, (0.2, 0.25), Fusion::Weighted), first);
        // Seen again at c = 0.5 with 0.2: w = 1/3, v = 0.6, c = (1 + 0.25) / 1.5.
        let (v, c) = fuse(first, (0.2, 0.5), Fusion::Weighted);
        assert!(
            (v - 0.6).abs() < 1e-6 && (c - 1.25 / 1.5).abs() < 1e-6,
            "{v} {c}"
        );
        assert_eq!(fuse(first, (0.2, 0.5), Fusion::MaxConfidence), first);
        assert_eq!(
            fuse((0.8, 0.4), (0.2, 0.5), Fusion::MaxConfidence),
            (0.2, 0.5)
        );
    }

    #[test]
    fn frontier_values_are_medians_and_the_choice_keeps_a_frontier_that_holds_its_value() {
        let mut value = TiledGrid::new();
        for (k, v) in [0.2f32, 0.9, 0.4].iter().enumerate() {
            value.set(Cell::new(0, k as i32), *v);
        }
        assert_eq!(frontier_value(&value, Cell::new(0, 1)), 0.4);
        assert_eq!(frontier_value(&value, Cell::new(100, 100)), -1.0);
        let (a, b) = (Cell::new(0, 0), Cell::new(50, 50));
        let mut guard = BTreeSet::new();
        let agent = Cell::new(20, 20);
        // First choice: the best valued.
        let valued = [(b, 0.7), (a, 0.5)];
        assert_eq!(
            choose_frontier(&valued, None, &mut guard, agent, |_| None),
            Some((b, 0.7))
        );
        // b moved by 3 cells and kept its value: still b, though a is now better.
        let moved = Cell::new(52, 51);
        let valued = [(a, 0.8), (moved, 0.7)];
        assert_eq!(
            choose_frontier(&valued, Some((b, 0.7)), &mut guard, agent, |_| None),
            Some((moved, 0.7))
        );
        // Its value dropped: switch to the best.
        let valued = [(a, 0.8), (moved, 0.6)];
        assert_eq!(
            choose_frontier(&valued, Some((b, 0.7)), &mut guard, agent, |_| None),
            Some((a, 0.8))
        );
        // The same state again is a cycle: a is flagged, so the next one is taken.
        assert_eq!(
            choose_frontier(&valued, None, &mut guard, agent, |_| None),
            Some((moved, 0.6))
        );
        // Everything flagged: the nearest (by the caller's FMM).
        assert_eq!(
            choose_frontier(&valued, None, &mut guard, agent, |_| Some(a)),
            Some((a, 0.8))
        );
    }
}
