//! The column caster is the reference renderer, pixel for pixel (result for result: the
//! renderer test in `tests/runs.rs`).

use ferret::components::sensors::CameraRig;
use ferret::render_check::{check_scenes, compare_scene};

#[test]
fn column_frames_equal_the_reference_pixel_for_pixel() {
    ferret::runner::init_thread_pools(None);
    // Three generated houses and the hand-made scenes, both cameras, pitches −30°, 0°, +30°.
    let scenes = check_scenes(3).unwrap();
    assert_eq!(scenes.len(), 6);
    let rigs = [(CameraRig::FAST, 30), (CameraRig::HABITAT, 3)];
    for (i, (name, scene)) in scenes.iter().enumerate() {
        let diff = compare_scene(name, scene, &rigs, 100 + i as u64);
        assert_eq!(diff.frames, 33);
        assert!(
            diff.exact(),
            "{name}: worst depth {} m, {} id and {} RGB mismatches, worst pixel {:?}",
            diff.worst_depth_m,
            diff.id_mismatches,
            diff.rgb_mismatches,
            diff.worst
        );
    }
}
