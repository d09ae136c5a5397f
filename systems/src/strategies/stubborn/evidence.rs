//! Stubborn's goal evidence (Map), its classifier files and training labels.

use crate::schedule::agent_batches;
use std::sync::{Arc, Mutex, OnceLock};

use bevy_ecs::prelude::*;
use ferret_components::agent::Stepping;
use ferret_components::episode::Episode;
use ferret_components::maps::{MapFrame, MapScratch, explored_points};
use ferret_components::perception::Detections;
use ferret_components::scene_library::SceneLibrary;
use ferret_components::stubborn::{
    BlockEvidence, EMBEDDED_STUBBORN_MODEL, EMBEDDED_STUBBORN_MODEL_PATH, StubbornEvidence,
    StubbornModelFile, StubbornSample, block_of, compatible,
};
use ferret_scenes::model::polygon_contains;

use super::StubbornState;
use super::classifier::StubbornClassifier;

/// A candidate is a true target when this share of its goal cells lies on one (docs/METHODS.md §2.3).
const LABEL_OVERLAP: f32 = 0.6;
/// Ground-truth footprints are grown by this much before the overlap test, for the 5 cm
/// discretisation of projected points (m; our choice).
const LABEL_MARGIN_M: f32 = 0.1;

/// The agent's fitted classifier.
#[derive(Component, Clone, Debug)]
pub struct StubbornIdentifier(pub Arc<StubbornClassifier>);

/// Where training collects labelled candidates; present only while `ferret train stubborn` runs.
#[derive(Resource, Clone, Default)]
pub struct StubbornSamples(pub Arc<Mutex<Vec<StubbornSample>>>);

/// The classifier of a model file, or of the embedded one (fitted once per process).
pub fn load_classifier(path: Option<&str>) -> Result<Arc<StubbornClassifier>, String> {
    static EMBEDDED: OnceLock<Result<Arc<StubbornClassifier>, String>> = OnceLock::new();
    let fit = |name: &str, text: &str| {
        let file: StubbornModelFile =
            ferret_scenes::io::parse_ron(text, std::path::Path::new(name))
                .map_err(|e| e.to_string())?;
        StubbornClassifier::fit(&file)
            .map(Arc::new)
            .map_err(|e| format!("{name}: {e}"))
    };
    match path {
        None => EMBEDDED
            .get_or_init(|| fit(EMBEDDED_STUBBORN_MODEL_PATH, EMBEDDED_STUBBORN_MODEL))
            .clone(),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("model {p}: {e}"))?;
            fit(p, &text)
        }
    }
}

/// Accumulates this frame's goal and conflict evidence (docs/METHODS.md §2.3 channels and blocks).
pub fn accumulate_stubborn_evidence(
    mut agents: Query<(&Episode, &Detections, &MapScratch, &mut StubbornEvidence), Stepping>,
) {
    agents
        .par_iter_mut()
        .batching_strategy(agent_batches())
        .for_each(|(episode, detections, scratch, mut evidence)| {
            let target = episode.spec.category;
            let frame_max = detections
                .list
                .iter()
                .filter(|d| d.category == target)
                .map(|d| d.confidence)
                .fold(0.0f32, f32::max);
            // goal: target pixels within 0.05 of the frame's best and at least 0.7.
            let goal_floor = (frame_max - 0.05).max(0.7);
            let is_goal = |k: usize| {
                let d = &detections.list[k];
                d.category == target && d.confidence >= goal_floor
            };
            // conflict: confident pixels of categories that cannot share a target's cells.
            let is_conflict = |k: usize| {
                let d = &detections.list[k];
                d.confidence >= 0.9 && !compatible(target, d.category)
            };
            let conflict_max = (0..detections.list.len())
                .filter(|&k| is_conflict(k))
                .map(|k| detections.list[k].confidence)
                .fold(0.0f32, f32::max);
            let evidence = &mut *evidence;
            evidence.frame_blocks.clear();
            for &(label, cell) in &scratch.detected {
                let k = label as usize - 1;
                if is_goal(k) {
                    if frame_max > evidence.goal.get(cell) {
                        evidence.goal.set(cell, frame_max);
                    }
                    evidence
                        .frame_blocks
                        .push((block_of(cell), detections.list[k].confidence));
                }
                if is_conflict(k) && conflict_max > evidence.conflict.get(cell) {
                    evidence.conflict.set(cell, conflict_max);
                }
            }
            // Blocks observed this frame: those with explored-band points. Neighbouring samples
            // mostly share a block, so a run of one block is pushed once.
            let mut last = None;
            for &(cell, points) in &scratch.counts {
                let block = block_of(cell);
                if explored_points(points) > 0 && last != Some(block) {
                    evidence.frame_blocks.push((block, 0.0));
                    last = Some(block);
                }
            }
            evidence
                .frame_blocks
                .sort_unstable_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)));
            let StubbornEvidence {
                blocks,
                frame_blocks,
                ..
            } = evidence;
            for run in frame_blocks.chunk_by(|a, b| a.0 == b.0) {
                // Sorted with the highest confidence first within a block.
                let (block, best) = run[0];
                let e = blocks.entry(block).or_insert_with(BlockEvidence::default);
                e.views += 1;
                if best > 0.0 {
                    e.cumulative += best;
                    e.max_confidence = e.max_confidence.max(frame_max);
                }
            }
        });
}

/// Labels the candidates judged this step against the ground truth (training only): true when
/// more than 60 % of the goal cells lie on a target instance's footprint.
pub fn label_stubborn_candidates(
    library: Res<SceneLibrary>,
    samples: Res<StubbornSamples>,
    mut agents: Query<(&Episode, &MapFrame, &mut StubbornState)>,
) {
    let mut out = Vec::new();
    for (episode, frame, mut stubborn) in &mut agents {
        if stubborn.judged.is_empty() {
            continue;
        }
        let scene = &library.get(episode.spec.scene).scene;
        let footprints: Vec<[glam::Vec2; 4]> = scene
            .objects
            .iter()
            .filter(|o| o.category == episode.spec.category)
            .map(|o| {
                let mut b = o.bounds;
                b.half_extents += glam::Vec3::splat(LABEL_MARGIN_M);
                b.footprint()
            })
            .collect();
        for (features, cells) in stubborn.judged.drain(..) {
            let on = cells
                .iter()
                .filter(|&&c| {
                    let p = frame.0.centre_xz(c);
                    footprints.iter().any(|f| polygon_contains(f, p))
                })
                .count();
            out.push(StubbornSample {
                category: episode.spec.category,
                features,
                label: on as f32 > LABEL_OVERLAP * cells.len() as f32,
                episode: episode.spec.key.id(),
            });
        }
    }
    if !out.is_empty() {
        samples.0.lock().expect("sample log").extend(out);
    }
}
