//! The pictures requests carry: a camera view rendered at the agent's pose with each pixel's
//! ground truth beside its RGB, and writing a request's pictures to PNG for a person to look
//! at (`--save-vlm-images`).

use std::path::Path;

use bevy_ecs::entity::Entity;
use ferret_components::agent::AgentPose;
use ferret_components::scene_library::LoadedScene;
use ferret_components::sensors::CameraRig;
use ferret_components::vlm::{VlmRequest, VlmView};
use ferret_scenes::RoomType;
use glam::Vec3;

use super::protocol;
use crate::sense::render_frame;

/// Renders the sensor's view at a pose (yaw, camera pitch in rad): RGB, depth, and per pixel
/// the category of the object seen and the room whose surfaces (or standing objects) it shows.
pub fn capture_view(scene: &LoadedScene, rig: &CameraRig, pose: &AgentPose, pitch: f32) -> VlmView {
    let n = rig.pixels();
    let mut rgb = vec![0u8; 3 * n];
    let mut depth = vec![0f32; n];
    let mut ids = vec![0u32; n];
    let eye = pose.position + Vec3::Y * rig.height_m;
    render_frame(
        &scene.geometry.rays,
        rig,
        eye,
        pose.yaw,
        pitch,
        Some(&mut depth),
        Some(&mut ids),
        Some(&mut rgb),
    );
    view_from_frames(scene, rig, pose.yaw, &depth, &ids, &rgb)
}

/// The view of frames the sensor already rendered this step (depth, instance ids, RGB).
pub fn view_from_frames(
    scene: &LoadedScene,
    rig: &CameraRig,
    yaw: f32,
    depth: &[f32],
    ids: &[u32],
    rgb: &[u8],
) -> VlmView {
    let max_id = scene.category_of.len();
    let mut room_of: Vec<Option<RoomType>> = vec![None; max_id];
    for r in &scene.scene.rooms {
        if let Some(slot) = room_of.get_mut(r.id.0 as usize) {
            *slot = Some(r.room_type);
        }
    }
    for o in &scene.scene.objects {
        let t = o
            .room
            .and_then(|id| scene.scene.rooms.iter().find(|r| r.id == id))
            .map(|r| r.room_type);
        if let Some(slot) = room_of.get_mut(o.id.0 as usize) {
            *slot = t;
        }
    }
    fn look<T: Copy>(table: &[Option<T>], id: u32) -> Option<T> {
        table.get(id as usize).copied().flatten()
    }
    VlmView {
        width: rig.width,
        height: rig.height,
        yaw,
        category: ids.iter().map(|&id| look(&scene.category_of, id)).collect(),
        room: ids.iter().map(|&id| look(&room_of, id)).collect(),
        rgb: rgb.to_vec(),
        depth: depth.to_vec(),
    }
}

/// Writes every picture of a request to `dir` as `<entity>-<kind>-<k>.png`; failures are
/// logged, never fatal.
pub fn save_request_images(dir: &Path, request: &VlmRequest, entity: Entity) {
    if let Err(e) = std::fs::create_dir_all(dir) {
        tracing::warn!("--save-vlm-images {}: {e}", dir.display());
        return;
    }
    for (k, (w, h, rgb)) in protocol::images(&request.query).into_iter().enumerate() {
        let path = dir.join(format!(
            "step{:04}-{}-{}-{k}.png",
            request.issued_at_step,
            entity.index(),
            protocol::kind(&request.query)
        ));
        if let Err(e) = image::save_buffer(&path, rgb, w, h, image::ExtendedColorType::Rgb8) {
            tracing::warn!("{}: {e}", path.display());
        }
    }
}
