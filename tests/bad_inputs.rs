//! The inputs of `tests/data/bad-inputs/` (its README: each broke ferret once) end in a one-line
//! error with exit code 2 — no panic, no allocation abort, no hang.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/bad-inputs")
        .join(name)
}

/// Runs ferret with `args` (killed after 60 s) and returns (exit code, stderr).
fn ferret(args: &[&str]) -> (Option<i32>, String) {
    let out = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_ferret"))
        .args(args)
        .current_dir(out.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            use std::io::Read;
            child
                .stderr
                .take()
                .unwrap()
                .read_to_string(&mut err)
                .unwrap();
            return (status.code(), err);
        }
        if started.elapsed() > Duration::from_secs(60) {
            child.kill().unwrap();
            panic!("ferret {args:?} did not end in 60 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `ferret args` ends with exit code 2 and an error line containing every `fragment` (the
/// argument parser adds a usage hint below its line; ferret's own errors are the one line).
fn refused(args: &[&str], fragments: &[&str]) {
    let (code, err) = ferret(args);
    assert_eq!(code, Some(2), "ferret {args:?}: {err}");
    let first = err.lines().next().unwrap_or_default();
    assert!(first.starts_with("error: "), "ferret {args:?}: {err}");
    for f in fragments {
        assert!(first.contains(f), "ferret {args:?}: `{f}` not in: {err}");
    }
    let own = !err.contains("For more information");
    assert!(
        !own || err.lines().count() == 1,
        "ferret {args:?}: not one line: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn scenes_with_numbers_out_of_range_are_refused_naming_the_field() {
    let cases = [
        ("huge_room.ron", "rooms[0].polygon"),
        ("millimetres.ron", "millimetres"),
        ("huge_object.ron", "half_extents"),
        ("nan_wall.ron", "walls["),
        ("inf_wall.ron", "walls["),
        ("nan_corner.ron", "rooms["),
        ("far_wall.ron", "walls["),
    ];
    for (file, field) in cases {
        let path = data(file);
        refused(
            &["scenes", "validate", path.to_str().unwrap()],
            &[file, field],
        );
    }
    let far = data("far_wall.ron");
    refused(
        &["scenes", "render", far.to_str().unwrap(), "--out", "x.png"],
        &["far_wall.ron"],
    );
    refused(
        &[
            "scenes",
            "render",
            "one_room_chair",
            "--scale",
            "100000",
            "--out",
            "x.png",
        ],
        &["--scale"],
    );
    refused(&["scenes", "validate", "/dev/zero"], &["/dev/zero"]);
}

#[test]
fn suites_and_profiles_with_numbers_out_of_range_are_refused_at_load() {
    let suites = [
        ("suite_depth_min_gt_max.ron", "min_depth_m"),
        ("suite_width0.ron", "sensor.width"),
        ("suite_huge_cam.ron", "sensor.width"),
        ("suite_hfov0.ron", "hfov_deg"),
        ("suite_hfov180.ron", "hfov_deg"),
        ("suite_hfovnan.ron", "hfov_deg"),
        ("suite_forward_nan.ron", "forward_m"),
        ("suite_radius_neg.ron", "radius"),
        ("suite_plateau0.ron", "plateau_steps"),
        ("suite_probe0.ron", "gt_probe"),
        ("suite_turn0.ron", "turn_deg"),
        ("suite_step0.ron", "step_limit"),
        ("cos_radius_1e30.ron", "radius_m"),
        ("badparam.ron", "params"),
    ];
    for (file, field) in suites {
        let path = data(file);
        refused(
            &["run", path.to_str().unwrap(), "--out", "d"],
            &[file, field],
        );
    }
    for (file, field) in [
        ("vlm_timeout_1e30.ron", "timeout_s"),
        ("vlm_backoff_1e30.ron", "backoff_s"),
        ("vlm_concurrency_huge.ron", "max_concurrency"),
    ] {
        let path = data(file);
        let args = [
            "run",
            "smoke",
            "--episodes-per-scene",
            "0",
            "--vlm",
            path.to_str().unwrap(),
        ];
        refused(&args, &[file, field]);
    }
    let house = data("house_candidates_huge.ron");
    refused(
        &[
            "scenes",
            "generate",
            "--count",
            "1",
            "--config",
            house.to_str().unwrap(),
            "--out",
            "d",
        ],
        &["floorplan_candidates"],
    );
}

#[test]
fn command_line_counts_and_repeated_strategies_are_refused() {
    refused(
        &["run", "smoke", "--scenes", "18446744073709551615"],
        &["--scenes"],
    );
    refused(
        &[
            "scenes",
            "generate",
            "--count",
            "18446744073709551615",
            "--out",
            "d",
        ],
        &["--count"],
    );
    refused(&["run", "smoke", "--parallel", "0"], &["--parallel"]);
    refused(&["run", "smoke", "--threads", "100000"], &["--threads"]);
    refused(
        &[
            "run",
            "smoke",
            "--strategies",
            "random,random",
            "--out",
            "d",
        ],
        &["random", "twice"],
    );
}
