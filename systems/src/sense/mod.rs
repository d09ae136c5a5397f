//! Sense: ray-cast the cameras' frames at the current pose, Habitat's GPS+compass, and the
//! GT semantic probe behind the GT-exploration metric.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::query::QueryData;
use ferret_components::agent::Stepping;
use ferret_components::agent::{AgentPose, CameraPitch, Odometry};
use ferret_components::episode::{Episode, Measures, TaskConfig};
use ferret_components::scene_library::SceneLibrary;
use ferret_components::sensors::{
    CameraRig, DepthFrame, GpsCompass, RgbFrame, RgbRequest, SemanticFrame,
};
use ferret_scenes::render::surface_colour;
use ferret_scenes::{FrameCamera, RayCaster};
use glam::Vec3;

use crate::schedule::{Step, StepSet};

/// Adds the Sense systems.
pub struct SensePlugin;

impl Plugin for SensePlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(
            Step,
            (render_camera_frames, update_gps_compass, probe_gt_semantics).in_set(StepSet::Sense),
        );
    }
}

/// Rays farther than this count as no return (m); every indoor ray hits well before.
const FAR_M: f32 = 50.0;

/// Light direction for RGB shading (world, unit).
fn light() -> Vec3 {
    Vec3::new(0.35, 1.0, 0.25).normalize()
}

/// Renders one frame at `eye` with Habitat yaw/pitch (rad) into whichever buffers are given:
/// planar depth clipped to the rig's range (0 = no return), instance ids, shaded RGB.
pub fn render_frame(
    rays: &RayCaster,
    rig: &CameraRig,
    eye: Vec3,
    yaw: f32,
    pitch: f32,
    mut depth: Option<&mut [f32]>,
    mut semantic: Option<&mut [u32]>,
    mut rgb: Option<&mut [u8]>,
) {
    let camera = FrameCamera {
        eye,
        yaw,
        pitch,
        width: rig.width,
        height: rig.height,
        focal_px: rig.focal_px(),
    };
    let forward = camera.basis().2;
    let l = light();
    rays.cast_frame(
        &camera,
        FAR_M,
        // Inlined into the caster's loops: as a call per pixel it was a sixth of a frame.
        #[inline(always)]
        |k, dir, hit| {
            if let Some(d) = depth.as_deref_mut() {
                d[k] = match hit {
                    None => 0.0,
                    Some((_, t)) => (t * dir.dot(forward)).clamp(rig.min_depth_m, rig.max_depth_m),
                };
            }
            if let Some(s) = semantic.as_deref_mut() {
                s[k] = hit.map_or(0, |(leaf, _)| rays.instance_of(leaf).0);
            }
            // Normals are only worked out for the RGB frame.
            if let Some(c) = rgb.as_deref_mut() {
                let px = match hit {
                    None => [0, 0, 0],
                    Some((leaf, t)) => {
                        let (normal, surface) = rays.surface_at(leaf, eye, dir, t);
                        let base = surface_colour(surface);
                        let id = rays.instance_of(leaf).0;
                        // Lambert plus ambient, and a per-instance tint so instances differ.
                        let jitter =
                            0.9 + 0.2 * ((id.wrapping_mul(2_654_435_761) >> 24) as f32 / 255.0);
                        let shade = (0.45 + 0.55 * normal.dot(l).max(0.0)) * jitter;
                        base.map(|b| (b as f32 * shade).clamp(0.0, 255.0) as u8)
                    }
                };
                c[3 * k..3 * k + 3].copy_from_slice(&px);
            }
        },
    );
}

/// What `render_camera_frames` reads and writes.
#[derive(QueryData)]
#[query_data(mutable)]
pub struct RenderCameraFramesQuery {
    episode: &'static Episode,
    rig: &'static CameraRig,
    pose: &'static AgentPose,
    pitch: &'static CameraPitch,
    depth: Option<&'static mut DepthFrame>,
    semantic: Option<&'static mut SemanticFrame>,
    rgb: Option<&'static mut RgbFrame>,
    rgb_wanted: Has<RgbRequest>,
}

/// Renders depth, semantic and (on request) RGB for agents that carry those frames.
pub fn render_camera_frames(
    library: Res<SceneLibrary>,
    mut agents: Query<RenderCameraFramesQuery, Stepping>,
) {
    agents.par_iter_mut().for_each(
        |RenderCameraFramesQueryItem {
             episode,
             rig,
             pose,
             pitch,
             depth,
             semantic,
             rgb,
             rgb_wanted,
         }| {
            let scene = library.get(episode.spec.scene);
            let n = rig.pixels();
            let depth = depth.map(|d| {
                let d = d.into_inner();
                d.0.resize(n, 0.0);
                d
            });
            let semantic = semantic.map(|s| {
                let s = s.into_inner();
                s.0.resize(n, 0);
                s
            });
            let rgb = rgb.filter(|_| rgb_wanted).map(|c| {
                let c = c.into_inner();
                c.0.resize(3 * n, 0);
                c
            });
            if depth.is_none() && semantic.is_none() && rgb.is_none() {
                return;
            }
            let eye = pose.position + Vec3::Y * rig.height_m;
            render_frame(
                &scene.geometry.rays,
                rig,
                eye,
                pose.yaw,
                pitch.0,
                depth.map(|d| d.0.as_mut_slice()),
                semantic.map(|s| s.0.as_mut_slice()),
                rgb.map(|c| c.0.as_mut_slice()),
            );
        },
    );
}

/// Wraps an angle to [−π, π] (rad).
pub fn wrap_angle(a: f32) -> f32 {
    let t = std::f32::consts::TAU;
    let w = (a + std::f32::consts::PI).rem_euclid(t) - std::f32::consts::PI;
    if w <= -std::f32::consts::PI { w + t } else { w }
}

/// Habitat's GPS+compass relative to the episode start (docs/TASK.md §1).
pub fn update_gps_compass(mut agents: Query<(&Episode, &AgentPose, &mut GpsCompass), Stepping>) {
    agents.par_iter_mut().for_each(|(episode, pose, mut gps)| {
        let d = pose.position - episode.spec.start_position;
        // Rotate by the inverse start rotation (−ψ0 about +Y), then report [−z, x].
        let (s, c) = (-episode.spec.start_yaw).sin_cos();
        let local = Vec3::new(c * d.x + s * d.z, d.y, -s * d.x + c * d.z);
        gps.gps = [-local.z, local.x];
        gps.compass = wrap_angle(pose.yaw - episode.spec.start_yaw);
    });
}

/// Counts target-category pixels in a coarse GT semantic frame at the current pose; the first
/// step at which they reach the task's share sets the GT-exploration event (Stubborn).
pub fn probe_gt_semantics(
    library: Res<SceneLibrary>,
    task: Res<TaskConfig>,
    mut agents: Query<(&Episode, &AgentPose, &CameraPitch, &Odometry, &mut Measures), Stepping>,
) {
    let (w, h) = task.gt_probe;
    let rig = CameraRig {
        width: w,
        height: h,
        ..CameraRig::HABITAT
    };
    agents
        .par_iter_mut()
        .for_each(|(episode, pose, pitch, odometry, mut measures)| {
            if measures.gt_first_seen_step.is_some() {
                return;
            }
            let scene = library.get(episode.spec.scene);
            let eye = pose.position + Vec3::Y * rig.height_m;
            let mut probe = std::mem::take(&mut measures.probe);
            probe.resize(rig.pixels(), 0);
            render_frame(
                &scene.geometry.rays,
                &rig,
                eye,
                pose.yaw,
                pitch.0,
                None,
                Some(&mut probe),
                None,
            );
            let target = Some(episode.spec.category);
            let on_target = probe
                .iter()
                .filter(|&&id| scene.category_of.get(id as usize).copied().flatten() == target)
                .count();
            measures.probe = probe;
            if on_target as f32 >= task.gt_explored_fraction * (w * h) as f32 {
                measures.gt_first_seen_step = Some(odometry.steps);
            }
        });
}
