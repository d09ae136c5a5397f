//! The column caster is the reference renderer, pixel for pixel and result for result.

use std::path::Path;
use std::process::Command;

use ferret::components::sensors::CameraRig;
use ferret::render_check::{check_scenes, compare_scene};

fn ferret() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ferret"))
}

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

fn sorted_lines(path: &Path) -> Vec<String> {
    let mut lines: Vec<String> = std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    lines.sort();
    lines
}

#[test]
fn a_suite_gives_the_same_results_with_the_reference_renderer() {
    let dir = tempfile::tempdir().unwrap();
    let mut outputs = Vec::new();
    for renderer in ["columns", "reference"] {
        let out = dir.path().join(renderer);
        let status = ferret()
            .args(["run", "smoke", "--strategies", "random,fbe,vlfm"])
            .args(["--renderer", renderer, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        outputs.push(sorted_lines(&out.join("episodes.jsonl")));
    }
    assert_eq!(outputs[0].len(), 12, "4 episodes × random, fbe, vlfm");
    assert_eq!(outputs[0], outputs[1]);
    let bad = ferret()
        .args(["run", "smoke", "--renderer", "gpu"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("columns"), "{err}");
}
