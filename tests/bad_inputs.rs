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

/// Runs ferret with `args` in a fresh folder (killed after 60 s) and returns (exit code,
/// stderr).
fn ferret(args: &[&str]) -> (Option<i32>, String) {
    let dir = tempfile::tempdir().unwrap();
    let (code, _, err) = ferret_in(dir.path(), args);
    (code, err)
}

/// Runs ferret with `args` in `dir` (killed after 60 s) and returns (exit code, stdout, stderr).
fn ferret_in(dir: &std::path::Path, args: &[&str]) -> (Option<i32>, String, String) {
    let child = Command::new(env!("CARGO_BIN_EXE_ferret"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_at_most_60_s(child, args)
}

fn wait_at_most_60_s(
    mut child: std::process::Child,
    args: &[&str],
) -> (Option<i32>, String, String) {
    use std::io::Read;
    // Read the pipes on threads so a chatty child cannot block on a full pipe.
    let mut stdout = child.stdout.take().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let out = std::thread::spawn(move || {
        let mut s = String::new();
        stdout.read_to_string(&mut s).unwrap();
        s
    });
    let err = std::thread::spawn(move || {
        let mut s = String::new();
        stderr.read_to_string(&mut s).unwrap();
        s
    });
    let started = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return (status.code(), out.join().unwrap(), err.join().unwrap());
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
        ("suite_files_millimetres.ron", "nothing to run: "),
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

#[test]
fn strategy_parameters_out_of_range_or_naming_a_missing_file_fail_the_run_before_any_episode() {
    let cases = [
        (
            "fbe",
            "(reselect_every: 0)",
            "strategies[0].params.reselect_every",
        ),
        (
            "fbe",
            "(min_distance_cells: -1.0)",
            "params.min_distance_cells",
        ),
        ("hule_nav", "(alpha: NaN)", "params.alpha"),
        ("hule_nav", "(radius_cells: 1e9)", "params.radius_cells"),
        ("hule_nav", "(lambda: 0.0)", "params.lambda"),
        ("topv_nav", "(map_cells: 10)", "params.map_cells"),
        (
            "topv_nav",
            "(detection_confidence: 1.5)",
            "params.detection_confidence",
        ),
        (
            "topv_nav",
            "(dbscan_min_points: 0)",
            "params.dbscan_min_points",
        ),
        ("topv_nav", "(sigma_cells: inf)", "params.sigma_cells"),
        ("stubborn", "(global_every: 0)", "params.global_every"),
        (
            "stubborn",
            "(identification: \"classifier\", model: Some(\"missing.ron\"))",
            "missing.ron",
        ),
        ("chain_of_search", "(k: 1e30)", "params.k"),
        (
            "chain_of_search",
            "(verify_every: 0)",
            "params.verify_every",
        ),
        (
            "l3mvn",
            "(reselect_every: 4294967295)",
            "params.reselect_every",
        ),
        (
            "vlfm",
            "(initial_turns: 4294967295)",
            "params.initial_turns",
        ),
        ("vlfm", "(detector: \"yolo\")", "unknown variant `yolo`"),
        (
            "oracle",
            "(face_tolerance_deg: 0.0)",
            "params.face_tolerance_deg",
        ),
        (
            "peanut",
            "(dist_weight_temperature: -2.0)",
            "params.dist_weight_temperature",
        ),
        (
            "peanut_llm",
            "(prediction: \"pspnet\")",
            "unknown variant `pspnet`",
        ),
        (
            "peanut",
            "(model: Some(\"missing.safetensors\"))",
            "model missing.safetensors",
        ),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (k, (name, params, fragment)) in cases.iter().enumerate() {
        let suite = dir.path().join(format!("params{k}.ron"));
        let text = format!(
            "(\n  name: \"params{k}\",\n  seed: 7,\n  scenes: Generated(count: 1, seed: 7),\n  episodes_per_scene: 1,\n  strategies: [(name: \"{name}\", params: {params})],\n  task: (step_limit: 20),\n  sensor: \"fast\",\n  max_live_episodes: 2,\n)"
        );
        std::fs::write(&suite, text).unwrap();
        let out = dir.path().join(format!("out{k}"));
        refused(
            &[
                "run",
                suite.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            &[&format!("params{k}.ron:6:"), fragment],
        );
        assert!(!out.join("episodes.jsonl").exists(), "{name} {params}");
    }
}

#[test]
fn objects_inside_each_other_or_inside_walls_are_warnings_and_errors_when_denied() {
    let dir = tempfile::tempdir().unwrap();
    for (file, says) in [
        (
            "obj_overlap.ron",
            "chair_60 and objects[1] (chair_6) are inside each other: 100 %",
        ),
        (
            "obj_in_wall.ron",
            "of chair_6's solid volume is inside walls[3]",
        ),
    ] {
        let path = data(file);
        let path = path.to_str().unwrap();
        let (code, out, err) = ferret_in(dir.path(), &["scenes", "validate", path]);
        assert_eq!(code, Some(0), "{err}");
        assert!(out.contains("1 placement warnings"), "{out}");
        assert!(err.starts_with("warning: ") && err.contains(says), "{err}");
        refused(
            &["scenes", "validate", path, "--deny-warnings"],
            &[file, "objects[0]", says],
        );
    }
    let apartment =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes/assets/two_room_apartment.ron");
    let (code, out, err) = ferret_in(
        dir.path(),
        &[
            "scenes",
            "validate",
            "--deny-warnings",
            apartment.to_str().unwrap(),
        ],
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("0 placement warnings"), "{out}");
}

#[test]
fn a_dead_vlm_server_is_warned_about_given_up_and_the_run_finishes() {
    let dir = tempfile::tempdir().unwrap();
    // Nothing listens on port 9; the profile retries 3 times with a 1 s backoff.
    let (code, out, err) = ferret_in(
        dir.path(),
        &[
            "run",
            "smoke",
            "--strategies",
            "vlfm",
            "--vlm",
            "openai",
            "--vlm-base-url",
            "http://127.0.0.1:9/v1",
            "--out",
            "d",
        ],
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(err.starts_with("warning: VLM "), "{err}");
    assert!(err.contains("no more calls this run"), "{err}");
    // Three errors printed, then silence: not one line per call.
    assert!(
        err.lines()
            .filter(|l| l.starts_with("warning: VLM "))
            .count()
            <= 4,
        "{err}"
    );
    let run_line = out
        .lines()
        .find(|l| l.contains("episodes run now"))
        .unwrap_or_default();
    assert!(
        run_line.contains("4 episodes run now") && run_line.contains("failed"),
        "{out}"
    );
    let calls: Vec<&str> = run_line
        .split(';')
        .filter(|p| p.contains("VLM calls"))
        .collect();
    assert!(
        !calls.is_empty() && !calls[0].contains(" 0 failed"),
        "{run_line}"
    );
}

#[test]
fn another_suite_or_a_second_run_into_one_folder_never_mixes_results() {
    let dir = tempfile::tempdir().unwrap();
    let (code, _, err) = ferret_in(dir.path(), &["run", "smoke", "--out", "d"]);
    assert_eq!(code, Some(0), "{err}");
    let first = std::fs::read_to_string(dir.path().join("d/episodes.jsonl")).unwrap();
    let other = data("other_seed8.ron");
    let (code, _, err) = ferret_in(dir.path(), &["run", other.to_str().unwrap(), "--out", "d"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("another suite") && err.contains("use another --out"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.path().join("d/episodes.jsonl")).unwrap(),
        first
    );

    // Two runs started together into one new folder: one writes, the other is refused or
    // finds the work done; no episode is written twice. The race (the second run reading the
    // first one's lock before its id is in it) is narrow: tried a few times.
    for k in 0..6 {
        let out = format!("both{k}");
        let start = || {
            Command::new(env!("CARGO_BIN_EXE_ferret"))
                .args(["run", "smoke", "--out", &out])
                .current_dir(dir.path())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (a, b) = (start(), start());
        let ends = [wait_at_most_60_s(a, &["a"]), wait_at_most_60_s(b, &["b"])];
        for (code, _, err) in &ends {
            assert!(
                *code == Some(0) || (*code == Some(2) && err.contains("another run")),
                "{err}"
            );
        }
        assert!(ends.iter().any(|(code, _, _)| *code == Some(0)));
        let both = std::fs::read_to_string(dir.path().join(&out).join("episodes.jsonl")).unwrap();
        let mut lines: Vec<&str> = both.lines().collect();
        assert_eq!(lines.len(), 8, "{both}");
        lines.sort();
        lines.dedup();
        assert_eq!(lines.len(), 8);
        assert!(!dir.path().join(&out).join("run.lock").exists());
    }
}
