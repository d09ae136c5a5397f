//! Perceive: the simulated detector turns ground-truth semantics into scored detections
//! (docs/METHODS.md §1.8): per-instance detection by distance and area, confusions, confidences,
//! background false positives — every draw from the episode RNG.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::Stepping;
use ferret_components::episode::{Episode, EpisodeRng};
use ferret_components::perception::{
    BetaParams, Detection, Detections, DetectorModel, DetectorProfile,
};
use ferret_components::scene_library::SceneLibrary;
use ferret_components::sensors::{CameraRig, DepthFrame, SemanticFrame};
use ferret_scenes::{Category, InstanceId};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Beta, Distribution};

use crate::schedule::{Step, StepSet};

/// Adds the Perceive system.
pub struct PerceptionPlugin;

impl Plugin for PerceptionPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Step, detect_objects.in_set(StepSet::Perceive));
    }
}

/// Side of a background false positive patch, as a share of the frame's width and height.
const FALSE_POSITIVE_PATCH: f32 = 0.08;

fn draw_confidence(params: Option<BetaParams>, rng: &mut ChaCha8Rng) -> f32 {
    match params.and_then(|p| Beta::new(p.alpha, p.beta).ok()) {
        Some(b) => b.sample(rng),
        None => 1.0,
    }
}

/// Per-instance pixel statistics of one frame: (id, pixels, depth sum, valid depths, bbox).
fn instance_stats(
    rig: &CameraRig,
    semantic: &[u32],
    depth: Option<&[f32]>,
) -> Vec<(u32, u32, f32, u32, [u32; 4])> {
    let mut stats: Vec<(u32, u32, f32, u32, [u32; 4])> = Vec::new();
    let w = rig.width;
    for (k, &id) in semantic.iter().enumerate() {
        if id == 0 {
            continue;
        }
        let (u, v) = (k as u32 % w, k as u32 / w);
        let slot = match stats.binary_search_by_key(&id, |s| s.0) {
            Ok(i) => i,
            Err(i) => {
                stats.insert(i, (id, 0, 0.0, 0, [u, v, u + 1, v + 1]));
                i
            }
        };
        let s = &mut stats[slot];
        s.1 += 1;
        if let Some(d) = depth.map(|d| d[k]).filter(|&d| d > 0.0) {
            s.2 += d;
            s.3 += 1;
        }
        s.4 = [
            s.4[0].min(u),
            s.4[1].min(v),
            s.4[2].max(u + 1),
            s.4[3].max(v + 1),
        ];
    }
    stats
}

/// Detects objects in one frame. `category_of` maps instance ids to categories. Instances are
/// visited in id order and every draw comes from `rng`, so the result is reproducible.
pub fn detect_frame(
    profile: &DetectorProfile,
    rig: &CameraRig,
    semantic: &[u32],
    depth: Option<&[f32]>,
    category_of: &[Option<Category>],
    rng: &mut ChaCha8Rng,
    out: &mut Detections,
) {
    out.list.clear();
    out.labels.clear();
    out.labels.resize(semantic.len(), 0);
    let frame_pixels = semantic.len().max(1) as f32;
    let mut detected: Vec<(u32, u16)> = Vec::new();
    for (id, pixels, depth_sum, depth_n, bbox) in instance_stats(rig, semantic, depth) {
        let Some(truth) = category_of.get(id as usize).copied().flatten() else {
            continue;
        };
        // What it may be reported as: itself (if a class) or a confusion into a class.
        let mut reported = profile.classes.contains(&truth).then_some(truth);
        let u: f32 = rng.random();
        let mut acc = 0.0;
        for c in profile
            .confusions
            .iter()
            .filter(|c| c.from == truth && profile.classes.contains(&c.to))
        {
            acc += c.p;
            if u < acc {
                reported = Some(c.to);
                break;
            }
        }
        let Some(category) = reported else { continue };
        let distance = if depth_n > 0 {
            depth_sum / depth_n as f32
        } else {
            profile.near_m
        };
        if rng.random::<f32>() >= profile.detect_probability(distance, pixels as f32 / frame_pixels)
        {
            continue;
        }
        let confidence = draw_confidence(
            if category == truth {
                profile.true_confidence
            } else {
                profile.false_confidence
            },
            rng,
        );
        out.list.push(Detection {
            category,
            confidence,
            pixels,
            bbox,
            instance: InstanceId(id),
        });
        detected.push((id, out.list.len() as u16));
    }
    // One pass writes every detected instance's mask (instances were visited in id order).
    if !detected.is_empty() {
        for (k, &s) in semantic.iter().enumerate() {
            if let Ok(i) = detected.binary_search_by_key(&s, |d| d.0) {
                out.labels[k] = detected[i].1;
            }
        }
    }
    // Background false positives, `false_positives_per_frame` on average: ⌊rate⌋ patches for
    // sure and one more with the fractional part's probability, each a random class.
    let mut budget = profile.false_positives_per_frame;
    while budget > 0.0 && !profile.classes.is_empty() {
        if rng.random::<f32>() >= budget.min(1.0) {
            break;
        }
        budget -= 1.0;
        let (pw, ph) = (
            ((rig.width as f32) * FALSE_POSITIVE_PATCH).max(1.0) as u32,
            ((rig.height as f32) * FALSE_POSITIVE_PATCH).max(1.0) as u32,
        );
        let (u0, v0) = (
            rng.random_range(0..=rig.width - pw),
            rng.random_range(0..=rig.height - ph),
        );
        let category = profile.classes[rng.random_range(0..profile.classes.len())];
        let confidence = draw_confidence(profile.false_confidence, rng);
        out.list.push(Detection {
            category,
            confidence,
            pixels: pw * ph,
            bbox: [u0, v0, u0 + pw, v0 + ph],
            instance: InstanceId::NONE,
        });
        let label = out.list.len() as u16;
        for v in v0..v0 + ph {
            for u in u0..u0 + pw {
                out.labels[(v * rig.width + u) as usize] = label;
            }
        }
    }
}

/// What `detect_objects` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct DetectObjectsQuery {
    episode: &'static Episode,
    detector: &'static DetectorModel,
    rig: &'static CameraRig,
    semantic: &'static SemanticFrame,
    depth: Option<&'static DepthFrame>,
    rng: &'static mut EpisodeRng,
    detections: &'static mut Detections,
}

/// Runs each agent's detector on its semantic (and depth) frame.
pub fn detect_objects(library: Res<SceneLibrary>, mut agents: Query<DetectObjectsQuery, Stepping>) {
    agents.par_iter_mut().for_each(
        |DetectObjectsQueryItem {
             episode,
             detector,
             rig,
             semantic,
             depth,
             mut rng,
             mut detections,
         }| {
            if semantic.0.len() != rig.pixels() {
                return;
            }
            let scene = library.get(episode.spec.scene);
            let depth = depth
                .map(|d| d.0.as_slice())
                .filter(|d| d.len() == rig.pixels());
            detect_frame(
                &detector.0,
                rig,
                &semantic.0,
                depth,
                &scene.category_of,
                &mut rng.0,
                &mut detections,
            );
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A 160 × 120 frame: a sofa (id 1) covering a 40 × 30 block at 2 m, a picture (id 2) at 3 m.
    fn frame() -> (CameraRig, Vec<u32>, Vec<f32>, Vec<Option<Category>>) {
        let rig = CameraRig::FAST;
        let mut sem = vec![0u32; rig.pixels()];
        let mut depth = vec![4.0f32; rig.pixels()];
        for v in 40..70 {
            for u in 60..100 {
                sem[(v * 160 + u) as usize] = 1;
                depth[(v * 160 + u) as usize] = 2.0;
            }
        }
        for v in 10..20 {
            for u in 10..30 {
                sem[(v * 160 + u) as usize] = 2;
                depth[(v * 160 + u) as usize] = 3.0;
            }
        }
        (
            rig,
            sem,
            depth,
            vec![None, Some(Category::Sofa), Some(Category::Picture)],
        )
    }

    #[test]
    fn ground_truth_reports_exact_masks_with_confidence_one() {
        let profile = DetectorProfile::builtin("ground_truth").unwrap();
        let (rig, sem, depth, cats) = frame();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut out = Detections::default();
        detect_frame(
            &profile,
            &rig,
            &sem,
            Some(&depth),
            &cats,
            &mut rng,
            &mut out,
        );
        assert_eq!(out.list.len(), 1, "the picture is not a class");
        let d = out.list[0];
        assert_eq!(
            (d.category, d.confidence, d.pixels, d.bbox),
            (Category::Sofa, 1.0, 1200, [60, 40, 100, 70])
        );
        assert_eq!(out.labels.iter().filter(|&&l| l == 1).count(), 1200);
    }

    #[test]
    fn noisy_statistics_match_the_profile_over_many_frames() {
        let profile = DetectorProfile::builtin("noisy").unwrap();
        let (rig, sem, depth, cats) = frame();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut out = Detections::default();
        let n = 4000;
        let (mut sofa_seen, mut as_bed, mut as_chair, mut tv_from_picture, mut background) =
            (0, 0, 0, 0, 0);
        let (mut true_conf, mut false_conf) = (Vec::new(), Vec::new());
        for _ in 0..n {
            detect_frame(
                &profile,
                &rig,
                &sem,
                Some(&depth),
                &cats,
                &mut rng,
                &mut out,
            );
            for d in &out.list {
                match (d.instance.0, d.category) {
                    (1, Category::Sofa) => {
                        sofa_seen += 1;
                        true_conf.push(d.confidence);
                    }
                    (1, Category::Bed) => as_bed += 1,
                    (1, Category::Chair) => as_chair += 1,
                    (2, Category::TvMonitor) => tv_from_picture += 1,
                    (0, _) => {
                        background += 1;
                        false_conf.push(d.confidence);
                    }
                    other => panic!("unexpected {other:?}"),
                }
            }
        }
        let rate = |k: i32| k as f64 / n as f64;
        // 3-sigma bands around the profile's numbers.
        let close =
            |got: f64, p: f64| (got - p).abs() < 3.0 * (p * (1.0 - p) / n as f64).sqrt() + 1e-3;
        let p_sofa = profile.detect_probability(2.0, 1200.0 / 19200.0) as f64; // 0.825
        assert!(
            close(rate(sofa_seen + as_bed + as_chair), p_sofa),
            "{} vs {p_sofa}",
            rate(sofa_seen + as_bed + as_chair)
        );
        assert!(close(rate(as_bed), 0.06 * p_sofa) && close(rate(as_chair), 0.04 * p_sofa));
        // The picture: 200 px = 1.04 % of the frame at 3 m, confused into a TV 10 % of the time.
        assert!(close(
            rate(tv_from_picture),
            0.10 * profile.detect_probability(3.0, 200.0 / 19200.0) as f64
        ));
        assert!(close(rate(background), 0.05));
        let mean = |v: &[f32]| v.iter().sum::<f32>() as f64 / v.len() as f64;
        assert!(
            (mean(&true_conf) - 8.0 / 9.0).abs() < 0.01,
            "{}",
            mean(&true_conf)
        );
        assert!(
            (mean(&false_conf) - 4.5 / 6.5).abs() < 0.05,
            "{}",
            mean(&false_conf)
        );
    }
}
