//! Perception data: detector profiles (RON in `config/detectors/`) and each frame's detections.

use std::sync::Arc;

use bevy_ecs::prelude::*;
use ferret_scenes::{Category, InstanceId, limits};
use serde::{Deserialize, Serialize};

/// A Beta distribution's parameters.
#[derive(Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct BetaParams {
    /// α.
    #[serde(deserialize_with = "limits::beta_shape")]
    pub alpha: f32,
    /// β.
    #[serde(deserialize_with = "limits::beta_shape")]
    pub beta: f32,
}

/// One row of the confusion table: an instance of `from` is reported as `to` with prob. `p`.
#[derive(Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Confusion {
    /// True category.
    pub from: Category,
    /// Reported category.
    pub to: Category,
    /// Probability.
    #[serde(deserialize_with = "limits::probability")]
    pub p: f32,
}

/// A simulated detector (docs/METHODS.md §1.8; issue: ground_truth and noisy profiles).
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DetectorProfile {
    /// Profile name.
    pub name: String,
    /// Categories it reports.
    pub classes: Vec<Category>,
    /// Detection probability at `near_m` and closer.
    #[serde(deserialize_with = "limits::probability")]
    pub p_near: f32,
    /// Detection probability at `far_m` and beyond.
    #[serde(deserialize_with = "limits::probability")]
    pub p_far: f32,
    /// Near distance (m).
    #[serde(deserialize_with = "limits::length_or_zero_m")]
    pub near_m: f32,
    /// Far distance (m).
    #[serde(deserialize_with = "limits::length_m")]
    pub far_m: f32,
    /// Instances covering less of the frame than this are never detected.
    #[serde(deserialize_with = "limits::probability")]
    pub min_area_fraction: f32,
    /// From this share of the frame on, area no longer lowers the probability (0 = never).
    #[serde(deserialize_with = "limits::probability")]
    pub full_area_fraction: f32,
    /// Confidence of true detections; `None` = always 1.
    pub true_confidence: Option<BetaParams>,
    /// Confidence of false detections (confusions, background); `None` = always 1.
    pub false_confidence: Option<BetaParams>,
    /// Confusion table.
    pub confusions: Vec<Confusion>,
    /// Expected background false positives per frame.
    #[serde(deserialize_with = "limits::per_frame")]
    pub false_positives_per_frame: f32,
}

/// Profiles shipped inside the binary.
pub const EMBEDDED_DETECTORS: [(&str, &str); 2] = [
    (
        "ground_truth",
        include_str!("../../config/detectors/ground_truth.ron"),
    ),
    ("noisy", include_str!("../../config/detectors/noisy.ron")),
];

impl DetectorProfile {
    /// An embedded profile by name.
    pub fn builtin(name: &str) -> Option<DetectorProfile> {
        let (_, text) = EMBEDDED_DETECTORS.iter().find(|(n, _)| *n == name)?;
        ron::from_str(text).ok()
    }

    /// Probability of detecting an instance at `distance_m` covering `area_fraction` of the frame.
    pub fn detect_probability(&self, distance_m: f32, area_fraction: f32) -> f32 {
        if area_fraction < self.min_area_fraction || area_fraction <= 0.0 {
            return 0.0;
        }
        let t = ((distance_m - self.near_m) / (self.far_m - self.near_m).max(1e-6)).clamp(0.0, 1.0);
        let by_distance = self.p_near + (self.p_far - self.p_near) * t;
        let by_area = if self.full_area_fraction > 0.0 {
            (area_fraction / self.full_area_fraction).min(1.0)
        } else {
            1.0
        };
        by_distance * by_area
    }
}

/// A simulated detector profile by name, as strategies' parameters give it (`"noisy"` or
/// `"ground_truth"`, the files of `config/detectors/`).
#[derive(Deserialize, Serialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Detector {
    /// Every visible instance, exact masks, confidence 1.
    GroundTruth,
    /// Distance and area detection probability, confusions, Beta confidences, false positives.
    #[default]
    Noisy,
}

impl Detector {
    /// The profile's file stem in `config/detectors/`.
    pub fn name(self) -> &'static str {
        match self {
            Detector::GroundTruth => "ground_truth",
            Detector::Noisy => "noisy",
        }
    }

    /// The embedded profile.
    pub fn profile(self) -> DetectorProfile {
        DetectorProfile::builtin(self.name()).expect("the embedded detector profiles parse")
    }
}

/// The detector model an agent perceives with (a component).
#[derive(Component, Clone, Debug)]
pub struct DetectorModel(pub Arc<DetectorProfile>);

/// One detection of this frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    /// Reported category.
    pub category: Category,
    /// Confidence in [0, 1].
    pub confidence: f32,
    /// Pixels in its mask.
    pub pixels: u32,
    /// Box `[u0, v0, u1, v1)` in pixels.
    pub bbox: [u32; 4],
    /// The ground-truth instance behind it (0 for a background false positive). For
    /// evaluation and training labels only; strategies must not read it.
    pub instance: InstanceId,
}

/// This frame's detections and their per-pixel masks.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct Detections {
    /// Detections.
    pub list: Vec<Detection>,
    /// Per pixel, row-major: 0 none, k + 1 = `list[k]`.
    pub labels: Vec<u16>,
}
